"""Caches that cannot lie (issue 25, section 2): every cache file an experiment reads has its
sha256 recorded beside it and is checked on each read; one replaced (even by other valid data),
truncated or junk is rebuilt from its inputs, never used, and never a traceback.

A stand-in world renders each panorama and map as a deterministic function of its position, and
a stand-in network embeds a panorama as its normalised pixel sums, so every rebuilt value is
checked against an independent computation.
"""

from __future__ import annotations

import json
import logging
from dataclasses import dataclass

import numpy as np
import pytest
import torch

from wag.errors import is_user_error
from wag.io import (
    CacheError,
    checked_path,
    checksum_path,
    load_npy_bytes,
    read_checked,
    save_npy_checked,
    write_json_checked,
)
from wag.system import fits as fits_mod
from wag.tiles import cache as cache_mod

HW = (4, 8)
DIM = 6


@dataclass
class Route:
    name: str
    xy: np.ndarray


class World:
    """Panoramas and maps as functions of where they are taken; counts its renders."""

    preset, seed, version, config = "stand-in", 0, "test-1", {"a": 1}

    def __init__(self) -> None:
        self.panoramas = 0
        self.maps = 0

    def render_panorama(self, xy, size=HW):
        self.panoramas += 1
        v = (np.arange(size[0] * size[1] * 3) + 7 * xy[0] + 3 * xy[1]) % 251
        return v.reshape(*size, 3).astype(np.uint8)

    def render_map(self, size_px: int) -> np.ndarray:
        self.maps += 1
        return (
            (np.arange(size_px * size_px * 3) % 256).astype(np.uint8).reshape(size_px, size_px, 3)
        )


class Net:
    """The network's identity (its weights) and input size; embedding is :func:`embed`."""

    class config:  # noqa: N801 - the attribute the code reads
        pano_hw = HW

    def state_dict(self) -> dict:
        return {"w": torch.arange(4.0)}


def embed(model, panos: np.ndarray) -> np.ndarray:
    """The stand-in network: normalised sums of ``DIM`` slices of each panorama's pixels."""
    flat = panos.reshape(len(panos), -1).astype(np.float64)
    e = np.stack([s.sum(axis=1) + 1.0 for s in np.array_split(flat, DIM, axis=1)], axis=1)
    return (e / np.linalg.norm(e, axis=1, keepdims=True)).astype(np.float32)


@pytest.fixture
def stand_in(tmp_path, monkeypatch):
    import wag.nn.embed as embed_mod

    monkeypatch.setenv("WAG_DATA", str(tmp_path / "data"))
    calls: list[int] = []

    def counted(model, panos):
        calls.append(len(panos))
        return embed(model, panos)

    monkeypatch.setattr(embed_mod, "embed_panoramas", counted)
    n = cache_mod.CHUNK + 5  # two chunks
    route = Route("r", np.c_[np.arange(n) * 10.0, np.arange(n) * 3.0])
    return World(), route, Net(), calls


def expected(world, route, n):
    panos = np.stack([World().render_panorama(p) for p in route.xy[:n]])
    return panos, embed(None, panos)


def test_a_replaced_query_cache_is_rebuilt_not_used(stand_in, caplog):
    world, route, net, calls = stand_in
    n = len(route.xy)
    first = cache_mod.route_embeddings(world, route, net, n, progress=False)
    panos, want = expected(world, route, n)
    np.testing.assert_array_equal(first.panoramas, panos)
    np.testing.assert_allclose(first.embeddings, want, atol=1e-6)
    assert calls == [cache_mod.CHUNK, 5]
    (chunk,) = first.folder.glob("query00000-*.npy")
    # other valid unit vectors, same shape and dtype (the case that changed results silently)
    rng = np.random.default_rng(0)
    other = rng.standard_normal((cache_mod.CHUNK, DIM)).astype(np.float32)
    np.save(chunk, other / np.linalg.norm(other, axis=1, keepdims=True))
    with caplog.at_level(logging.WARNING, logger="wag.cache"):
        again = cache_mod.route_embeddings(world, route, net, n, progress=False)
    np.testing.assert_allclose(again.embeddings, want, atol=1e-6)
    assert calls == [cache_mod.CHUNK, 5, cache_mod.CHUNK]  # that chunk alone recomputed
    assert "does not match its recorded sha256" in caplog.text and chunk.name in caplog.text
    # the cache is whole again: the next read recomputes nothing, renders nothing
    renders = world.panoramas
    np.testing.assert_allclose(
        cache_mod.route_embeddings(world, route, net, n, progress=False).embeddings, want
    )
    assert len(calls) == 3 and world.panoramas == renders


