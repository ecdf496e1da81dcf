"""End to end on the real pipeline: the synthetic Singapore world (256 tiles), a network with
random weights saved as a checkpoint, a few steps, through ``wag run`` and ``wag table``.

The caches (tile embeddings, route panoramas, route queries) live under a temporary data root
shared by the tests of this module, so the second run of a command reuses them.
"""

from __future__ import annotations

import json

import numpy as np
import pandas as pd
import pytest
import torch

from wag.cli import main
from wag.experiments import make_config, run_paths
from wag.experiments.inputs import prepare_inputs
from wag.tiles.cache import cache_root

pytestmark = pytest.mark.slow

N_STEPS = 6


@pytest.fixture(scope="module")
def env(tmp_path_factory):
    from wag.nn import ModelConfig, SiameseNet, save_checkpoint

    root = tmp_path_factory.mktemp("e2e")
    torch.manual_seed(0)
    ckpt = save_checkpoint(
        root / "random.pt", SiameseNet(ModelConfig()), {"preset": "random-weights-test"}
    )
    mp = pytest.MonkeyPatch()
    mp.setenv("WAG_DATA", str(root / "data"))
    yield root, ckpt
    mp.undo()


def args(root, ckpt, *extra):
    return [
        "run",
        "singapore",
        "--runs-dir",
        str(root / "runs"),
        "--quiet",
        "--set",
        f"system.checkpoint={ckpt}",
        "--set",
        "n_particles=2000",
        "--set",
        f"max_steps={N_STEPS}",
        "--set",
        "system.measurement.beta=2.0",
        *extra,
    ]


def test_prepare_inputs_matches_the_world_and_the_network(env):
    from wag.nn.embed import embed_panoramas
    from wag.world import load_world

    root, ckpt = env
    conf = make_config(
        "singapore", "wag", {"system": {"checkpoint": str(ckpt)}, "max_steps": N_STEPS}
    )
    inputs = prepare_inputs(conf, progress=False)
    world = load_world("singapore", seed=0)
    route = world.route("singapore")
    np.testing.assert_array_equal(inputs.truth_xy, route.xy[:N_STEPS])
    assert inputs.grid == world.grid and inputs.tiles.n_tiles == 256
    # the cached query of step 3 is the network's embedding of the panorama rendered there
    from wag.nn import load_checkpoint

    model, _ = load_checkpoint(str(ckpt), device="cpu")
    pano = world.render_panorama(route.xy[3], size=tuple(model.config.pano_hw))
    np.testing.assert_array_equal(inputs.panorama(3), pano)
    np.testing.assert_allclose(inputs.queries[3], embed_panoramas(model, pano[None])[0], atol=1e-5)
    assert inputs.provenance["checkpoint"]["name"] == str(ckpt)
    assert any(cache_root().rglob("pano00000.npy"))


def test_wag_run_twice_is_identical_and_skips(env, capsys):
    root, ckpt = env
    assert (
        main(args(root, ckpt, "--system", "wag", "baseline", "--seeds", "0-1", "--no-rerun")) == 0
    )
    out = capsys.readouterr().out
    assert "16.39 CVM-Net" in out and "5.92" in out  # Table sing_acc next to ours
    p = run_paths(root / "runs", "singapore", "wag", 1)
    first = pd.read_parquet(p["table"])
    s = json.loads(p["summary"].read_text())
    assert s["metrics"]["n_steps"] == N_STEPS and s["config"]["n_particles"] == 2000
    assert s["provenance"]["measurement"] == {"kind": "gaussian", "sigma": 0.1, "fit": None}
    sb = json.loads(run_paths(root / "runs", "singapore", "baseline", 1)["summary"].read_text())
    assert sb["provenance"]["measurement"]["beta"] == 2.0
    # singapore starts exactly at the truth: step 0 has no odometry, every particle sits at
    # float32(truth_0) with equal weights, so the estimate is the float32 pairwise sum of N
    # equal products p * w32: relative error <= (16 + 3 + log2(N / 128) + 3) 2^-24 (numpy's
    # blocks of 128 over 8 accumulators, the pairwise levels, then float32(truth), float32(1/N),
    # the product) ~ 1.5e-6, times |truth_0| = 1.24 km: <= 2 mm. Measured 0.15 mm (2 ulps).
    assert first["error_m"][0] < 0.005
    mtime = p["summary"].stat().st_mtime_ns
    assert main(args(root, ckpt, "--system", "wag", "--seeds", "1", "--no-rerun")) == 0
    assert p["summary"].stat().st_mtime_ns == mtime  # up to date: skipped
    assert (
        main(args(root, ckpt, "--system", "wag", "--seeds", "1", "--no-rerun", "--overwrite")) == 0
    )
    again = pd.read_parquet(p["table"])
    timing = [c for c in first.columns if c.startswith("t_")]
    pd.testing.assert_frame_equal(first.drop(columns=timing), again.drop(columns=timing))
    assert main(["table", "--runs-dir", str(root / "runs"), "singapore", "--precision"]) == 0
    table = capsys.readouterr().out
    assert "singapore" in table and "baseline" in table
    assert "after conv. (m)" in table and "odometry (m)" in table  # the precision table


