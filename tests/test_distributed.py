"""Ray (:mod:`wag.distributed`) on a local instance with 2 CPUs: the tile database from Ray Data
is the local path's file, byte for byte, and resumes; a sweep of Ray tasks writes the runs a local
sweep writes; the errors name the fix.

The world is synthetic Singapore (256 tiles) with the shipped trinomial network; the cache chunk
is cut to 64 tiles so the tiles make four chunks (the driver cuts them; the actors embed
whatever chunk they are given).
"""

from __future__ import annotations

import hashlib
import json
import sys

import numpy as np
import pandas as pd
import pytest

from wag.errors import UserError

ray = pytest.importorskip("ray", reason="the distributed extra: pip install -e '.[distributed]'")
pytestmark = pytest.mark.slow

CHUNK = 64


@pytest.fixture(scope="module")
def cluster():
    from wag.distributed.cluster import connect

    r = connect(num_cpus=2)
    yield r
    r.shutdown()


def _embedder(world, model, workers=None, stages="auto"):
    from wag.distributed import tile_runners

    return tile_runners(workers=workers, stages=stages)(world, "trinomial", model)


@pytest.mark.usefixtures("wag_data")
def test_ray_tile_database_is_the_local_file_and_resumes(cluster, tmp_path, monkeypatch):
    from wag.nn import embed
    from wag.nn.checkpoint import checkpoint_for
    from wag.world import load_world

    monkeypatch.setattr(embed, "CHUNK_TILES", CHUNK)
    world = load_world("singapore", seed=0)
    model, _ = checkpoint_for("trinomial")
    px = model.config.aerial_px
    local, _ = embed.embed_tiles(world, model, px, cache_dir=tmp_path / "local", progress=False)

    # a job killed after two chunks: they are saved, nothing else is
    class Killed(Exception):
        pass

    def dies_after_two(todo, save, bar):
        for c, sub in todo[:2]:
            save(c, embed._embed_range(world, model, sub, px, 256, bar))
        raise Killed

    folder = tmp_path / "ray"
    with pytest.raises(Killed):
        embed.embed_tiles(world, model, px, cache_dir=folder, progress=False, runner=dies_after_two)
    assert sorted(p.name for p in folder.glob("part*.npy")) == ["part00000.npy", "part00001.npy"]
    assert not (folder / "embeddings.npy").exists() and not list(folder.glob("*.tmp*"))

    runner = _embedder(world, model, workers=2)
    got, _ = embed.embed_tiles(world, model, px, cache_dir=folder, progress=False, runner=runner)
    assert runner.stats["tiles"] == 256 - 2 * CHUNK  # only the missing chunks went to Ray
    assert runner.stats["workers"] == 2
    assert (folder / "embeddings.npy").read_bytes() == (
        tmp_path / "local/embeddings.npy"
    ).read_bytes()
    meta = json.loads((folder / "meta.json").read_text())
    assert meta["embeddings_sha256"] == hashlib.sha256(local.tobytes()).hexdigest()
    assert meta == json.loads((tmp_path / "local/meta.json").read_text())
    np.testing.assert_array_equal(got, local)
    assert not list(folder.glob("part*.npy"))

    # two stages (a GPU cluster's layout, forced here on CPUs): render tasks, then the actors
    two = _embedder(world, model, workers=2, stages=2)
    embed.embed_tiles(world, model, px, cache_dir=tmp_path / "two", progress=False, runner=two)
    assert two.stats["stages"] == 2 and two.stats["tiles"] == 256
    assert (tmp_path / "two/embeddings.npy").read_bytes() == (
        tmp_path / "local/embeddings.npy"
    ).read_bytes()


