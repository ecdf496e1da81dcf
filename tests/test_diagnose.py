"""wag.studies.diagnose: route measurements against brute-force loops."""

import numpy as np
import pandas as pd
import pytest

from wag.studies.diagnose import format_diagnosis, route_diagnosis


def test_route_diagnosis_matches_loops() -> None:
    rng = np.random.default_rng(3)
    s = rng.uniform(-1, 1, (7, 40)).round(2)  # rounding makes ties
    truth = rng.integers(0, 40, 7)
    s[2, :] = 0.5  # a collapsed step: every tile equal
    d = route_diagnosis(s, truth, sigma=0.1)
    for t in range(7):
        row, k = s[t], truth[t]
        rank = sum(1 for j in range(40) if j != k and row[j] >= row[k])
        best = max(row)
        assert d.rank[t] == rank
        assert d.z[t] == pytest.approx(best - row[k])
        assert d.lookalikes[t] == sum(1 for j in range(40) if best - row[j] < 0.1)
    assert d.rank[2] == 39 and d.lookalikes[2] == 40  # ties count against the query


def test_route_diagnosis_rejects_bad_input() -> None:
    with pytest.raises(ValueError, match="index the tiles"):
        route_diagnosis(np.zeros((2, 3)), np.array([0, 3]))
    with pytest.raises(ValueError, match="NaN"):
        route_diagnosis(np.array([[0.1, np.nan]]), np.array([0]))


def test_format_marks_seen_worlds() -> None:
    d = route_diagnosis(np.array([[0.9, 0.1], [0.2, 0.8]]), np.array([0, 0]))
    row = {
        "world_seed": 0,
        "network": "seen-baseline",
        "seen": True,
        "routes": {"C-1": d.summary()},
        "retrieval": {"positive": {"recall_1": 0.25}, "semi_positive": {"recall_1": 0.05}},
    }
    text = format_diagnosis([row])
    assert "0*" in text and "25.0%" in text and "5.0%" in text


def test_neighbour_best_matches_a_loop_over_the_grid() -> None:
    from wag.geo import TileGrid

    grid = TileGrid((0.0, 0.0), 10.0, 5, 8)
    rng = np.random.default_rng(4)
    s = rng.uniform(-1, 1, (60, grid.n_tiles)).round(1)  # ties: a tie is not beating
    truth = rng.integers(0, grid.n_tiles, 60)
    truth[:4] = [0, 7, 32, 39]  # the four corners: three neighbours only
    d = route_diagnosis(s, truth, grid=grid)
    for t in range(60):
        i, j = divmod(int(truth[t]), grid.cols)
        nbs = [
            a * grid.cols + b
            for a in range(i - 1, i + 2)
            for b in range(j - 1, j + 2)
            if (a, b) != (i, j) and 0 <= a < grid.rows and 0 <= b < grid.cols
        ]
        # 3 at a corner, 5 along an edge, 8 inside: the in-grid rows times columns, less itself
        on_edge = (i in (0, grid.rows - 1)) + (j in (0, grid.cols - 1))
        assert len(nbs) == (8, 5, 3)[on_edge] and (t >= 4 or on_edge == 2)
        assert d.neighbour_best[t] == all(s[t, n] < s[t, truth[t]] for n in nbs)
    assert 0 < d.neighbour_best.mean() < 1
    assert d.summary()["neighbour_best_share"] == pytest.approx(d.neighbour_best.mean())
    assert "neighbour_best_share" not in route_diagnosis(s, truth).summary()  # no grid


