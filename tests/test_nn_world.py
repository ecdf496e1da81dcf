"""The network on the synthetic world: a tiny training run, retrieval evaluation, embedding."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from wag.geo import POSITIVE, SEMI_POSITIVE
from wag.nn.data import world_pairs
from wag.nn.evaluate import evaluate_retrieval, pair_similarities, sample_queries
from wag.nn.train import train, train_config
from wag.retrieval import one_percent_k
from wag.world import load_world


@pytest.fixture(scope="module")
def world(chicago):
    """Chicago, seed 0: the session's world of ``conftest.py``."""
    return chicago


@pytest.fixture(scope="module")
def tiny_run(world, tmp_path_factory):
    root = tmp_path_factory.mktemp("nnworld")
    mp = pytest.MonkeyPatch()
    mp.setenv("WAG_DATA", str(root / "data"))
    conf = train_config("tiny", {"device": "cpu", "data": {"n_val": 256, "n_test": 64}})
    # the small val and test regions build few city chunks (the train region would build ~200):
    # train on the val region, validate on the held-out test region
    train_ds = world_pairs(conf["data"], "val", progress=False, world=world)
    val_ds = world_pairs(conf["data"], "test", progress=False, world=world)
    final = train(conf, root / "run", preset="tiny", datasets=(train_ds, val_ds), progress=False)
    yield conf, final, (train_ds, val_ds)
    mp.undo()


@pytest.mark.slow
def test_tiny_training_lowers_val_loss_and_beats_chance(tiny_run):
    from wag.nn.checkpoint import read_checkpoint

    conf, final, (train_ds, val_ds) = tiny_run
    hist = read_checkpoint(final)["meta"]["history"]
    assert len(hist) == conf["optim"]["epochs"]
    assert hist[-1]["val_loss"] < hist[0]["val_loss"]
    # chance recall@5 among the validation set is 5 / n; ask for more than twice that
    chance5 = 5.0 / len(val_ds)
    assert hist[-1]["val_pos_r5"] > 2 * chance5
    assert hist[-1]["val_pos_r1"] > 1.0 / len(val_ds)


def test_pairs_are_centred_and_off_centre(world):
    conf = train_config("tiny")
    ds = world.pair_dataset(
        "val", 8, aerial_px=64, pano_size=tuple(conf["data"]["pano_hw"]), seed=0
    )
    for k in range(len(ds)):
        s = ds[k]
        assert s.ground.shape == (*conf["data"]["pano_hw"], 3) and s.aerial_pos.shape == (64, 64, 3)
        off = np.abs(np.asarray(s.semi_offset_xy))
        assert np.any(off >= ds.footprint_m / 4) and np.all(off <= ds.footprint_m / 2)


@pytest.mark.slow
def test_retrieval_evaluation_of_tiny_net(world, tiny_run):
    from wag.nn import load_checkpoint

    _, final, _ = tiny_run
    model, _ = load_checkpoint(final, device="cpu")
    split_tiles = world.tile_indices_of_split("test")
    q = sample_queries(world, "test", 12, 0, model.config.pano_hw, split_tiles, progress=False)
    assert (q.kind == POSITIVE).sum() == 12 and (q.kind == SEMI_POSITIVE).sum() == 12
    assert np.array_equal(world.grid.classify(q.xy), q.kind)
    res, stats = evaluate_retrieval(world, model, "test", 12, 0, "split", progress=False, queries=q)
    n = len(split_tiles)
    assert n >= 1024 and res["positive"].n_database == n
    # brute-force ranks from the raw embeddings
    from wag.nn.embed import embed_panoramas, embed_tiles

    e_db, _ = embed_tiles(
        world, model, model.config.aerial_px, cache_dir=False, progress=False, indices=split_tiles
    )
    e_q = embed_panoramas(model, q.panos)
    sim = e_q @ e_db.T
    col = {int(t): c for c, t in enumerate(split_tiles)}
    ranks = [int(np.sum(sim[k] > sim[k, col[int(q.tile[k])]])) for k in range(len(q.xy))]
    assert stats.rank.tolist() == ranks
    pos = np.array(ranks[:12])
    assert res["positive"].recall_1pct == pytest.approx(np.mean(pos < one_percent_k(n)))
    np.testing.assert_allclose(
        stats.z, sim.max(1) - sim[np.arange(24), [col[int(t)] for t in q.tile]], atol=1e-5
    )


def test_embed_tiles_matches_render_tile(world):
    from wag.nn.embed import embed_aerial_images, embed_tiles
    from wag.nn.model import ModelConfig, SiameseNet

    torch.manual_seed(0)
    model = SiameseNet(
        ModelConfig(channels=(8, 8, 16, 16), heads=2, dim=16, aerial_px=64, pano_hw=(32, 128))
    ).eval()
    idx = np.array([5, 700, 65535, 0])
    e, meta = embed_tiles(world, model, 64, cache_dir=False, progress=False, indices=idx)
    imgs = np.stack([world.render_tile(*divmod(int(t), world.grid.cols), size_px=64) for t in idx])
    np.testing.assert_allclose(e, embed_aerial_images(model, imgs), atol=1e-5)
    assert meta["world_version"] == world.version


