"""Per-sample capture variants, window orthophotos, patch sampling and capture seeds."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from wag.world import load_world
from wag.world.capture import capture_key, is_variant
from wag.world.splits import in_split, patch_boxes


@pytest.fixture(scope="module")
def world():
    return load_world("singapore", seed=1000)


def test_capture_keys() -> None:
    assert capture_key("aerial") == "aerial" and capture_key(3) == "ground3"
    assert capture_key("aerial@17") == "aerial@17" and capture_key("ground@0") == "ground@0"
    assert is_variant("ground@5") and not is_variant(2) and not is_variant("aerial")
    for bad in ("aerial@", "ground@x", "sky@1", -1, "ground3"):
        with pytest.raises(ValueError, match="capture must be"):
            capture_key(bad)


def test_window_ortho_equals_the_chunk_orthophotos(world) -> None:
    # Chicago's plan is unwarped: chunks agree exactly in their margins, so a window coloured on
    # its own equals the chunk orthophotos pixel for pixel, inside a chunk and across a corner
    chicago = load_world("chicago", seed=1000)
    n = chicago.chunk_px
    for gr0, gc0 in [(n + 100, 40), (n - 30, 2 * n - 20)]:
        for capture in ("aerial", 1):  # a ground capture seen from above, too
            want = chicago._base_window(gr0, gc0, 64, 64, capture)
            np.testing.assert_array_equal(chicago.window_ortho(gr0, gc0, 64, 64, capture), want)
    # a warped plan (Singapore) resamples each chunk's margin on its own lattice, so shadows
    # near a chunk seam may differ by a few pixels: the window agrees almost everywhere
    n = world.chunk_px
    for gr0, gc0 in [(n + 100, 40), (n - 30, 2 * n - 20), (0, 0)]:
        want = world._base_window(gr0, gc0, 64, 64, "aerial")
        got = world.window_ortho(gr0, gc0, 64, 64, "aerial")
        assert np.mean(np.any(got != want, axis=2)) < 0.01


def test_variants_are_deterministic_and_distinct(world) -> None:
    xy = world.grid.center_xy((5, 5))
    a = world.render_aerial(xy, world.grid.tile_m, 64, "aerial@7")
    np.testing.assert_array_equal(a, world.render_aerial(xy, world.grid.tile_m, 64, "aerial@7"))
    b = world.render_aerial(xy, world.grid.tile_m, 64, "aerial@8")
    base = world.render_aerial(xy, world.grid.tile_m, 64)
    assert not np.array_equal(a, b) and not np.array_equal(a, base)
    caps = {k: world.capture(f"ground@{k}") for k in range(40)}
    az = np.array([c.sun_az_deg for c in caps.values()])
    assert len(set(az.round(6))) == 40  # every variant draws its own conditions
    amp = world.config["capture"]["sun_az_amp_deg"] * world.difficulty
    assert np.all(np.abs(az - world.config["capture"]["sun_az_deg"]) <= amp + 1e-9)
    p = world.render_panorama(xy, (16, 64), "ground@3")
    np.testing.assert_array_equal(p, world.render_panorama(xy, (16, 64), "ground@3"))
    assert not np.array_equal(p, world.render_panorama(xy, (16, 64), "ground@4"))
    with pytest.raises(ValueError, match="ground captures"):
        world.render_panorama(xy, (16, 64), "aerial@3")


def test_capture_seed_swaps_conditions_but_not_the_layout() -> None:
    w0 = load_world("singapore", seed=0)
    w5 = load_world("singapore", seed=5, overrides={"capture": {"seed": 0}})
    assert dataclasses.asdict(w5.capture("aerial")) == dataclasses.asdict(w0.capture("aerial"))
    assert dataclasses.asdict(w5.capture(2)) == dataclasses.asdict(w0.capture(2))
    w5own = load_world("singapore", seed=5)
    assert w5own.capture("aerial") != w0.capture("aerial")
    # the layout is the seed's own: the same tiles as the world with its own captures, in shape
    a, b = w5.chunk_layers(0, 0), w5own.chunk_layers(0, 0)
    np.testing.assert_array_equal(a.cls, b.cls)
    assert not np.array_equal(a.cls, w0.chunk_layers(0, 0).cls)


def test_patches_are_chunk_windows_inside_the_split() -> None:
    w = load_world("chicago", seed=1000)
    rng = np.random.default_rng(0)
    boxes = patch_boxes(w, "train", 3, 2, rng)
    x0, _, _, y1 = w.grid.bounds
    for a, b, c, d in boxes:
        assert c - a <= 2 * w.chunk_m + 1e-6 and d - b <= 2 * w.chunk_m + 1e-6
    ds = w.pair_dataset("train", 40, pano_size=(16, 64), seed=0, patches=(3, 2))
    xy = ds.locations_xy
    assert in_split(w, xy, "train").all()
    inside = np.zeros(len(xy), bool)
    for a, b, c, d in ds.region:
        inside |= (xy[:, 0] >= a) & (xy[:, 0] < c) & (xy[:, 1] > b) & (xy[:, 1] <= d)
    assert inside.all()
    # chunk-aligned: every box edge lies on the chunk lattice or on a split boundary
    lattice = {round(x0 + k * w.chunk_m, 6) for k in range(17)}
    assert all(
        round(a, 6) in lattice or not in_split(w, np.array([[a - 1, b + 1]]), "train")[0]
        for a, b, _, _ in ds.region
    )


def test_sample_captures_give_each_sample_its_own_conditions(world) -> None:
    ds = world.pair_dataset("train", 6, pano_size=(16, 64), seed=0, captures="sample")
    keys = {ds.aerial_capture(k) for k in range(6)}
    assert len(keys) == 6 and all(k.startswith("aerial@") for k in keys)
    s = ds[2]
    want = world.render_aerial(s.xy, ds.footprint_m, 64, ds.aerial_capture(2))
    np.testing.assert_array_equal(s.aerial_pos, want)
    np.testing.assert_array_equal(ds[2].ground, s.ground)  # deterministic
    plain = world.pair_dataset("train", 6, pano_size=(16, 64), seed=0)
    assert plain.aerial_capture(2) == "aerial"
    np.testing.assert_array_equal(plain.locations_xy, ds.locations_xy)  # same places
