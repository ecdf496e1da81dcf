"""wag offsets: the lattice, the similarities against a per-crop loop, the summary against a
known profile, the figure and the command."""

import numpy as np
import pytest

from wag.studies.offsets import (
    format_offsets,
    offset_lattice,
    offset_similarities,
    summarize_offsets,
)


def test_offset_lattice_is_a_square_with_its_centre() -> None:
    o = offset_lattice(20.0, 10.0)
    assert o.shape == (25, 2)
    assert np.array_equal(o[12], [0.0, 0.0])  # the centre, row-major from the north-west
    assert np.array_equal(o[0], [-20.0, 20.0]) and np.array_equal(o[-1], [20.0, -20.0])
    assert len({tuple(p) for p in o}) == 25
    with pytest.raises(ValueError):
        offset_lattice(10.0, 0.0)


def test_summary_of_a_known_profile() -> None:
    """s = 1 - (d / 50 m)^2 for every query, d the offset's distance: the drop is (d / 50)^2,
    sigma = 0.1 is first reached at d >= 50 sqrt(0.1) = 15.8 m (the 20 m bin), the best crop is
    the centre."""
    o = offset_lattice(40.0, 10.0)
    d = np.hypot(o[:, 0], o[:, 1])
    sims = np.tile(1.0 - (d / 50.0) ** 2, (3, 1))
    r = summarize_offsets(o, sims, sigma=0.1)
    np.testing.assert_allclose(r["mean_drop"], (d / 50.0) ** 2)
    k = np.isclose(r["radius_m"], 30.0)  # the bin of distances rounding to 30 m
    in_bin = np.round(d / 10.0) == 3
    np.testing.assert_allclose(r["drop_median"][k], np.median((d[in_bin] / 50.0) ** 2))
    assert r["sigma_radius_m"] == 20.0
    assert r["argmax_median_m"] == 0.0 and r["within_10m"] == 1.0
    shifted = np.tile(1.0 - (np.hypot(o[:, 0] - 20.0, o[:, 1]) / 50.0) ** 2, (2, 1))
    assert summarize_offsets(o, shifted)["argmax_median_m"] == 20.0  # the peak 20 m east
    with pytest.raises(ValueError, match="include"):
        summarize_offsets(o + 1.0, sims)


@pytest.fixture(scope="module")
def shipped(tmp_path_factory):
    from wag.nn.checkpoint import checkpoint_for
    from wag.world.world import world_for

    mp = pytest.MonkeyPatch()
    mp.setenv("WAG_DATA", str(tmp_path_factory.mktemp("offsets")))
    yield world_for("chicago", 0), checkpoint_for("trinomial")[0]
    mp.undo()


def test_offset_similarities_equal_a_per_crop_loop(shipped) -> None:
    from wag.nn.embed import embed_aerial_images, embed_panoramas

    world, model = shipped
    rng = np.random.default_rng(0)
    xy = world.sample_street_xy(2, rng, split="test")
    panos = np.stack([world.render_panorama(p, size=model.config.pano_hw) for p in xy])
    o = offset_lattice(30.0, 30.0)
    got = offset_similarities(world, model, xy, panos, o)
    for q in range(2):
        g = embed_panoramas(model, panos[q : q + 1])[0]
        for k, off in enumerate(o):
            crop = world.render_aerial(xy[q] + off, world.grid.tile_m, model.config.aerial_px)
            want = float(embed_aerial_images(model, crop[None])[0] @ g)
            assert got[q, k] == pytest.approx(want, abs=1e-5)


def test_command_prints_the_summary_and_writes_the_figure(shipped, tmp_path, capsys) -> None:
    from wag.cli import main

    fig = tmp_path / "offsets.png"
    args = ["offsets", "trinomial", "--world-seed", "0", "--queries", "2", "--half", "20"]
    assert main([*args, "--step", "10", "--figure", str(fig), "-q"]) == 0
    out = capsys.readouterr().out
    assert "trinomial" in out and "argmax" in out and fig.stat().st_size > 10_000
    assert main(["offsets", "no-such-net", "-q"]) == 2
    assert "no-such-net" in capsys.readouterr().err


def test_format_offsets_says_never_when_sigma_is_not_reached() -> None:
    o = offset_lattice(20.0, 10.0)
    flat = np.ones((2, len(o)))
    r = {"world_seed": 7, "preset": "chicago", "offsets": o, "networks": {}}
    r["networks"]["flat"] = {"sims": flat, **summarize_offsets(o, flat)}
    assert "never" in format_offsets(r)
