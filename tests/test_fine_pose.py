"""The coarse-to-fine stage over pose (issue 28, ``rewag-fine``; wag.filter.fine's
PoseFineMeasurement, wag.system.fine's CropLattice with a pose network): the fine likelihood of a
(position, heading) against a brute-force loop, the pose filter's weights against the sum of the
two likelihoods computed on their own, the lattice's K-bin embeddings against each crop embedded
on its own, the networks a filter may take, and a tiny end-to-end pose run through the
experiment runner in which the stage switches on and brings the estimate closer."""

from __future__ import annotations

import json
import math

import numpy as np
import pandas as pd
import pytest
import torch
from pose_runs import N_STEPS, K, pose_inputs, pose_route
from synthetic_runs import GRID

from wag.config import ConfigError
from wag.filter import GaussianModel, PoseMotionModel, PoseParticleFilter, heading_bin
from wag.filter.fine import FineGate, FineMeasurement, PoseFineMeasurement, fine_measurement, fine_z


def _pose_measurement(rng: np.random.Generator, rows=5, cols=6, k=8) -> PoseFineMeasurement:
    return PoseFineMeasurement(
        origin_xy=np.array([400.0, 900.0]),
        step_m=15.0,
        similarities=rng.uniform(-0.2, 0.9, size=(rows, cols, k)),
        sigma=0.05,
    )


def _brute(m: PoseFineMeasurement, x: float, y: float, theta: float) -> float:
    """The fine log-likelihood at one pose by explicit loops over the nodes and bins: the node
    at the smallest distance (inside when the point is within half a step of the lattice's edge
    nodes on each axis), the bin whose centre 360 k / K is the nearest on the circle, the
    Gaussian on z; off the lattice, the log of the cells' mean likelihood."""
    rows, cols, k = m.similarities.shape
    cells = [(r, c, b) for r in range(rows) for c in range(cols) for b in range(k)]
    s_max = max(m.similarities[r][c][b] for r, c, b in cells)

    def logn(z: float) -> float:
        return -0.5 * (z / m.sigma) ** 2 - math.log(m.sigma * math.sqrt(2 * math.pi))

    x0, y0 = m.origin_xy
    h = m.step_m
    x_in = x0 - h / 2 <= x <= x0 + (cols - 1) * h + h / 2
    y_in = y0 - (rows - 1) * h - h / 2 <= y <= y0 + h / 2
    if not (x_in and y_in):
        total = sum(math.exp(logn(s_max - m.similarities[r][c][b])) for r, c, b in cells)
        return math.log(total / len(cells))
    d = {
        (r, c): math.hypot(x - (x0 + c * h), y - (y0 - r * h))
        for r in range(rows)
        for c in range(cols)
    }
    r, c = min(d, key=d.get)

    def arc(b: int) -> float:
        return abs((theta - 360.0 * b / k + 180.0) % 360.0 - 180.0)

    b = min(range(k), key=arc)
    return logn(s_max - m.similarities[r][c][b])


