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