def test_wag_run_writes_a_rerun_recording(env):
    from wag.rerun_log import read_steps

    root, ckpt = env
    assert main(args(root, ckpt, "--system", "wag", "--seeds", "2")) == 0
    rrd = run_paths(root / "runs", "singapore", "wag", 2)["rrd"]
    steps = read_steps(rrd)
    assert any(v == list(range(N_STEPS)) for v in steps.values())
    # the network's input and the larger view for people, both at every step
    assert steps["ground/panorama"] == steps["ground/panorama_view"] == list(range(N_STEPS))


def test_tile_database_renders_once_for_several_networks(env, monkeypatch):
    from wag.nn import ModelConfig, SiameseNet
    from wag.nn.embed import embed_tiles
    from wag.tiles import cache as cache_mod
    from wag.world import load_world

    world = load_world("singapore", seed=0)
    torch.manual_seed(1)
    a, b = SiameseNet(ModelConfig()).eval(), SiameseNet(ModelConfig()).eval()
    calls = []
    real = world.iter_tiles

    def counting(*args, **kw):
        calls.append(1)
        yield from real(*args, **kw)

    monkeypatch.setattr(world, "iter_tiles", counting)
    monkeypatch.setattr(cache_mod, "TILE_BLOCK", 100)  # 3 blocks of the 256 tiles
    px = ModelConfig().aerial_px
    got = cache_mod.tile_embeddings(world, {"a": a, "b": b}, px, progress=False)
    # one rendering per block, shared by both networks, and one of the spot check's tiles
    assert len(calls) == 3 + 1
    monkeypatch.setattr(world, "iter_tiles", real)
    for name, model in (("a", a), ("b", b)):
        want, _ = embed_tiles(world, model, size_px=px, cache_dir=False, progress=False)
        np.testing.assert_allclose(got[name], want, atol=1e-5)
    again = cache_mod.tile_embeddings(world, {"a": a}, px, progress=False)  # from the cache
    np.testing.assert_array_equal(again["a"], got["a"])


def test_a_tile_database_whose_rows_belong_to_other_tiles_is_refused(env, monkeypatch):
    """A cache written outside ``embed_tiles`` with its rows in the order tiles were asked for
    (``iter_tiles`` yields them in chunk order), its checksum rewritten to match: the spot check
    embeds a few tiles afresh, names the folder, and a rebuild gives the true rows back."""
    import hashlib
    import shutil

    from wag.nn import ModelConfig, SiameseNet
    from wag.nn.embed import EmbeddingCacheError, embed_tiles
    from wag.tiles import cache as cache_mod
    from wag.world import load_world

    world = load_world("singapore", seed=0)
    torch.manual_seed(7)
    model = SiameseNet(ModelConfig()).eval()
    px = ModelConfig().aerial_px
    good = cache_mod.tile_embeddings(world, {"m": model}, px, progress=False)["m"]
    want, _ = embed_tiles(world, model, size_px=px, cache_dir=False, progress=False)
    np.testing.assert_allclose(good, want, atol=1e-5)  # the independent in-memory path
    folder = cache_mod.tile_embeddings_folder(world, model, px)
    block = folder / "block000"
    scrambled = good[np.random.default_rng(0).permutation(len(good))]
    np.save(block / "embeddings.npy", scrambled)
    meta = json.loads((block / "meta.json").read_text())
    meta["embeddings_sha256"] = hashlib.sha256(scrambled.tobytes()).hexdigest()
    (block / "meta.json").write_text(json.dumps(meta))
    monkeypatch.setattr(cache_mod, "_SPOT_CHECKED", set())  # a fresh process
    with pytest.raises(EmbeddingCacheError, match="belong to other tiles") as err:
        cache_mod.tile_embeddings(world, {"m": model}, px, progress=False)
    assert str(folder) in str(err.value) and "Delete" in str(err.value)
    shutil.rmtree(folder)
    again = cache_mod.tile_embeddings(world, {"m": model}, px, progress=False)["m"]
    np.testing.assert_array_equal(again, good)