def test_pose_fine_likelihood_equals_a_brute_force_loop() -> None:
    rng = np.random.default_rng(0)
    m = _pose_measurement(rng)
    x0, y0, x1, y1 = m.bounds
    assert (x0, y0, x1, y1) == (400.0, 840.0, 475.0, 900.0) and m.n_bins == 8
    pts = np.concatenate(
        [rng.uniform((x0 - 20, y0 - 20), (x1 + 20, y1 + 20), size=(500, 2)), m.centres_xy()]
    )
    headings = rng.uniform(0.0, 360.0, len(pts))
    got = m.log_likelihood_pose(pts, headings)
    want = np.array([_brute(m, x, y, t) for (x, y), t in zip(pts, headings, strict=True)])
    np.testing.assert_allclose(got, want, rtol=1e-12, atol=1e-9)
    assert np.sum(got != m.outside) > 200 and np.sum(got == m.outside) > 50  # both kinds seen
    # float32 particles, as the filter holds them, land in the same cells
    f32 = m.log_likelihood_pose(pts.astype(np.float32), headings.astype(np.float32))
    np.testing.assert_allclose(f32, want, rtol=1e-6, atol=1e-6)
    # the best cell: its node and its bin's centre; z there is 0
    r, c, b = np.unravel_index(np.argmax(m.similarities), m.similarities.shape)
    np.testing.assert_allclose(m.best_xy(), m.centres_xy()[r * 6 + c])
    assert m.best_heading_deg() == 45.0 * b
    np.testing.assert_allclose(fine_z(m, m.best_xy()[None], np.array([45.0 * b])), [0.0])
    with pytest.raises(ValueError, match="headings"):
        fine_z(m, m.best_xy()[None])
    with pytest.raises(ValueError, match="outside"):
        fine_z(m, np.array([[x1 + 8.0, y1]]), np.array([0.0]))
    # the pose measurement needs headings; a planar one ignores them
    with pytest.raises(TypeError, match="headings"):
        m.log_likelihood_xy(pts)
    planar = fine_measurement(m.origin_xy, m.step_m, m.similarities[:, :, 0], 0.05)
    assert type(planar) is FineMeasurement and type(fine_measurement(*_args(m))) is type(m)
    np.testing.assert_array_equal(
        planar.log_likelihood_pose(pts, headings), planar.log_likelihood_xy(pts)
    )
    with pytest.raises(ValueError, match="heading bins"):
        PoseFineMeasurement(m.origin_xy, 15.0, m.similarities[:, :, 0], 0.05)


def _args(m: FineMeasurement) -> tuple:
    return m.origin_xy, m.step_m, m.similarities, m.sigma


def test_pose_filter_adds_the_fine_log_likelihood() -> None:
    """One pose step with a fine measurement: the log-weights are the normalised sum of the
    coarse Gaussian at each particle's (tile, bin), by a loop, and the fine log-likelihood at its
    (position, heading); a planar filter refuses the pose measurement."""
    from wag.filter.particle_filter import ParticleFilter

    rng = np.random.default_rng(2)
    m = _pose_measurement(rng, 9, 9, K)
    s = rng.uniform(-1, 1, (GRID.n_tiles, K)).astype(np.float32)
    f = PoseParticleFilter(
        GRID, GaussianModel(0.1), PoseMotionModel(), 3000, K, rng=np.random.default_rng(3)
    )
    f.init_gaussian(np.array([450.0, 850.0]), 60.0)
    xy, h = f.particles_xy.copy(), f.headings_deg.copy()
    rec = f.step(None, s, fine=m)
    coarse = np.full(len(xy), -np.inf)
    for i in range(len(xy)):
        tile = GRID.index_of_xy(xy[i : i + 1].astype(np.float64))[0]
        if tile >= 0:
            coarse[i] = -0.5 * ((float(s.max()) - float(s[tile, heading_bin(h[i], K)])) / 0.1) ** 2
    total = coarse + m.log_likelihood_pose(xy, h)
    ok = np.isfinite(total)
    assert ok.sum() > 2500
    want = total[ok] - np.logaddexp.reduce(total[ok])
    np.testing.assert_allclose(rec.log_weights[ok], want, atol=1e-7)
    assert np.all(np.isneginf(rec.log_weights[~ok]))
    planar = ParticleFilter(GRID, GaussianModel(0.1), n_particles=100, rng=np.random.default_rng(4))
    planar.init_gaussian(np.array([450.0, 850.0]), 60.0)
    with pytest.raises(TypeError, match="headings"):
        planar.step(None, s[:, 0].copy(), fine=m)


# ---------------------------------------------------------------------------------------------
# The crop lattice with a pose network, and the networks a filter may take
# ---------------------------------------------------------------------------------------------


def _tiny_pose_net():
    from wag.nn.pose import PoseModelConfig, PoseNet

    torch.manual_seed(0)
    return PoseNet(PoseModelConfig(channels=(8, 8, 16, 16), heads=2, dim=16)).eval()


@pytest.fixture(scope="module")
def chicago(tmp_path_factory):
    from wag.world.world import world_for

    mp = pytest.MonkeyPatch()
    mp.setenv("WAG_DATA", str(tmp_path_factory.mktemp("fine-pose")))
    yield world_for("chicago", 0)
    mp.undo()