@pytest.mark.parametrize("damage", ["truncated", "junk", "no record", "bad record"])
def test_a_damaged_query_or_panorama_chunk_is_rebuilt(stand_in, damage):
    world, route, net, calls = stand_in
    n = len(route.xy)
    folder = cache_mod.route_embeddings(world, route, net, n, progress=False).folder
    panos, want = expected(world, route, n)
    (query,) = folder.glob("query00001-*.npy")
    pano = folder / "pano00000.npy"
    for path in (query, pano):
        if damage == "truncated":
            path.write_bytes(path.read_bytes()[: path.stat().st_size // 2])
        elif damage == "junk":
            path.write_bytes(b"not an array")
        elif damage == "no record":  # as written before records were kept
            checksum_path(path).unlink()
        else:
            checksum_path(path).write_text("0" * 64 + "  " + path.name + "\n")
    before = world.panoramas
    again = cache_mod.route_embeddings(world, route, net, n, progress=False)
    np.testing.assert_array_equal(again.panoramas, panos)
    np.testing.assert_allclose(again.embeddings, want, atol=1e-6)
    assert world.panoramas - before == cache_mod.CHUNK  # the first chunk re-rendered
    assert calls[2:] == [5]  # the damaged query chunk alone recomputed
    # both files are whole again, with their records
    np.testing.assert_array_equal(read_checked(pano, load_npy_bytes), panos[: cache_mod.CHUNK])
    np.testing.assert_allclose(read_checked(query, load_npy_bytes), want[cache_mod.CHUNK :])


def test_an_unreadable_route_record_is_one_line_naming_the_folder(stand_in):
    world, route, net, _ = stand_in
    folder = cache_mod.route_embeddings(world, route, net, 3, progress=False).folder
    (folder / "route.json").write_text("{ junk")
    with pytest.raises(CacheError, match="route.json is unreadable") as info:
        cache_mod.route_embeddings(world, route, net, 3, progress=False)
    assert is_user_error(info.value) and f"delete {folder}" in str(info.value)
    assert "\n" not in str(info.value)
    (folder / "route.json").write_text(json.dumps({"xy_sha256": "other"}))
    with pytest.raises(CacheError, match="other route points"):
        cache_mod.route_embeddings(world, route, net, 3, progress=False)


@pytest.mark.parametrize("damage", ["junk", "flipped", "no record"])
def test_a_junk_map_is_rebuilt_or_none_without_rendering(tmp_path, monkeypatch, damage):
    monkeypatch.setenv("WAG_DATA", str(tmp_path / "data"))
    world = World()
    want = World().render_map(32)
    np.testing.assert_array_equal(cache_mod.map_image(world, 32), want)
    path = cache_mod.cache_root() / cache_mod.world_key(world) / "map-32.png"
    assert world.maps == 1 and path.exists()
    if damage == "junk":
        path.write_bytes(b"\x89PNG junk")
    elif damage == "flipped":
        data = bytearray(path.read_bytes())
        data[len(data) // 2] ^= 0xFF
        path.write_bytes(bytes(data))
    else:
        checksum_path(path).unlink()
    assert cache_mod.map_image(world, 32, render=False) is None  # not used, no traceback
    np.testing.assert_array_equal(cache_mod.map_image(world, 32), want)  # rebuilt
    assert world.maps == 2
    np.testing.assert_array_equal(cache_mod.map_image(world, 32, render=False), want)


def test_map_strips_are_checked_before_the_map_is_made_from_them(tmp_path, monkeypatch):
    from wag.geo import TileGrid

    monkeypatch.setenv("WAG_DATA", str(tmp_path / "data"))
    monkeypatch.setattr(cache_mod, "MAP_PX", 4)
    world = World()
    world.grid = TileGrid((0.0, 0.0), 10.0, 2, 2)  # 2 px a tile
    small = np.arange(4 * 2 * 2 * 3, dtype=np.uint8).reshape(4, 2, 2, 3)
    strip = cache_mod.cache_root() / cache_mod.world_key(world) / "map-strips-2px/block000.npz"
    with checked_path(strip, suffix=".npz") as tmp:
        np.savez(tmp, flat=np.arange(4), small=small)
    got = cache_mod._map_from_strips(world)
    want = small.reshape(2, 2, 2, 2, 3).transpose(0, 2, 1, 3, 4).reshape(4, 4, 3)
    np.testing.assert_array_equal(got, want)
    with open(strip, "r+b") as fh:  # one byte flipped, same size
        fh.seek(strip.stat().st_size - 30)
        b = fh.read(1)
        fh.seek(-1, 1)
        fh.write(bytes([b[0] ^ 0xFF]))
    assert cache_mod._map_from_strips(world) is None  # not trusted: the map is rendered instead


def test_a_tampered_measurement_fit_is_refitted(tmp_path, monkeypatch):
    """A cached fit whose beta was edited is not used: with ``compute=False`` there is no fit,
    otherwise it is refitted, the maximum-likelihood beta ``1 / mean(d)`` of the pairs."""
    monkeypatch.setenv("WAG_DATA", str(tmp_path / "data"))
    monkeypatch.setattr(fits_mod, "checkpoint_sha256", lambda name: "ab" * 32)
    monkeypatch.setattr(fits_mod, "fit_worlds", lambda name: [("stand-in", 0)])
    monkeypatch.setattr(fits_mod, "world_for", lambda preset, seed=0: World())
    monkeypatch.setattr(fits_mod, "checkpoint_for", lambda name: (Net(), {}))
    d = np.array([0.5, 1.0, 2.5, 4.0])
    z = np.array([0.1, 0.2, 0.3, 0.0])
    monkeypatch.setattr(fits_mod, "validation_pairs", lambda *a, **k: {"dist_true": d, "z": z})
    fit = fits_mod.measurement_fit("net", progress=False, use_shipped=False)
    assert fit["source"] == "computed" and fit["beta"] == pytest.approx(1 / d.mean())
    (path,) = (cache_mod.cache_root() / "measurement").glob("*.json")
    again = fits_mod.measurement_fit("net", progress=False, use_shipped=False)
    assert again["source"] == "cache" and again["beta"] == pytest.approx(1 / d.mean())
    doc = json.loads(path.read_text())
    path.write_text(json.dumps({**doc, "beta": 9.0}, indent=2, sort_keys=True) + "\n")
    assert fits_mod.measurement_fit("net", False, use_shipped=False, compute=False) is None
    refit = fits_mod.measurement_fit("net", progress=False, use_shipped=False)
    assert refit["source"] == "computed" and refit["beta"] == pytest.approx(1 / d.mean())


def test_read_checked_trusts_only_the_recorded_bytes(tmp_path):
    path = tmp_path / "a.npy"
    arr = np.arange(10, dtype=np.float32)
    save_npy_checked(path, arr)
    rec = checksum_path(path).read_text().split()
    import hashlib

    assert rec == [hashlib.sha256(path.read_bytes()).hexdigest(), "a.npy"]  # sha256sum format
    np.testing.assert_array_equal(read_checked(path, load_npy_bytes), arr)
    np.save(path, arr[::-1].copy())  # same size, other values
    assert read_checked(path, load_npy_bytes) is None
    assert read_checked(tmp_path / "absent.npy", load_npy_bytes) is None
    j = write_json_checked(tmp_path / "f.json", {"beta": 1.5})
    assert read_checked(j, json.loads) == {"beta": 1.5}
    j.write_text('{"beta": 2.5}')
    assert read_checked(j, json.loads) is None


def test_a_flipped_dense_database_block_is_rebuilt(tmp_path, monkeypatch):
    import wag.nn.embed as embed_mod
    from wag.geo import TileGrid
    from wag.tiles import dense

    class Aerial:
        grid = TileGrid((0.0, 0.0), 10.0, 3, 3)

        def render_aerial(self, center, fp, size):
            v = np.arange(size * size * 3) + int(center[0] * 7 + center[1] * 3)
            return (v % 256).astype(np.uint8).reshape(size, size, 3)

    class AerialNet:
        class config:  # noqa: N801
            aerial_px = 4

    calls: list[int] = []

    def embed_images(model, images):
        calls.append(len(images))
        e = images.reshape(len(images), -1, 3).mean(axis=1) + 1.0
        return (e / np.linalg.norm(e, axis=1, keepdims=True)).astype(np.float32)

    monkeypatch.setattr(embed_mod, "embed_aerial_images", embed_images)
    folder = tmp_path / "dense"
    _, first = dense.dense_embeddings(Aerial(), AerialNet(), 10.0, 10.0, False, folder)
    _, none = dense.dense_embeddings(Aerial(), AerialNet(), 10.0, 10.0, False, None)  # no cache
    np.testing.assert_array_equal(first, none)
    assert calls == [9, 9]
    block = folder / "block000-000.npy"
    data = bytearray(block.read_bytes())
    data[-5] ^= 0x40  # one value changed, same size
    block.write_bytes(bytes(data))
    _, again = dense.dense_embeddings(Aerial(), AerialNet(), 10.0, 10.0, False, folder)
    np.testing.assert_array_equal(again, first)
    assert calls == [9, 9, 9]  # rebuilt, not read
    dense.dense_embeddings(Aerial(), AerialNet(), 10.0, 10.0, False, folder)
    assert calls == [9, 9, 9]  # and whole again


def test_data_verify_reports_a_changed_cache(stand_in, capsys):
    from wag.cli import main
    from wag.io import changed_records

    world, route, net, _ = stand_in
    folder = cache_mod.route_embeddings(world, route, net, len(route.xy), progress=False).folder
    root = cache_mod.cache_root().parent
    assert changed_records(root) == (4, [])  # 2 panorama and 2 query chunks
    (chunk,) = folder.glob("query00000-*.npy")
    e = np.load(chunk)
    np.save(chunk, -e)  # other unit vectors
    assert changed_records(root) == (4, [chunk])
    main(["data", "verify"])
    out = capsys.readouterr().out
    assert f"CHANGED  {chunk}: does not match its recorded sha256" in out
    assert "caches: 4 file(s) checked, 1 changed" in out and "all verified" not in out
    cache_mod.route_embeddings(world, route, net, len(route.xy), progress=False)  # rebuilt
    assert changed_records(root) == (4, [])