def test_wag_embed_ray_builds_the_database_wag_run_uses(cluster, wag_data, capsys, monkeypatch):
    from wag.cli import main
    from wag.nn import embed
    from wag.system import fits as fits_mod
    from wag.tiles import cache as cache_mod

    assert main(["embed", "singapore", "trinomial", "--no-progress"]) == 0
    local = json.loads(capsys.readouterr().out)
    cache = wag_data / "cache"
    cache.rename(cache.with_name("cache-local"))  # the Ray run starts from an empty cache
    assert main(["embed", "singapore", "trinomial", "--no-progress", "--ray"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["embeddings_sha256"] == local["embeddings_sha256"]
    assert out["ray"] is True and out["cache"] == local["cache"]
    # the experiments read that database as it is: nothing is embedded again
    monkeypatch.setattr(embed, "_embed_range", None)
    world = fits_mod.world_for("singapore", 0)
    model, _ = fits_mod.checkpoint_for("trinomial")
    e = cache_mod.tile_embeddings(world, {"trinomial": model}, model.config.aerial_px, False)
    assert hashlib.sha256(e["trinomial"].tobytes()).hexdigest() == out["embeddings_sha256"]


SWEEP = dict(experiments=["singapore"], systems=["wag", "baseline"], seeds=[0, 1])
OVERRIDES = {"n_particles": 2000, "max_steps": 6}


def _frames(runs_dir):
    out = {}
    for p in sorted((runs_dir / "singapore").glob("*.parquet")):
        t = pd.read_parquet(p)
        out[p.stem] = t.drop(columns=[c for c in t.columns if c.startswith("t_")])
    return out


@pytest.mark.usefixtures("wag_data")
def test_ray_sweep_writes_the_local_runs(cluster, tmp_path):
    from wag.distributed.sweep import RaySweep
    from wag.experiments.runner import run_many

    def run(where, **kw):
        return run_many(
            **SWEEP, runs_dir=tmp_path / where, overrides=OVERRIDES, progress=False, log=None, **kw
        )

    local = run("local", rerun=False)
    on_ray = run("ray", rerun="first", executor=RaySweep())
    assert [(o.system, o.seed, o.ran) for o in on_ray] == [(o.system, o.seed, o.ran) for o in local]
    a, b = _frames(tmp_path / "local"), _frames(tmp_path / "ray")
    assert list(a) == list(b) and len(a) == 4
    for k in a:  # every column but the timings, exactly
        pd.testing.assert_frame_equal(a[k], b[k], check_exact=True)
    for o, p in zip(local, on_ray):
        sa, sb = json.loads(o.summary.read_text()), json.loads(p.summary.read_text())
        assert sa["config_hash"] == sb["config_hash"] and sa["metrics"] == sb["metrics"]
        assert sa["init"] == sb["init"] and sa["fingerprint"] == sb["fingerprint"]
        ca, cb = (np.load(str(x).replace(".json", "-clouds.npz")) for x in (o.summary, p.summary))
        for key in ca:
            np.testing.assert_array_equal(ca[key], cb[key])
    assert (tmp_path / "ray/singapore/wag-seed0.rrd").stat().st_size > 0  # the first seed's only
    assert not (tmp_path / "ray/singapore/wag-seed1.rrd").exists()
    # done runs are skipped without a task
    again = run("ray", rerun="first", executor=RaySweep())
    assert not any(o.ran for o in again)


def test_wag_run_ray_and_table(cluster, tmp_path, wag_data, capsys):
    from wag.cli import main

    runs = str(tmp_path / "runs")
    cmd = ["run", "singapore", "--runs-dir", runs, "--quiet", "--no-rerun", "--ray"]
    cmd += ["--set", "n_particles=2000", "--set", "max_steps=4"]
    assert main(cmd) == 0  # an empty data root: the tile database is embedded on Ray first
    assert "1 run made" in capsys.readouterr().out
    assert list((wag_data / "cache" / "embeddings").rglob("block000/embeddings.npy"))
    assert main(["table", "--runs-dir", runs, "singapore"]) == 0
    assert "singapore" in capsys.readouterr().out


def test_shared_storage_missing_is_a_clear_error(tmp_path):
    from wag.distributed.cluster import check_shared

    assert check_shared(tmp_path, "--runs-dir", write=True) == tmp_path
    with pytest.raises(UserError, match="--runs-dir .*does not exist on node .*every node mounts"):
        check_shared(tmp_path / "nowhere", "--runs-dir")


def test_without_ray_the_error_says_how_to_install(monkeypatch, capsys):
    from wag.cli import main

    monkeypatch.setitem(sys.modules, "ray", None)
    assert main(["run", "singapore", "--ray", "--runs-dir", "/nonexistent/x"]) == 2
    err = capsys.readouterr().err
    assert "pip install -e '.[distributed]'" in err and len(err.strip().splitlines()) == 1
    assert main(["run", "singapore", "--address", "host:6379"]) == 2
    assert "go with --ray" in capsys.readouterr().err


def test_nothing_to_embed_joins_no_cluster(monkeypatch):
    import wag.distributed.tiles as dist

    def refuse(*a, **k):
        raise AssertionError("connected although every chunk was cached")

    monkeypatch.setattr(dist, "connect", refuse)
    job = dist.EmbedJob({"name": "singapore", "seed": 0}, "trinomial", {}, 64)
    runner = dist.RayTileEmbedder(job)
    runner([], lambda c, e: None, None)  # a complete cache: no Ray
    assert runner.stats == {}
