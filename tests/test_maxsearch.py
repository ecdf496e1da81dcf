"""The similarity at the occupied tiles and the approximate ``max(s)`` (``wag.tiles.maxsearch``),
against brute force: every tile scored in float64, every particle's weight by hand."""

from __future__ import annotations

import sys

import numpy as np
import pytest
import torch

from wag.errors import UserError
from wag.studies.scale import random_unit_embeddings
from wag.tiles.similarity import TileEmbeddings

faiss = pytest.importorskip("faiss", reason="the scale extra: pip install -e '.[scale]'")

from wag.tiles.maxsearch import MaxIndex, OccupiedSimilarity  # noqa: E402


def _db(n=4096, dim=32, seed=0, dtype="float32"):
    e = random_unit_embeddings(n, dim, np.random.default_rng(seed))
    return e, TileEmbeddings(torch.from_numpy(e), dtype)


GRID_SIDE = 64  # the filter tests' map: 64 x 64 tiles of 60 m


def _pf(n, seed, centre_m, sigma_m, mode="particles"):
    """A Gaussian-model particle filter on the filter tests' map, initialised."""
    from wag.filter import GaussianModel, MotionModel, ParticleFilter
    from wag.geo import TileGrid

    grid = TileGrid((0.0, 0.0), 60.0, GRID_SIDE, GRID_SIDE)
    f = ParticleFilter(
        grid,
        GaussianModel(0.1),
        MotionModel(0.02),
        n_particles=n,
        rng=np.random.default_rng(seed),
        likelihood=mode,
    )
    f.init_gaussian(np.array([centre_m, centre_m]), sigma_m)
    return f


def exact_max(db, q):
    """``max(s)`` by the full pass, as the exact step has it."""
    return float(np.max(db.similarity(q)))


def _query(e, k, rng, noise=0.3):
    q = e[k] + noise * rng.standard_normal(e.shape[1]).astype(np.float32) / np.sqrt(e.shape[1])
    return (q / np.linalg.norm(q)).astype(np.float32)


@pytest.mark.parametrize("dtype", ["float32", "bfloat16", "int8"])
def test_similarity_at_is_the_stored_rows_product(dtype):
    e, db = _db(dtype=dtype)
    rng = np.random.default_rng(1)
    q = _query(e, 17, rng)
    rows = rng.integers(0, len(e), 500)
    stored = db.dequantized().astype(np.float64)
    want = np.array([stored[r] @ q.astype(np.float64) for r in rows])
    np.testing.assert_allclose(db.similarity_at(q, rows), want, atol=2e-6)
    if dtype == "float32":  # the full product, gathered
        np.testing.assert_allclose(db.similarity_at(q, rows), db.similarity(q)[rows], atol=1e-6)


def test_occupied_similarity_scores_each_distinct_tile_once():
    e, db = _db()
    rng = np.random.default_rng(2)
    q = _query(e, 5, rng)
    idx = np.concatenate([rng.integers(0, 300, 2000), [-1, -1, 7]])
    occ = OccupiedSimilarity(db, q, exact_max(db, q))
    got = occ.at(idx)
    full = db.similarity(q)
    for i, k in enumerate(idx):
        assert got[i] == (0.0 if k < 0 else pytest.approx(full[k], abs=1e-6))
    assert occ.evaluated == len(set(int(k) for k in idx if k >= 0))
    assert occ.s_max == float(full.max())


def test_the_filter_on_occupied_tiles_weighs_as_on_the_full_similarity():
    e, db = _db(n=GRID_SIDE * GRID_SIDE, dim=32)
    q = _query(e, 64 * 30 + 30, np.random.default_rng(3))

    def pf(mode="particles"):
        return _pf(5000, 4, 1800.0, 900.0, mode)

    a, b = pf(), pf()
    u = np.array([30.0, -20.0])
    for _ in range(3):
        ra = a.step(u, db.similarity(q))
        rb = b.step(u, OccupiedSimilarity(db, q, exact_max(db, q)))
        np.testing.assert_allclose(rb.log_weights, ra.log_weights, atol=1e-6)
        np.testing.assert_allclose(rb.estimate_xy, ra.estimate_xy, atol=1e-6)
        assert rb.similarity is None
    # by hand: the Gaussian of z = max(s) - s_k at each particle's tile
    rec = pf().step(None, OccupiedSimilarity(db, q, 0.9))
    s = db.similarity(q).astype(np.float64)
    xy = rec.particles_xy  # the weighted cloud, before any resampling
    x0, _, _, y1 = a.grid.bounds
    ij = [(int(np.floor((y1 - y) / 60.0)), int(np.floor((x - x0) / 60.0))) for x, y in xy]
    idx = [i * 64 + j if 0 <= i < 64 and 0 <= j < 64 else -1 for i, j in ij]
    ll = np.array([-0.5 * ((0.9 - s[k]) / 0.1) ** 2 if k >= 0 else -np.inf for k in idx])
    np.testing.assert_allclose(rec.log_weights, ll - np.logaddexp.reduce(ll), atol=1e-6)
    with pytest.raises(ValueError, match="likelihood='particles'"):
        pf("table").step(None, OccupiedSimilarity(db, q, 0.9))


