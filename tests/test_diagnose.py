"""wag.experiments.diagnose: route measurements against brute-force loops."""

import numpy as np
import pytest

from wag.experiments.diagnose import format_diagnosis, route_diagnosis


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
        assert len(nbs) == (3 if t < 4 else len(nbs))
        assert d.neighbour_best[t] == all(s[t, n] < s[t, truth[t]] for n in nbs)
    assert 0 < d.neighbour_best.mean() < 1
    assert d.summary()["neighbour_best_share"] == pytest.approx(d.neighbour_best.mean())
    assert "neighbour_best_share" not in route_diagnosis(s, truth).summary()  # no grid


def test_the_tile_oracle_beats_dead_reckoning_and_a_worse_oracle(tmp_path) -> None:
    """A measurement that names the true tile holds the estimate far below dead reckoning; one
    that is right half the time sits between, and worse when its mistakes are neighbours
    (Singapore, 30 steps, 20,000 particles)."""
    from wag.experiments import diagnose as dg
    from wag.experiments import presets

    orig = presets.make_config

    def small(exp, system, overrides=None):
        return orig(exp, system, {"n_particles": 20_000, "max_steps": 30})

    mp = pytest.MonkeyPatch()
    mp.setattr(presets, "make_config", small)
    try:
        perfect = dg.tile_oracle_errors("singapore", [0, 1], 1.0, str(tmp_path))
        half = dg.tile_oracle_errors("singapore", [0, 1], 0.5, str(tmp_path))
        none = dg.tile_oracle_errors("singapore", [0, 1], 1.0, str(tmp_path), system="odometry")
        near = dg.tile_oracle_errors("singapore", [0, 1], 0.5, str(tmp_path), wrong="neighbour")
    finally:
        mp.undo()
    assert np.mean(perfect) < np.mean(half) < np.mean(none) * 1.2
    assert np.mean(perfect) < 0.7 * np.mean(none)
    # a wrong tile next to the agent misleads the cloud; one far away falls outside it
    assert np.mean(near) > np.mean(half)
    with pytest.raises(ValueError, match="accuracy"):
        dg.tile_oracle_errors("singapore", [0], 1.5, str(tmp_path))
    with pytest.raises(ValueError, match="wrong"):
        dg.tile_oracle_errors("singapore", [0], 0.5, str(tmp_path), wrong="far")
