"""A pose filter's run in Rerun (issue 28): particle heading arrows, the camera's field of view
on the map, the heading scalars and the layout, read back from the ``.rrd`` and checked against
sines and cosines recomputed here; a planar run's recording keeps its entities."""

from __future__ import annotations

import io
import math

import numpy as np
import pytest
import rerun as rr
from PIL import Image
from rerun_runs import real_run

from wag.filter import GaussianModel
from wag.filter.pose import PoseMotionModel, PoseParticleFilter
from wag.geo import TileGrid
from wag.rerun_log import POSE_ENTITIES, RerunLogger, read_rows, read_steps
from wag.rerun_log.pose import FRUSTUM_TILES, HEADING_ARROW_TILES, PARTICLE_ARROW_TILES

GRID = TileGrid((1000.0, -500.0), 60.0, 12, 16)  # 720 m x 960 m, not at the origin
K, N, T, SUBSAMPLE, ARROWS, FOV = 16, 2400, 8, 600, 150, 90.0


def pose_route() -> tuple[np.ndarray, np.ndarray]:
    """``(T, 3)`` truth rows (x, y, heading: the tangent of the path) and ``(T - 1, 3)`` exact
    body-frame odometry (forward, left, yaw change), by hand."""
    x0, y0, x1, y1 = GRID.bounds
    t = np.linspace(0.0, 1.0, T + 1)
    xy = np.stack([x0 + (0.2 + 0.6 * t) * (x1 - x0), y0 + (0.3 + 0.4 * np.sin(3 * t)) * (y1 - y0)])
    xy = xy.T
    d = np.diff(xy, axis=0)
    heading = np.array([math.degrees(math.atan2(e, n)) % 360.0 for e, n in d])  # cw from north
    truth = np.column_stack([xy[:T], heading[:T]])
    odo = []
    for k in range(T - 1):
        th = math.radians(heading[k])
        de, dn = d[k]
        dyaw = (heading[k + 1] - heading[k] + 180.0) % 360.0 - 180.0
        odo.append([de * math.sin(th) + dn * math.cos(th), -de * math.cos(th) + dn * math.sin(th)])
        odo[-1].append(dyaw)
    return truth, np.array(odo)


