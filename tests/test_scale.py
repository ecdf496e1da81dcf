"""The scale study (wag.studies.scale, Fig. scale): real measurements on tiny maps, and a figure
that draws exactly the measured numbers."""

import numpy as np
import pytest

from wag.figures.scale import fig_scale, scale_summary
from wag.studies.scale import measure_scale, random_unit_embeddings, scale_frame


def test_random_unit_embeddings_are_unit_rows_and_seeded() -> None:
    a = random_unit_embeddings(1000, 16, np.random.default_rng(3), block=300)
    b = random_unit_embeddings(1000, 16, np.random.default_rng(3), block=300)
    np.testing.assert_array_equal(a, b)
    assert a.dtype == np.float32
    np.testing.assert_allclose(np.linalg.norm(a, axis=1), 1.0, atol=1e-6)
    # rows are independent standard normals, normalised: the mean of each coordinate is ~0
    assert np.abs(a.mean(axis=0)).max() < 4 / np.sqrt(1000 * 16)


def test_measure_scale_rows_and_the_figure() -> None:
    rows = measure_scale(sides=(16, 32), n_particles=200, steps=2, repeats=1)
    assert [(r["n_tiles"], r["dtype"]) for r in rows] == [
        (n, d) for n in (256, 1024) for d in ("float32", "bfloat16", "int8")
    ]
    for r in rows:
        want = {
            "float32": r["n_tiles"] * 128 * 4,
            "bfloat16": r["n_tiles"] * 128 * 2,
            "int8": r["n_tiles"] * (128 + 4),  # the rows and their float32 scales
        }[r["dtype"]]
        assert r["embeddings_mb"] * 1e6 == pytest.approx(want)
        assert r["step_ms_table"] == pytest.approx(r["similarity_ms"] + r["filter_ms_table"])
        assert r["table_mb_table"] * 1e6 == pytest.approx((r["n_tiles"] + 1) * 8)  # float64
        assert r["table_mb_particles"] == 0.0
        assert r["area_km2"] == pytest.approx(r["n_tiles"] * 0.0036)
        # the step at the occupied tiles only: exact max (the full pass) or the IVF index's
        occ = r["filter_ms_occupied"]
        assert r["step_ms_occupied_exact"] == pytest.approx(r["similarity_ms"] + occ)
        assert r["step_ms_occupied_ivf"] == pytest.approx(r["max_ms_ivf"] + occ)
        nlist = 16  # the default for maps this small
        assert r["index_mb"] * 1e6 == r["n_tiles"] * 4 + nlist * 128 * 4 + (nlist + 1) * 8
        assert 0 < r["ivf_scanned"] <= r["n_tiles"] and r["ivf_found_max"] in (0.0, 1.0)
    frame = scale_frame(rows)
    assert len(frame) == 6 and frame["n_tiles"].tolist() == [256] * 3 + [1024] * 3
    fig = fig_scale(rows)
    ax, bx = fig.axes[:2]
    lines = {ln.get_label(): ln for ln in ax.lines}
    np.testing.assert_allclose(
        lines["similarity, int8"].get_ydata(), [r["similarity_ms"] for r in rows[2::3]]
    )
    np.testing.assert_allclose(
        lines["filter step, likelihood=particles"].get_ydata(),
        [r["filter_ms_particles"] for r in rows[0::3]],
    )
    ivf = next(v for k, v in lines.items() if k.startswith("whole step, approximate"))
    np.testing.assert_allclose(ivf.get_ydata(), [r["step_ms_occupied_ivf"] for r in rows[2::3]])
    mem = {ln.get_label(): ln for ln in bx.lines}
    np.testing.assert_allclose(
        mem["embeddings, float32"].get_ydata(), [r["embeddings_mb"] for r in rows[0::3]]
    )
    summary = scale_summary(rows)
    assert summary["n_tiles"] == 1024 and summary["step_ms"] == rows[5]["step_ms_particles"]
