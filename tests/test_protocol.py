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


def test_multi_world_pairs_share_samples_and_keep_worlds_apart(tmp_path, monkeypatch) -> None:
    monkeypatch.setenv("WAG_DATA", str(tmp_path))
    data = train_config("tiny")["data"]
    data.update(
        {
            "worlds": [{"name": "singapore", "seeds": "1000-1001"}],
            "n_train": 9,
            "captures": "sample",
            "pano_hw": [16, 64],
            "patches": None,
        }
    )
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