def test_demo_renders_each_route_panorama_once_for_every_network(monkeypatch, tmp_path):
    """``wag demo``'s systems on one route (WAG, the baseline and dead reckoning: two networks):
    each panorama rendered once at the networks' input size and once at the larger view of the
    Rerun recording, both networks embedding the same renders; a second demo renders none."""
    from collections import Counter

    from wag.cli.experiments import DEMO_SYSTEMS
    from wag.experiments.runner import run_many
    from wag.system import fits as fits_mod
    from wag.tiles import cache as cache_mod
    from wag.world import load_world

    monkeypatch.setenv("WAG_DATA", str(tmp_path / "data"))  # nothing cached yet
    monkeypatch.setattr(cache_mod, "CHUNK", 4)  # route panoramas rendered 4 at a time
    world_cls = type(load_world("singapore", seed=0))
    real = world_cls.render_panorama
    renders: Counter = Counter()

    def counting(self, xy, size=(64, 256), *args, **kw):
        renders[(tuple(size), float(xy[0]), float(xy[1]))] += 1
        return real(self, xy, size, *args, **kw)

    monkeypatch.setattr(world_cls, "render_panorama", counting)
    small = {"max_steps": 3, "n_particles": 500}

    def demo():
        return run_many(
            ["singapore"], DEMO_SYSTEMS, [0], tmp_path / "runs", small, progress=False, log=None
        )

    assert {o.system for o in demo()} == set(DEMO_SYSTEMS)
    assert set(renders.values()) == {1}  # none twice
    nets = {make_config("singapore", s)["system"]["checkpoint"] for s in DEMO_SYSTEMS}
    hw = {tuple(fits_mod.checkpoint_for(n)[0].config.pano_hw) for n in nets}
    assert len(nets) == 2 and len(hw) == 1  # two networks, one input size
    sizes = Counter(size for size, _, _ in renders)
    assert sizes == {hw.pop(): 4, cache_mod.VIEW_HW: 4}  # one chunk of each size
    renders.clear()
    assert not any(o.ran for o in demo()) and not renders


def test_map_from_the_tile_rendering_equals_the_worlds_map(env, monkeypatch):
    from wag.nn import ModelConfig, SiameseNet
    from wag.tiles import cache as cache_mod
    from wag.world import load_world

    world = load_world("singapore", seed=0)
    monkeypatch.setattr(cache_mod, "MAP_PX", 256)  # 16 px a tile: strips are kept
    torch.manual_seed(2)
    cache_mod.tile_embeddings(
        world, {"c": SiameseNet(ModelConfig()).eval()}, ModelConfig().aerial_px, progress=False
    )
    monkeypatch.setattr(world, "render_map", None)  # must not be needed
    got = cache_mod.map_image(world)
    monkeypatch.undo()
    want = load_world("singapore", seed=0).render_map(256)
    assert got.shape == want.shape == (256, 256, 3)
    assert np.abs(got.astype(int) - want.astype(int)).max() <= 1


def test_figures_and_runs_read_one_map_cache(env):
    from wag.studies.runs import cached_map
    from wag.tiles import cache as cache_mod
    from wag.world import load_world

    world = load_world("singapore", seed=0)
    path = cache_root() / cache_mod.world_key(world) / "map-128.png"
    assert cache_mod.map_image(world, 128, render=False) is None and not path.exists()
    got = cached_map("singapore", 128, quick=True)  # the figures' map: rendered once, cached
    np.testing.assert_array_equal(got, world.render_map(128))
    assert path.exists()
    # the runs' map function reads the same file back, with no rendering
    np.testing.assert_array_equal(cache_mod.map_image(world, 128, render=False), got)


class _Bar:
    """A stand-in for ``tqdm``: records its total, start and updates."""

    made: list[_Bar] = []

    def __init__(self, *args, total=None, initial=0, disable=False, **kw) -> None:
        self.total, self.initial, self.disable, self.updates = total, initial, disable, []
        _Bar.made.append(self)

    def update(self, n: int = 1) -> None:
        self.updates.append(int(n))

    def close(self) -> None:
        pass


def test_one_progress_bar_over_all_tiles_starting_at_the_cached_ones(env, monkeypatch, tmp_path):
    import tqdm.auto

    from wag.nn import ModelConfig, SiameseNet
    from wag.nn import embed as embed_mod
    from wag.tiles import cache as cache_mod
    from wag.world import load_world

    world = load_world("singapore", seed=0)
    torch.manual_seed(3)
    a, b = SiameseNet(ModelConfig()).eval(), SiameseNet(ModelConfig()).eval()
    px = ModelConfig().aerial_px
    monkeypatch.setattr(cache_mod, "TILE_BLOCK", 100)  # 3 blocks of the 256 tiles
    monkeypatch.setattr(embed_mod, "CHUNK_TILES", 100)
    monkeypatch.setattr(embed_mod, "tqdm", _Bar)
    monkeypatch.setattr(tqdm.auto, "tqdm", _Bar)
    cache_mod.tile_embeddings(world, {"a": a}, px, progress=False)  # network a is cached
    _Bar.made = []
    cache_mod.tile_embeddings(world, {"a": a, "b": b}, px, progress=True)
    (bar,) = [m for m in _Bar.made if not m.disable]
    assert (bar.total, bar.initial, sum(bar.updates)) == (512, 256, 256)
    # wag embed: one bar over the chunks of one cache, starting at the chunks already there
    emb, _ = embed_mod.embed_tiles(world, a, px, cache_dir=tmp_path / "c", progress=False)
    (tmp_path / "c" / "embeddings.npy").unlink()  # as if interrupted after the first chunk
    np.save(tmp_path / "c" / "part00000.npy", emb[:100])
    _Bar.made = []
    again, _ = embed_mod.embed_tiles(world, a, px, cache_dir=tmp_path / "c", progress=True)
    (bar,) = _Bar.made
    assert (bar.total, bar.initial, sum(bar.updates)) == (256, 100, 156)
    np.testing.assert_array_equal(again, emb)