def test_max_index_partitions_the_tiles_and_bounds_the_maximum():
    e, db = _db(n=8192, dim=32)
    idx = MaxIndex(db, nlist=32, nprobe=4, rng=np.random.default_rng(5))
    assert np.array_equal(np.sort(idx.lists), np.arange(len(e)))  # each tile in one list
    assert idx.offsets[-1] == len(e) and idx.nbytes < e.nbytes / 8
    again = MaxIndex(db, nlist=32, nprobe=4, rng=np.random.default_rng(5))
    assert np.array_equal(again.lists, idx.lists)  # seeded: the same index
    rng = np.random.default_rng(6)
    stored = db.dequantized().astype(np.float64)
    for k in rng.integers(0, len(e), 20):
        q = _query(e, k, rng)
        brute = stored @ q.astype(np.float64)
        s, tile = idx.max(q)
        assert s <= brute.max() + 1e-6 and s == pytest.approx(brute[tile], abs=1e-6)
        assert idx.scanned == len(idx.candidates(q))
        # every cluster probed: the exact maximum
        s_all, tile_all = idx.max(q, nprobe=32)
        assert tile_all == int(np.argmax(brute)) and s_all == pytest.approx(brute.max(), abs=1e-6)
        # a tile's own embedding finds it in its own cluster, the only one probed
        assert idx.max(e[k], nprobe=1)[1] == k


def test_max_index_on_int8_and_bad_settings():
    e, db = _db(n=2048, dim=16, dtype="int8")
    idx = MaxIndex(db, nlist=16, nprobe=16, rng=np.random.default_rng(7))
    q = _query(e, 3, np.random.default_rng(8))
    s, _ = idx.max(q)
    assert s == pytest.approx(float(np.max(db.dequantized() @ q)), abs=1e-5)
    with pytest.raises(ValueError, match="nprobe=0"):
        MaxIndex(db, nlist=16, nprobe=0)
    with pytest.raises(ValueError, match="nlist=4096"):
        MaxIndex(db, nlist=4096)


def test_without_faiss_the_error_says_how_to_install(monkeypatch):
    from wag.tiles.maxsearch import require_faiss

    monkeypatch.setitem(sys.modules, "faiss", None)
    with pytest.raises(UserError, match=r"pip install -e '\.\[scale\]'"):
        require_faiss()


def test_tracker_with_an_index_reports_how_far_the_maximum_fell_short():
    from wag.filter.tracker import Tracker

    e, db = _db(n=GRID_SIDE * GRID_SIDE, dim=32)
    rng = np.random.default_rng(9)
    queries = [_query(e, int(k), rng, noise=1.5) for k in rng.integers(0, len(e), 12)]
    for nprobe, exact in ((1, False), (16, True)):
        idx = MaxIndex(db, nlist=16, nprobe=nprobe, rng=np.random.default_rng(10))
        tr = Tracker(_pf(2000, 11, 1900.0, 600.0), db, max_index=idx)
        gaps = []
        for q in queries:
            out = tr.step(q, None)
            s = db.similarity(q)
            s_used, tile = idx.max(q)
            want = 0.0 if tile == int(np.argmax(s)) else float(s.max()) - s_used
            assert out.max_gap == pytest.approx(max(want, 0.0), abs=1e-6)
            np.testing.assert_array_equal(out.record.similarity, s)  # the full one, for metrics
            gaps.append(out.max_gap)
        assert (max(gaps) == 0.0) if exact else (max(gaps) > 0.0)