def test_crop_lattice_embeds_each_crop_at_k_bins_as_alone(chicago) -> None:
    from wag.nn.pose import embed_tiles_headings
    from wag.system.fine import CropLattice

    model = _tiny_pose_net()
    lattice = CropLattice(chicago, model, 30.0, 15.0)
    assert lattice.n_bins == 16 and lattice.side == 5
    centre = chicago.sample_street_xy(1, np.random.default_rng(5), split="test")[0]
    origin, step, emb = lattice(centre)
    assert emb.shape == (5, 5, 16, 16) and step == 15.0
    nodes = FineMeasurement(origin, step, np.zeros((5, 5)), 1.0).centres_xy()
    for n, node in enumerate(nodes):  # each crop rendered and embedded on its own
        crop = chicago.render_aerial(node, chicago.grid.tile_m, 64)
        alone = embed_tiles_headings(model, crop[None])[0]
        np.testing.assert_allclose(emb[n // 5, n % 5], alone, atol=2e-5)
    # the stage's measurement of a query on it is the pose one, its cells the dot products
    from wag.filter.tracker import FineStage

    q = emb[2, 3, 7] + 0.01
    q /= np.linalg.norm(q)
    fm = FineStage(lattice, FineGate(0.5, 60.0), 0.1).measure(q, centre)
    assert isinstance(fm, PoseFineMeasurement) and fm.similarities.shape == (5, 5, 16)
    np.testing.assert_allclose(fm.similarities[1, 4], emb[1, 4] @ q, rtol=1e-5)


def test_a_fine_network_must_suit_the_filter() -> None:
    """A panorama network for a pose filter's fine stage is refused, naming the setting and the
    fix (the agent has only its camera's image), and so is a pose network for a planar filter
    (its crops need headings). rewag-fine's own networks pass."""
    from wag.nn import ModelConfig, SiameseNet
    from wag.system.fits import check_fine_network
    from wag.system.presets import FINE_DEFAULTS, make_config

    conf = make_config("chicago-c1-fov90", "rewag-fine")
    assert conf["system"]["fine"] == {**FINE_DEFAULTS, "checkpoint": "rewag-fov90"}
    assert conf["system"]["checkpoint"] == "rewag-fov90" and conf["system"]["filter"] == "pose"
    assert "fine" not in make_config("chicago-c1-fov90", "rewag")["system"]  # hashes unchanged
    panorama, pose = SiameseNet(ModelConfig()), _tiny_pose_net()
    check_fine_network(conf, pose)
    with pytest.raises(ConfigError, match=r"system.fine.checkpoint=.*panorama network.*rewag"):
        check_fine_network(conf, panorama)
    planar = make_config("chicago-c1-fov90", "wag-fine")
    check_fine_network(planar, panorama)
    with pytest.raises(ConfigError, match=r"system.fine.checkpoint=.*pose-aware.*'particle'"):
        check_fine_network(planar, pose)
    with pytest.raises(ConfigError, match="system.fine.threshold"):
        make_config("chicago-c1-fov90", "rewag-fine", {"system": {"fine": {"threshold": 2.0}}})


# ---------------------------------------------------------------------------------------------
# End to end: a pose run with the fine stage through the experiment runner
# ---------------------------------------------------------------------------------------------

STEP_M = 15.0
#: The synthetic crops' similarity falls with distance as ``exp(-d^2 / (2 L^2))``, L = 20 m
#: (random Fourier features, F a bin), and is 0 between different bins.
KERNEL_M, FEATURES = 20.0, 48


def _features(xy: np.ndarray, bins: np.ndarray) -> np.ndarray:
    """``(N, K * F)`` unit vectors of the points ``xy`` seen at heading bins ``bins``: random
    Fourier features of the position in the bin's own block of ``F`` (fixed draws)."""
    w = np.random.default_rng(11).normal(0.0, 1.0 / KERNEL_M, (FEATURES, 2))
    b = np.random.default_rng(12).uniform(0.0, 2.0 * np.pi, FEATURES)
    out = np.zeros((len(xy), K, FEATURES), np.float32)
    out[np.arange(len(xy)), bins] = np.cos(np.asarray(xy) @ w.T + b)
    out = out.reshape(len(xy), -1)
    return out / np.linalg.norm(out, axis=1, keepdims=True)


class SyntheticCrops:
    """A crop source on a fixed 15 m lattice of +-90 m (the centre snapped to it, as CropLattice
    snaps to pixels) whose crop at node ``x`` and bin ``k`` is ``_features(x, k)``: a network
    whose similarity peaks at the truth's position and heading bin. ``calls`` counts the
    lattices."""

    n = 6

    def __init__(self) -> None:
        self.calls = 0

    def __call__(self, centre_xy: np.ndarray) -> tuple[np.ndarray, float, np.ndarray]:
        self.calls += 1
        ci, cj = np.round(np.asarray(centre_xy) / STEP_M).astype(int)
        side = 2 * self.n + 1
        r, c = np.divmod(np.arange(side * side), side)
        nodes = np.stack([(ci - self.n + c) * STEP_M, (cj + self.n - r) * STEP_M], axis=1)
        emb = np.stack([_features(nodes, np.full(len(nodes), k)) for k in range(K)], axis=1)
        return nodes[0], STEP_M, emb.reshape(side, side, K, -1)


def test_a_pose_run_with_the_fine_stage_switches_on_and_comes_closer(tmp_path) -> None:
    """The synthetic pose scenario of tests/test_experiments_pose.py (a loop of 100 m steps on a
    1.44 km map of 60 m tiles, 8 heading bins; its coarse Gaussian widened to sigma 0.3), run by
    the runner as rewag and as rewag-fine (fine queries: each step's features at the true pose):
    the stage switches on once the cloud gathers (never at the first step, nor before the gate's
    mass reaches one half), measures from there on, and the last ten steps' median error of the
    three seeds falls well below the coarse system's, whose cells are 60 m tiles."""
    from wag.experiments import make_config, run_experiment
    from wag.filter.tracker import FineStage

    ckpt = tmp_path / "pose.pt"
    ckpt.write_bytes(b"not read: the synthetic inputs replace the network")
    crops = SyntheticCrops()
    xy, heading = pose_route()

    def coarse(conf):
        inp = pose_inputs(conf)
        inp.measurement = GaussianModel(0.3)
        return inp

    def with_fine(conf):
        inp = coarse(conf)
        inp.fine = FineStage(crops, FineGate(0.5, GRID.tile_m), 0.3)
        inp.fine_queries = _features(xy, heading_bin(heading, K))
        return inp

    errors = {}
    for system, prepare in (("rewag", coarse), ("rewag-fine", with_fine)):
        over = {
            "n_particles": 50_000,
            "init": {"sigma_m": 300.0, "offset_m": 150.0},
            "system": {"checkpoint": str(ckpt)},
        }
        if system == "rewag-fine":
            over["system"]["fine"] = {"checkpoint": str(ckpt)}
        conf = make_config("chicago-c1-fov90", system, over)
        e = []
        for seed in range(3):
            path = run_experiment(
                conf, seed, tmp_path, rerun=False, progress=False, prepare=prepare,
                fingerprint={"world_version": "synthetic-test"},
            )  # fmt: skip
            summary = json.loads(path.read_text())
            steps = pd.read_parquet(path.with_suffix(".parquet"))
            if system == "rewag-fine":
                on = steps["fine_on"].to_numpy()
                assert not on[0] and on[-15:].all(), on  # on for good once the cloud gathers
                assert (steps["gate_mass"].to_numpy()[on] >= 0.5).all()
                assert summary["metrics"]["fine_steps"] == int(on.sum())
                assert summary["metrics"]["final_heading_error_deg"] < 360.0 / K
            e.append(steps["error_m"].to_numpy()[-10:])
        errors[system] = float(np.median(e))
    assert crops.calls > N_STEPS
    assert errors["rewag-fine"] < 0.75 * errors["rewag"], errors