def pose_similarity(truth: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """``(n_tiles, K)`` float32 similarity peaking at the truth's tile and heading bin."""
    d2 = np.sum((GRID.all_centers_xy() - truth[:2]) ** 2, axis=1)
    bins = np.arange(K) * 360.0 / K
    turn = 0.5 + 0.5 * np.cos(np.deg2rad(bins - truth[2]))
    s = 0.9 * np.exp(-d2 / (2 * (1.5 * GRID.tile_m) ** 2))[:, None] * turn[None, :]
    return (s + 0.03 * rng.standard_normal((GRID.n_tiles, K))).astype(np.float32)


@pytest.fixture(scope="module")
def pose_run(tmp_path_factory):
    path = tmp_path_factory.mktemp("rrd") / "pose.rrd"
    truth, odo = pose_route()
    sims = [pose_similarity(t, np.random.default_rng([1, k])) for k, t in enumerate(truth)]
    logger = RerunLogger(path, subsample=SUBSAMPLE, heading_arrows=ARROWS, background=False)
    pf = PoseParticleFilter(
        GRID,
        GaussianModel(sigma=0.1),
        PoseMotionModel(noise_frac=0.05, yaw_noise_deg=3.0),
        n_particles=N,
        n_bins=K,
        rng=np.random.default_rng(0),
        callbacks=[logger],
    )
    pf.init_gaussian(truth[0, :2] + np.array([80.0, -60.0]), 150.0)  # heading unknown: uniform
    extras = [
        {
            "panorama": np.full((32, 32, 3), 20 * k, np.uint8),
            "panorama_view": np.full((64, 256, 3), 200 - 10 * k, np.uint8),
        }
        for k in range(T)
    ]
    meta = {
        "experiment": "unit",
        "system": "rewag",
        "seed": 0,
        "grid": GRID,
        "config": {"camera": {"name": "fov90", "mount_yaw_deg": 0.0}},
    }
    records = pf.run(odo, sims, truth, keep="full", extras=extras, meta=meta)
    return path, records, truth


def to_xy(uv) -> np.ndarray:
    x_min, _, _, y_max = GRID.bounds
    uv = np.asarray(uv, dtype=np.float64).reshape(-1, 2)
    return np.stack([uv[:, 0] + x_min, y_max - uv[:, 1]], axis=1)


def unit(heading_deg: float) -> np.ndarray:
    """Forward unit vector in the view frame (east, south), by hand."""
    return np.array([math.sin(math.radians(heading_deg)), -math.cos(math.radians(heading_deg))])


def test_pose_entities_at_every_step(pose_run):
    path, _, _ = pose_run
    steps = read_steps(path)
    for entity in (*POSE_ENTITIES, "metrics/heading_error_deg", "metrics/heading_spread_deg"):
        assert steps[entity] == list(range(T)), entity
    counts = {k: len(v) for k, v in read_rows(path, "world/headings", "Arrows2D:vectors").items()}
    assert counts == dict.fromkeys(range(T), ARROWS)


def test_arrows_point_along_the_particles_headings(pose_run):
    path, records, _ = pose_run
    origins = read_rows(path, "world/headings", "Arrows2D:origins")
    vectors = read_rows(path, "world/headings", "Arrows2D:vectors")
    logged = read_rows(path, "world/particles", "Points2D:positions")
    length = PARTICLE_ARROW_TILES * GRID.tile_m
    for k in (0, 3, T - 1):
        rec, xy = records[k], to_xy(origins[k])
        pts = to_xy(logged[k])
        d_logged = np.sqrt(((xy[:, None] - pts[None]) ** 2).sum(-1)).min(axis=1)
        assert d_logged.max() < 1e-6, "arrows start at particles of the logged subsample"
        p = rec.particles_xy.astype(np.float64)
        matched = set()
        for o, vec in zip(xy, np.asarray(vectors[k], dtype=np.float64)):
            near = np.flatnonzero(np.sqrt(((p - o) ** 2).sum(1)) < 1e-2)
            errs = [np.abs(vec - length * unit(float(rec.headings_deg[i]))).max() for i in near]
            assert near.size and min(errs) < 1e-3, (k, o, vec)
            matched.add(int(near[int(np.argmin(errs))]))
        assert len(matched) == ARROWS  # distinct particles
        spacing = np.diff(sorted(matched))
        assert spacing.min() >= N // SUBSAMPLE, "a uniform subsample, not a clump"


def circular(headings: np.ndarray, log_weights: np.ndarray) -> tuple[float, float]:
    """Weighted circular mean and spread sqrt(-2 ln R), degrees, by loops."""
    c = s = 0.0
    for h, lw in zip(headings.tolist(), log_weights.tolist()):
        c += math.exp(lw) * math.cos(math.radians(h))
        s += math.exp(lw) * math.sin(math.radians(h))
    return math.degrees(math.atan2(s, c)) % 360.0, math.degrees(
        math.sqrt(-2 * math.log(math.hypot(c, s)))
    )


def test_frustum_and_heading_arrows(pose_run):
    path, records, truth = pose_run
    strips = {
        who: read_rows(path, f"world/{who}_frustum", "LineStrips2D:strips")
        for who in ("estimate", "true")
    }
    heads = {
        who: read_rows(path, f"world/{who}_heading", "Arrows2D:vectors")
        for who in ("estimate", "true")
    }
    starts = read_rows(path, "world/estimate_heading", "Arrows2D:origins")
    for k in range(T):
        rec = records[k]
        mean, _ = circular(rec.headings_deg, rec.log_weights)
        assert abs((rec.estimate_heading_deg - mean + 180) % 360 - 180) < 1e-2
        for who, xy, h in (
            ("estimate", rec.estimate_xy, rec.estimate_heading_deg),
            ("true", truth[k, :2], truth[k, 2]),
        ):
            (strip,) = strips[who][k]
            left, apex, right = to_xy(strip)
            assert apex == pytest.approx(xy, abs=1e-2)
            uv = np.asarray(strip, dtype=np.float64)
            for end, sign in ((uv[0], -1), (uv[2], 1)):
                ray = end - uv[1]
                expected = FRUSTUM_TILES * GRID.tile_m * unit(h + sign * FOV / 2)
                assert ray == pytest.approx(expected, abs=1e-3), (who, k, sign)
            (vec,) = heads[who][k]
            assert vec == pytest.approx(HEADING_ARROW_TILES * GRID.tile_m * unit(h), abs=1e-3)
        assert to_xy(starts[k][0])[0] == pytest.approx(rec.estimate_xy, abs=1e-2)


def test_heading_scalars_and_heat_map(pose_run):
    path, records, truth = pose_run
    err = read_rows(path, "metrics/heading_error_deg", "Scalars:scalars")
    spread = read_rows(path, "metrics/heading_spread_deg", "Scalars:scalars")
    heat = read_rows(path, "world/similarity", "SegmentationImage:buffer")
    x_min, _, _, y_max = GRID.bounds
    for k, rec in enumerate(records):
        _, sd = circular(rec.headings_deg, rec.log_weights)
        assert spread[k][0] == pytest.approx(sd, rel=1e-3, abs=1e-3)
        assert spread[k][0] == pytest.approx(rec.metrics["heading_spread_deg"], rel=1e-6)
        d = abs(rec.estimate_heading_deg - truth[k, 2]) % 360.0
        assert err[k][0] == pytest.approx(min(d, 360.0 - d), abs=1e-4)
        img = np.asarray(heat[k][0], dtype=np.uint8).reshape(GRID.rows, GRID.cols)
        i, j = np.unravel_index(np.argmax(img), img.shape)
        best = max(range(GRID.n_tiles), key=lambda t: max(rec.similarity[t].tolist()))
        cx, cy = GRID.center_xy_of_index(best)
        assert ((j + 0.5) * GRID.tile_m, (i + 0.5) * GRID.tile_m) == pytest.approx(
            (cx - x_min, y_max - cy)
        )
    assert err[T - 1][0] < 45.0, "the heading converged on this easy run"


def test_camera_image_beside_the_map(pose_run):
    path, _, _ = pose_run
    blob = read_rows(path, "ground/panorama", "EncodedImage:blob")[2][0]
    assert Image.open(io.BytesIO(bytes(blob))).size == (32, 32)
    reader = rr.chunk.RrdReader(path)
    names: dict[str, object] = {}
    for chunk in reader.stream(store=reader.blueprints()[0]):
        rb = chunk.to_record_batch()
        if "ViewBlueprint:display_name" in rb.schema.names:
            names[chunk.entity_path] = rb.column("ViewBlueprint:display_name").to_pylist()[-1][0]
    assert {"map", "camera", "panorama", "heading error and spread (deg)"} <= set(names.values())


PLANAR = {
    "world/particles",
    "world/truth",
    "world/estimate",
    "world/true_path",
    "world/estimate_path",
    "world/similarity",
    "world/fine",
    "ground/panorama",
    "ground/panorama_view",
    *(f"metrics/{m}" for m in ("error_m", "rms_to_truth_m", "spread_m", "ess", "max_similarity")),
    *(f"metrics/log10/{m}" for m in ("error_m", "rms_to_truth_m", "spread_m")),
    "world/map",
    "world/grid",
    "config",
    "status",
    "__properties",
}


def test_planar_run_keeps_its_entities(tmp_path):
    path = tmp_path / "planar.rrd"
    real_run(path, n_steps=3)
    got = set(read_steps(path))
    assert got - PLANAR == set() and PLANAR - got <= {"world/fine", "__properties"}, got ^ PLANAR
