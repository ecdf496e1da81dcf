"""Retrieval metrics against a brute-force ranking on random embeddings and on deliberate ties."""

from __future__ import annotations

import math

import numpy as np
import pytest

from wag.geo import POSITIVE, SEMI_POSITIVE, TileGrid
from wag.retrieval import (
    format_table,
    metrics_from_ranks,
    one_percent_k,
    ranks_of_true,
    retrieval_metrics,
    split_by_kind,
    top1_tiles,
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
    for n in (1, 99, 100, 101, 199, 200, 201, np.int64(12345)):
        assert one_percent_k(n) == math.ceil(int(n) / 100)
    for bad in (0, -5, 2.5, 100.0, True, "100"):
        with pytest.raises(ValueError, match="n_database must be the database size"):
            one_percent_k(bad)


def _brute_force(sim, true, db_index, grid):
    """Ranks, recalls and hit rate by explicit loops, ties counted against the query: the rank is
    the number of other items at least as similar; a hit needs every item tied for the top
    within one tile (Chebyshev) of the true tile."""
    q, n = sim.shape
    ranks, hits = [], []
    for k in range(q):
        s_true = sim[k, true[k]]
        ranks.append(sum(1 for j in range(n) if j != true[k] and sim[k, j] >= s_true))
        top = [j for j in range(n) if sim[k, j] == max(sim[k])]
        ti, tj = divmod(int(db_index[true[k]]), grid.cols)
        far = [
            max(abs(ti - bi), abs(tj - bj))
            for bi, bj in (divmod(int(db_index[j]), grid.cols) for j in top)
        ]
        hits.append(max(far) <= 1)
    ranks = np.array(ranks)
    rec = {kk: float(np.mean(ranks < kk)) for kk in (1, 5, 10)}
    rec["1%"] = float(np.mean(ranks < math.ceil(n / 100)))
    return ranks, rec, float(np.mean(hits))


@pytest.mark.parametrize("levels", [3, 5, 20])
def test_ties_count_against_the_query_like_a_brute_force_loop(levels):
    # similarities on a few levels: many ties, also for the top and with the true item
    grid = TileGrid((0.0, 0.0), 10.0, 6, 7)
    rng = np.random.default_rng(levels)
    q, n = 40, grid.n_tiles
    sim = rng.integers(0, levels, size=(q, n)).astype(np.float32) / levels
    true = rng.integers(0, n, size=q)
    sim[:5, :] = sim[:5, :1]  # collapsed rows: every item ties
    db_index = rng.permutation(grid.n_tiles)
    ranks, rec, hit = _brute_force(sim, true, db_index, grid)
    np.testing.assert_array_equal(ranks_of_true(sim, true), ranks)
    r = retrieval_metrics(sim, true, db_index, grid)
    assert (r.recall_1, r.recall_5, r.recall_10) == pytest.approx((rec[1], rec[5], rec[10]))
    assert r.recall_1pct == pytest.approx(rec["1%"])
    assert r.hit_rate == pytest.approx(hit)
    assert r.median_rank == pytest.approx(float(np.median(ranks)))
    assert r.hit_rate >= r.recall_1
    # the top-1 tile is a tied top item, the farthest one from the true tile
    top1 = top1_tiles(sim, true, db_index, grid)
    for k in range(q):
        top = np.flatnonzero(sim[k] == sim[k].max())
        assert top1[k] in db_index[top]
        d = np.abs(grid.ij_of_index(db_index[top]) - grid.ij_of_index(db_index[true[k]])).max(1)
        d1 = np.abs(grid.ij_of_index(top1[k]) - grid.ij_of_index(db_index[true[k]])).max()
        assert d1 == d.max()
    assert np.all(ranks[:5] == n - 1)  # collapsed: last place


@pytest.mark.parametrize("n", [1, 2, 9])
def test_a_collapsed_network_scores_zero(n):
    grid = TileGrid((0.0, 0.0), 10.0, 3, 3)
    sim = np.full((n, n), 0.37)
    r = retrieval_metrics(sim, np.arange(n), np.arange(n), grid)
    assert r.recall_1 == (1.0 if n == 1 else 0.0)
    assert r.median_rank == n - 1
    # 3 x 3 grid: only from the centre tile is every tile within one tile
    expected_hit = {1: 1.0, 2: 1.0, 9: 1 / 9}[n]  # tiles 0 and 1 are neighbours
    assert r.hit_rate == pytest.approx(expected_hit)


def test_the_issue_example_tie_with_the_true_item():
    sim = [[0.9, 0.0, 0.9]]
    far = retrieval_metrics(sim, [2], [0, 1, 2], TileGrid((0.0, 0.0), 1.0, 1, 3))
    assert (far.recall_1, far.hit_rate, far.median_rank) == (0.0, 0.0, 1.0)
    # the tied item's tile next to the true one: a hit, though not a recall@1
    near = retrieval_metrics(sim, [2], [1, 0, 2], TileGrid((0.0, 0.0), 1.0, 1, 3))
    assert (near.recall_1, near.hit_rate) == (0.0, 1.0)
    alone = retrieval_metrics([[0.8, 0.0, 0.9]], [2], [0, 1, 2], TileGrid((0.0, 0.0), 1.0, 1, 3))
    assert (alone.recall_1, alone.hit_rate) == (1.0, 1.0)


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
    from wag.cli.nn import _labels

    assert _labels(["baseline", "wag/checkpoints/trinomial.pt"]) == ["baseline", "trinomial"]
    assert _labels(["runs/a/final.pt", "runs/b/final.pt", "x.pt"]) == ["a/final", "b/final", "x"]
    assert len(set(_labels(["a.pt", "a.pt"]))) == 2


def test_bad_inputs_are_refused():
    grid = TileGrid((0, 0), 1.0, 2, 2)
    with pytest.raises(ValueError, match=r"true_col must index the 3 .*\[0, 3\]"):
        ranks_of_true(np.zeros((2, 3)), np.array([0, 3]))
    with pytest.raises(ValueError, match="true_col must index"):
        ranks_of_true(np.zeros((2, 3)), np.array([-1, 0]))
    with pytest.raises(ValueError, match="true_col must hold integer indices"):
        ranks_of_true(np.zeros((2, 3)), np.array([0.0, 1.7]))
    with pytest.raises(ValueError, match=r"db_tile_index must have shape \(3,\)"):
        retrieval_metrics(np.zeros((2, 3)), np.array([0, 1]), np.arange(4), grid)
    # a database column beyond the grid's 4 tiles, or negative
    with pytest.raises(ValueError, match=r"db_tile_index must index the 4 tiles .*\[0, 4\]"):
        retrieval_metrics(np.eye(3), np.array([0, 1, 2]), np.array([0, 1, 4]), grid)
    with pytest.raises(ValueError, match="db_tile_index must index the 4 tiles"):
        retrieval_metrics(np.eye(3), np.array([0, 1, 2]), np.array([0, -1, 2]), grid)
    with pytest.raises(ValueError, match="n_database"):
        metrics_from_ranks(np.array([0]), np.array([0]), np.array([0]), 0, grid)
    with pytest.raises(ValueError, match=r"ranks must index the 3 places"):
        metrics_from_ranks(np.array([3]), np.array([0]), np.array([0]), 3, grid)
    with pytest.raises(ValueError, match="top1_tile must index the 4 tiles"):
        metrics_from_ranks(np.array([0]), np.array([7]), np.array([0]), 3, grid)


@pytest.mark.parametrize("bad", [np.nan, np.inf, -np.inf])
@pytest.mark.parametrize("where", ["true", "other"])
def test_non_finite_similarities_are_refused(bad, where):
    sim = np.array([[0.2, 0.5, 0.1], [0.3, 0.2, 0.9]], dtype=np.float32)
    sim[1, 2 if where == "true" else 0] = bad
    true = np.array([1, 2])
    grid = TileGrid((0, 0), 1.0, 1, 3)
    for f in (
        lambda: ranks_of_true(sim, true),
        lambda: top1_tiles(sim, true, np.arange(3), grid),
        lambda: retrieval_metrics(sim, true, np.arange(3), grid),
    ):
        with pytest.raises(ValueError, match=r"1 NaN or infinite similarities .*query row 1"):
            f()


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