def test_the_tile_oracle_beats_dead_reckoning_and_a_worse_oracle(tmp_path) -> None:
    """A measurement that names the true tile holds the estimate in that tile, far below dead
    reckoning; one that is right half the time sits between, and worse when its mistakes are
    neighbours (Singapore's whole route, 101 steps, 20,000 particles)."""
    from wag.experiments import run_paths
    from wag.studies import diagnose as dg
    from wag.system import presets
    from wag.world import load_world

    n = 20_000
    orig = presets.make_config

    def small(exp, system, overrides=None):
        return orig(exp, system, {"n_particles": n})

    mp = pytest.MonkeyPatch()
    mp.setattr(presets, "make_config", small)
    try:
        perfect = dg.tile_oracle_errors("singapore", [0, 1], 1.0, str(tmp_path))
        half = dg.tile_oracle_errors("singapore", [0, 1], 0.5, str(tmp_path))
        none = dg.tile_oracle_errors("singapore", [0, 1], 1.0, str(tmp_path), system="odometry")
        near = dg.tile_oracle_errors("singapore", [0, 1], 0.5, str(tmp_path), wrong="neighbour")
    finally:
        mp.undo()
    grid = load_world("singapore", seed=0).grid
    for seed in (0, 1):
        # the perfect oracle: a particle outside the true tile scores z = 1, log-weight -1 / (2
        # sigma^2) = -50 below one inside, so the estimate is a mean of particles inside the
        # tile (the outside ones pull it by <= N e^-50 x 1.4 km ~ 5e-15 m), off only by the
        # float32 sum (pairwise, <= ~30 x 2^-24 x 2 km ~ 4 mm)
        t = pd.read_parquet(run_paths(tmp_path / "acc1-uniform", "singapore", "wag", seed)["table"])
        truth = t[["truth_x", "truth_y"]].to_numpy()
        est = t[["estimate_x", "estimate_y"]].to_numpy()
        ij = grid.ij_of_index(grid.index_of_xy(truth))
        box = np.array([grid.tile_bounds(k) for k in ij])  # (T, 4) x_min, y_min, x_max, y_max
        assert (est >= box[:, :2] - 0.01).all() and (est <= box[:, 2:] + 0.01).all(), seed
        # dead reckoning: every particle moves by the measured odometry u_k plus N(0, s_k^2 I),
        # s_k = 0.05 |u_k|, the weights stay uniform (systematic resampling of equal weights
        # keeps each particle once): the estimate is truth_0 + sum u_k plus the mean of N noise
        # sums, per axis N(0, V_t / N) with V_t = sum s_k^2. So its error is the closed-form
        # dead-reckoning error within 6 sd (a 2-D tail of e^-18 a step) plus float32 roundings
        # (a few a step of <= 2^-14 m below 2 km: <= 0.03 m over 100 steps). Measured: <= 2.8 sd.
        t = pd.read_parquet(
            run_paths(tmp_path / "acc1-uniform", "singapore", "odometry", seed)["table"]
        )
        u = t[["odometry_x", "odometry_y"]].to_numpy()[1:]
        dr = truth[0] + np.vstack([np.zeros((1, 2)), np.cumsum(u, axis=0)])
        v = np.concatenate([[0.0], np.cumsum((0.05 * np.linalg.norm(u, axis=1)) ** 2)])
        dev = np.abs(t["error_m"].to_numpy() - np.linalg.norm(dr - truth, axis=1))
        assert (dev <= 6 * np.sqrt(v / n) + 0.03).all(), (seed, dev.max())
    # The orderings, seed by seed. Not theorems: cutting the cloud to a tile pulls an accurate
    # dead-reckoning estimate off the truth near a tile edge (seed 1's first 30 steps: oracle 7.5
    # m, dead reckoning 6.9 m), hence the whole route, where dead reckoning drifts (expected
    # average error mean_t sqrt(pi V_t / 2) = 20.3 m, seeds 0-9 measured 13.6 to 32.9 m) while
    # the oracle stays within its tile (6.2 to 9.1 m). A uniform wrong tile holds no particle,
    # so the half oracle skips half the steps (8.2 to 14.2 m); a neighbour holds some and pulls
    # the cloud there (16.5 to 24.2 m). Seeds 0, 1: perfect 7.8, 9.1; half 12.8, 11.5; dead
    # reckoning 32.0, 13.9; neighbour 23.6, 24.2. The smallest margin, 2.4 m, is far above the
    # Monte Carlo noise: the same seeds at 19,998 or 20,002 particles move the perfect and half
    # averages by < 0.1 m, the neighbour's (a split cloud) by < 2 m of its 11 m margin.
    assert all(p < h < o for p, h, o in zip(perfect, half, none, strict=True))
    assert np.mean(perfect) < 0.5 * np.mean(none)  # far below
    assert all(b > h for b, h in zip(near, half, strict=True))
    with pytest.raises(ValueError, match="accuracy"):
        dg.tile_oracle_errors("singapore", [0], 1.5, str(tmp_path))
    with pytest.raises(ValueError, match="wrong"):
        dg.tile_oracle_errors("singapore", [0], 0.5, str(tmp_path), wrong="far")
