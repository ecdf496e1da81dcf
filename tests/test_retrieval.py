"""Retrieval metrics against a brute-force ranking on random embeddings."""

from __future__ import annotations

import math

import numpy as np
import pytest

from wag.geo import POSITIVE, SEMI_POSITIVE, TileGrid
from wag.retrieval import (
    format_table,
    one_percent_k,
    ranks_of_true,
    retrieval_metrics,
    split_by_kind,
)


def _random_case(seed=0, q=60, n=250, d=8):
    rng = np.random.default_rng(seed)
    e_db = rng.normal(size=(n, d))
    e_db /= np.linalg.norm(e_db, axis=1, keepdims=True)
    true = rng.integers(0, n, size=q)
    e_q = e_db[true] + rng.normal(scale=0.9, size=(q, d))
    e_q /= np.linalg.norm(e_q, axis=1, keepdims=True)
    return e_q @ e_db.T, true


def test_ranks_match_sorted_order():
    sim, true = _random_case()
    ranks = ranks_of_true(sim, true)
    for k in range(len(true)):
        order = sorted(range(sim.shape[1]), key=lambda j: -sim[k, j])
        assert ranks[k] == order.index(true[k])


def test_metrics_match_brute_force():
    grid = TileGrid((0.0, 0.0), 10.0, 10, 25)
    sim, true = _random_case(n=grid.n_tiles)
    db_index = np.random.default_rng(1).permutation(grid.n_tiles)  # columns in any order
    r = retrieval_metrics(sim, true, db_index, grid)
    n = sim.shape[1]
    hits = {1: 0, 5: 0, 10: 0, "1%": 0}
    neighbour = 0
    ranks = []
    for k in range(len(true)):
        order = sorted(range(n), key=lambda j: -sim[k, j])
        rank = order.index(true[k])
        ranks.append(rank)
        for kk in (1, 5, 10):
            hits[kk] += rank < kk
        hits["1%"] += rank < math.ceil(n / 100)
        ti, tj = divmod(int(db_index[true[k]]), grid.cols)
        bi, bj = divmod(int(db_index[order[0]]), grid.cols)
        neighbour += max(abs(ti - bi), abs(tj - bj)) <= 1
    q = len(true)
    assert r.recall_1 == pytest.approx(hits[1] / q)
    assert r.recall_5 == pytest.approx(hits[5] / q)
    assert r.recall_10 == pytest.approx(hits[10] / q)
    assert r.recall_1pct == pytest.approx(hits["1%"] / q)
    assert r.hit_rate == pytest.approx(neighbour / q)
    assert r.median_rank == pytest.approx(float(np.median(ranks)))
    assert 0 < r.recall_1 < r.recall_10 < 1  # the case is neither trivial nor hopeless
    assert r.hit_rate >= r.recall_1


def test_one_percent_k():
    assert one_percent_k(1) == 1
    assert one_percent_k(1024) == 11
    assert one_percent_k(65536) == 656


def test_split_and_table():
    masks = split_by_kind(np.array([POSITIVE, SEMI_POSITIVE, 0, POSITIVE], dtype=np.int8))
    assert masks["positive"].tolist() == [True, False, False, True]
    assert masks["semi_positive"].tolist() == [False, True, False, False]
    grid = TileGrid((0.0, 0.0), 10.0, 4, 4)
    sim = np.eye(16)
    r = retrieval_metrics(sim, np.arange(16), np.arange(16), grid)
    assert r.recall_1 == 1.0 and r.hit_rate == 1.0
    assert "100.0" in format_table({"net": {"positive": r}})
    # long labels widen the network column instead of breaking the alignment
    rows = format_table(
        {"runs/train/trinomial/final": {"positive": r}, "b": {"positive": r}}
    ).splitlines()
    assert len({row.index(" positive") for row in rows[2:]}) == 1


def test_eval_labels_keep_checkpoints_with_one_stem_apart():
    from wag.nn.cli import _labels

    assert _labels(["baseline", "wag/checkpoints/trinomial.pt"]) == ["baseline", "trinomial"]
    assert _labels(["runs/a/final.pt", "runs/b/final.pt", "x.pt"]) == ["a/final", "b/final", "x"]
    assert len(set(_labels(["a.pt", "a.pt"]))) == 2


def test_bad_inputs_are_refused():
    with pytest.raises(ValueError, match="out of range"):
        ranks_of_true(np.zeros((2, 3)), np.array([0, 3]))
    with pytest.raises(ValueError, match="db_tile_index"):
        retrieval_metrics(
            np.zeros((2, 3)), np.array([0, 1]), np.arange(4), TileGrid((0, 0), 1.0, 2, 2)
        )


def test_miss_breakdown_matches_a_loop():
    from wag.nn.evaluate import FAR_TILES, Queries, QueryStats, miss_breakdown

    rng = np.random.default_rng(7)
    grid = TileGrid((0.0, 0.0), 10.0, 20, 20)
    q = 80
    tile = rng.integers(0, grid.n_tiles, q)
    top1 = np.where(rng.random(q) < 0.3, tile, rng.integers(0, grid.n_tiles, q))
    rank = np.where(top1 == tile, 0, rng.integers(1, 50, q))
    kind = np.repeat(np.array([POSITIVE, SEMI_POSITIVE], np.int8), q // 2)
    s_true, s_max = rng.uniform(0, 0.8, q), rng.uniform(0.8, 1.0, q)
    stats = QueryStats(
        Queries(np.zeros((q, 2)), kind, tile, np.zeros((q, 1, 1, 3), np.uint8)),
        np.arange(grid.n_tiles),
        rank,
        top1,
        s_true,
        s_max,
        np.sqrt(2 - 2 * s_true),
    )
    got = miss_breakdown(stats, grid)
    for name, code in (("positive", POSITIVE), ("semi_positive", SEMI_POSITIVE)):
        far = misses = 0
        for k in range(q):
            if kind[k] != code or rank[k] == 0:
                continue
            misses += 1
            (r0, c0), (r1, c1) = divmod(int(tile[k]), grid.cols), divmod(int(top1[k]), grid.cols)
            far += max(abs(r0 - r1), abs(c0 - c1)) >= FAR_TILES
        assert got[name]["far_miss_share"] == pytest.approx(far / misses)
        assert got[name]["sim_true"] == pytest.approx(s_true[kind == code].mean())
        assert got[name]["sim_max"] == pytest.approx(s_max[kind == code].mean())
