"""The unseen-worlds protocol: training worlds, recorded worlds, and multi-world pair sets."""

from __future__ import annotations

import numpy as np
import pytest

from wag.config import ConfigError
from wag.nn.checkpoint import checkpoint_worlds, trained_on
from wag.nn.data import WORLD_OFFSET_M, expand_seeds, split_worlds, world_pairs, world_specs
from wag.nn.train import train_config


def test_seed_specs() -> None:
    assert expand_seeds("1000-1003") == [1000, 1001, 1002, 1003]
    assert expand_seeds(1005) == [1005] and expand_seeds([1001, 1009]) == [1001, 1009]
    for bad in ("1003-1000", "a-b", [], True, [1.5]):
        with pytest.raises(ConfigError):
            expand_seeds(bad)


def test_world_groups_spread_difficulty() -> None:
    specs = world_specs(
        [
            {"name": "chicago", "seeds": "1000-1003", "difficulty": [0.6, 1.4]},
            {"name": "singapore", "seeds": [1000]},
        ]
    )
    assert [s["seed"] for s in specs] == [1000, 1001, 1002, 1003, 1000]
    np.testing.assert_allclose([s["difficulty"] for s in specs[:4]], [0.7, 0.9, 1.1, 1.3])
    assert specs[4]["difficulty"] is None and specs[4]["name"] == "singapore"
    with pytest.raises(ConfigError, match="unknown keys"):
        world_specs([{"name": "chicago", "seeds": 1000, "sed": 3}])


def test_experiment_worlds_are_never_trained_on() -> None:
    with pytest.raises(ConfigError, match="below 1000"):
        train_config("baseline", {"data": {"worlds": [{"name": "chicago", "seeds": "998-1001"}]}})
    with pytest.raises(ConfigError, match="data.val_worlds"):
        train_config("baseline", {"data": {"val_worlds": [{"name": "chicago", "seeds": [0]}]}})
    conf = train_config("baseline")
    assert all(s["seed"] >= 1000 for s in split_worlds(conf["data"], "train"))
    val = {s["seed"] for s in split_worlds(conf["data"], "val")}
    assert val and not val & {s["seed"] for s in split_worlds(conf["data"], "train")}


def test_checkpoint_worlds_old_and_new() -> None:
    old = {"train_config": {"data": {"world": {"name": "chicago", "seed": 0}}}}
    assert checkpoint_worlds(old)["train"] == [{"preset": "chicago", "seed": 0}]
    assert trained_on(old, "chicago", 0) and not trained_on(old, "chicago", 3)
    new = {
        "train_worlds": [{"preset": "chicago", "seed": 1000}],
        "val_worlds": [{"preset": "chicago", "seed": 1900}],
    }
    assert trained_on(new, "chicago", 1900) and trained_on(new, "chicago", 1000)
    assert not trained_on(new, "chicago", 0) and not trained_on(new, "singapore", 1000)


def _singapore_pairs(seeds: str, n: int) -> dict:
    """The tiny preset's data settings for ``n`` training pairs of Singapore worlds ``seeds``."""
    data = train_config("tiny")["data"]
    data.update(
        {
            "worlds": [{"name": "singapore", "seeds": seeds}],
            "n_train": n,
            "captures": "sample",
            "pano_hw": [16, 64],
            "patches": None,
        }
    )
    return data


def test_multi_world_pairs_share_samples_and_keep_worlds_apart(tmp_path, monkeypatch) -> None:
    monkeypatch.setenv("WAG_DATA", str(tmp_path))
    data = _singapore_pairs("1000-1001", 9)
    ds = world_pairs(data, "train", progress=False)
    assert len(ds) == 9 and [w["seed"] for w in ds.worlds] == [1000, 1001]
    first, second = ds.locations_xy[:5], ds.locations_xy[5:]  # 5 + 4 samples
    assert np.all(first < WORLD_OFFSET_M) and np.all(second[:, 0] >= WORLD_OFFSET_M)
    # each world's share equals that world rendered alone, and the cache gives the same again
    from wag.world import load_world

    w1 = load_world("singapore", seed=1001)
    alone = w1.pair_dataset("train", 4, pano_size=(16, 64), seed=0, captures="sample")
    np.testing.assert_array_equal(ds.ground[5:], np.stack([alone[k].ground for k in range(4)]))
    again = world_pairs(data, "train", progress=False)
    np.testing.assert_array_equal(again.aerial_semi, ds.aerial_semi)