@pytest.mark.slow
def test_pair_similarities_fields(world, tiny_run):
    from wag.nn import load_checkpoint

    model, _ = load_checkpoint(tiny_run[1], device="cpu")
    d = pair_similarities(world, model, "val", 6, 0, progress=False)
    assert set(d) >= {"sim_true", "sim_max", "z", "dist_true", "kind", "xy"}
    assert np.all(d["z"] >= -1e-6)
    np.testing.assert_allclose(d["dist_true"], np.sqrt(2 - 2 * d["sim_true"]), atol=1e-6)


def test_jittered_positive_stays_in_the_central_box(world):
    from wag.nn.data import _jittered_positive

    ds = world.pair_dataset("val", 3, aerial_px=64, pano_size=(32, 128), seed=0)
    s = ds[0]
    np.testing.assert_array_equal(_jittered_positive(ds, s, 0, 0, 0.0, 64), s.aerial_pos)
    jit = _jittered_positive(ds, s, 0, 0, 0.25, 64)
    assert not np.array_equal(jit, s.aerial_pos)

    # the jittered image is a crop re-centred inside the central box: a brute-force search over
    # offsets in the box (1 m steps) finds a crop that matches it far better than the centred one
    def diff(d):
        return np.abs(
            world.render_aerial(s.xy - np.asarray(d), s.footprint_m, 64).astype(int) - jit
        ).mean()

    best = min(
        diff((dx, dy)) for dx in np.arange(-15, 15.5, 1.0) for dy in np.arange(-15, 15.5, 1.0)
    )
    assert best < 0.5 * diff((0.0, 0.0))


def test_embed_route_cli_matches_direct_embedding(world, tiny_run, tmp_path, capsys):
    """``wag embed WORLD CKPT --route``: the written array equals the ground branch applied to
    freshly rendered route panoramas, and a second call reads the cache."""
    import json

    from wag.cli import main
    from wag.nn import load_checkpoint
    from wag.nn.embed import embed_panoramas

    out = tmp_path / "c1.npy"
    assert (
        main(
            [
                "embed",
                "chicago",
                str(tiny_run[1]),
                "--route",
                "C-1",
                "--steps",
                "4",
                "--out",
                str(out),
                "--no-progress",
            ]
        )
        == 0
    )
    info = json.loads(capsys.readouterr().out)
    e = np.load(out)
    model, _ = load_checkpoint(tiny_run[1], device="cpu")
    route = world.route("C-1")
    panos = np.stack([world.render_panorama(p, size=model.config.pano_hw) for p in route.xy[:4]])
    np.testing.assert_allclose(e, embed_panoramas(model, panos), atol=1e-5)
    assert info["points"] == 4 and info["dim"] == e.shape[1] == model.config.dim
    assert json.loads(out.with_suffix(".json").read_text())["route"] == "C-1"
    assert (
        main(
            [
                "embed",
                "chicago",
                str(tiny_run[1]),
                "--route",
                "C-1",
                "--steps",
                "4",
                "--no-progress",
            ]
        )
        == 0
    )
    capsys.readouterr()
    assert main(["embed", "chicago", str(tiny_run[1]), "--route", "nowhere", "--no-progress"]) == 2
    assert "unknown route" in capsys.readouterr().err


def test_style_protocol_table_of_tiny_net(tiny_run, tmp_path, capsys):
    """``wag eval-styles``: each world's cell is the direct evaluation of its test region (the
    whole grid in Singapore), same-area where the network trained on the style."""
    import json

    from wag.cli import main
    from wag.nn import load_checkpoint
    from wag.studies.vigor_protocols import style_retrieval, style_table_md

    _, final, _ = tiny_run
    res = style_retrieval([str(final)], ("chicago", "singapore"), n_queries=8, progress=False)
    net = "final"
    assert res["networks"][net]["train_styles"] == ["chicago"]
    chi, sg = res["worlds"]["chicago"], res["worlds"]["singapore"]
    assert (
        chi["cells"][net]["protocol"] == "same-area"
        and sg["cells"][net]["protocol"] == "cross-area"
    )
    assert chi["n_database"] == 2304 and sg["database"] == "city" and sg["n_database"] == 256
    model, _ = load_checkpoint(final, device="cpu")
    w = load_world("singapore", seed=0)
    direct, stats = evaluate_retrieval(w, model, "test", 8, 0, "city", progress=False)
    assert sg["cells"][net]["positive"]["recall_10"] == direct["positive"].recall_10
    assert sg["cells"][net]["semi_positive"]["median_rank"] == direct["semi_positive"].median_rank
    semi = stats.queries.kind == SEMI_POSITIVE
    assert sg["cells"][net]["semi_positive"]["sim_true"] == pytest.approx(
        stats.sim_true[semi].mean()
    )
    md = style_table_md(res)
    rows = md.splitlines()
    assert rows[0].startswith("| network") and "chicago" in rows[0] and "singapore" in rows[0]
    assert rows[2].count("**") == 2  # the chicago cell only
    assert (
        rows[-1].startswith("| chance")
        and "0.04 / 0.4 / 1151.5" in rows[-1]
        and "127.5" in rows[-1]
    )
    out = tmp_path / "styles.json"
    assert (
        main(
            [
                "eval-styles",
                str(final),
                "--worlds",
                "singapore",
                "--queries",
                "8",
                "--json",
                str(out),
                "--no-progress",
            ]
        )
        == 0
    )
    assert json.loads(out.read_text())["worlds"]["singapore"]["cells"][net] == sg["cells"][net]
    assert "bold: same-area" in capsys.readouterr().out