def test_a_replaced_pair_cache_block_is_rendered_again_not_trained_on(tmp_path, monkeypatch):
    """The training pairs' blocks are checked against the sha256 recorded beside them: a block
    overwritten with other valid pairs (or truncated) is rendered again, with the same pixels."""
    monkeypatch.setenv("WAG_DATA", str(tmp_path))
    data = _singapore_pairs("1000", 4)
    ds = world_pairs(data, "train", progress=False)
    (block,) = sorted((tmp_path / "cache" / "pairs").rglob("block*.npz"))
    assert block.with_name(block.name + ".sha256").is_file()
    with np.load(block) as z:
        arrays = {k: z[k] for k in z.files}
    arrays["ground"] = np.zeros_like(arrays["ground"])  # other valid pairs, same samples
    with open(block, "wb") as fh:
        np.savez(fh, **arrays)
    again = world_pairs(data, "train", progress=False)
    np.testing.assert_array_equal(again.ground, ds.ground)
    block.write_bytes(block.read_bytes()[:100])  # truncated
    np.testing.assert_array_equal(world_pairs(data, "train", progress=False).ground, ds.ground)


def _fake_checkpoint(path, worlds):
    import torch

    from wag.nn import ModelConfig, SiameseNet
    from wag.nn.checkpoint import save_checkpoint

    torch.manual_seed(0)
    meta = {"train_worlds": worlds, "val_worlds": [], "preset": "test"}
    return save_checkpoint(path, SiameseNet(ModelConfig()), meta)


def test_runner_and_eval_refuse_a_network_in_its_training_world(tmp_path, monkeypatch, capsys):
    from wag.cli import main
    from wag.nn.unseen import check_unseen
    from wag.system.presets import make_config

    monkeypatch.setenv("WAG_DATA", str(tmp_path / "data"))
    ckpt = _fake_checkpoint(tmp_path / "seen.pt", [{"preset": "singapore", "seed": 3}])
    argv = ["run", "singapore", "--set", f"system.checkpoint={ckpt}", "--runs-dir", str(tmp_path)]
    assert main([*argv, "--world-seeds", "3"]) == 2
    err = capsys.readouterr().err
    assert "singapore seed 3" in err and "--allow-train-world" in err and "Traceback" not in err
    assert not (tmp_path / "singapore").exists()  # refused before any work
    assert main(["eval-retrieval", str(ckpt), "--world", "singapore", "--seed", "3"]) == 2
    assert "--allow-train-world" in capsys.readouterr().err
    # another world of the same preset is unseen: no refusal; allowed explicitly: reported
    conf = make_config("singapore", "wag", {"system": {"checkpoint": str(ckpt)}})
    assert check_unseen([conf]) == []
    seen = make_config(
        "singapore", "wag", {"system": {"checkpoint": str(ckpt)}, "world": {"seed": 3}}
    )
    with pytest.raises(ConfigError, match="seed 3"):
        check_unseen([seen])
    assert len(check_unseen([seen], allow=True)) == 1


def test_runs_of_other_worlds_are_named_apart(tmp_path):
    from wag.experiments.runner import run_paths

    a = run_paths(tmp_path, "chicago-c1", "wag", 2)
    b = run_paths(tmp_path, "chicago-c1", "wag", 2, world_seed=3)
    assert a["summary"].name == "wag-seed2.json" and b["summary"].name == "wag-w3-seed2.json"
    assert b["clouds"].name == "wag-w3-seed2-clouds.npz"
