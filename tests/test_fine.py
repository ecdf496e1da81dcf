"""The coarse-to-fine stage (wag.filter.fine, wag.system.fine): the fine likelihood against a
brute-force loop, both filters against the product of the two likelihoods computed by hand, the
gate, the crop lattice against per-crop renders, the settings, and a tiny end-to-end run in which
the stage switches on and lowers the error."""

from __future__ import annotations

import math

import numpy as np
import pytest

from wag.config import ConfigError
from wag.filter.fine import FineGate, FineMeasurement, fine_z
from wag.filter.grid import GridFilter
from wag.filter.measurement import GaussianModel
from wag.filter.motion import MotionModel
from wag.filter.particle_filter import ParticleFilter
from wag.geo import TileGrid


def _measurement(rng: np.random.Generator, rows: int = 5, cols: int = 7) -> FineMeasurement:
    return FineMeasurement(
        origin_xy=np.array([130.0, 470.0]),
        step_m=10.0,
        similarities=rng.uniform(-0.2, 0.9, size=(rows, cols)),
        sigma=0.05,
    )


def _brute(m: FineMeasurement, x: float, y: float) -> float:
    """The fine log-likelihood at one point, by explicit loops and the formulas of the module
    doc: the four surrounding nodes, bilinear weights, the Gaussian on z; off the lattice, the
    log of the nodes' mean likelihood."""
    rows, cols = m.similarities.shape
    s_max = max(m.similarities[r][c] for r in range(rows) for c in range(cols))

    def logn(z: float) -> float:
        return -0.5 * (z / m.sigma) ** 2 - math.log(m.sigma * math.sqrt(2 * math.pi))

    u = (x - m.origin_xy[0]) / m.step_m
    v = (m.origin_xy[1] - y) / m.step_m
    if not (0 <= u <= cols - 1 and 0 <= v <= rows - 1):
        total = sum(
            math.exp(logn(s_max - m.similarities[r][c])) for r in range(rows) for c in range(cols)
        )
        return math.log(total / (rows * cols))
    c0, r0 = min(int(math.floor(u)), cols - 2), min(int(math.floor(v)), rows - 2)
    fu, fv = u - c0, v - r0
    s = 0.0
    for dr, wr in ((0, 1 - fv), (1, fv)):
        for dc, wc in ((0, 1 - fu), (1, fu)):
            s += wr * wc * m.similarities[r0 + dr][c0 + dc]
    return logn(s_max - s)


def test_fine_likelihood_equals_a_brute_force_loop() -> None:
    rng = np.random.default_rng(0)
    m = _measurement(rng)
    x0, y0, x1, y1 = m.bounds
    assert (x0, y0, x1, y1) == (130.0, 430.0, 190.0, 470.0)
    pts = np.concatenate(
        [
            rng.uniform((x0 - 15, y0 - 15), (x1 + 15, y1 + 15), size=(400, 2)),
            m.centres_xy(),  # the nodes themselves, edges and corners included
        ]
    )
    got = m.log_likelihood_xy(pts)
    want = np.array([_brute(m, x, y) for x, y in pts])
    np.testing.assert_allclose(got, want, rtol=1e-12, atol=1e-9)
    # at the nodes the interpolation is the node's own similarity
    values, inside = m.interpolate(m.centres_xy())
    assert inside.all()
    np.testing.assert_allclose(values, m.similarities.ravel(), atol=1e-12)
    # float32 particles give the same numbers up to their rounding
    np.testing.assert_allclose(
        m.log_likelihood_xy(pts.astype(np.float32)), want, rtol=1e-4, atol=1e-3
    )
    best = m.best_xy()
    assert m.similarities.max() == pytest.approx(m.interpolate(best[None])[0][0])
    np.testing.assert_allclose(fine_z(m, best[None]), [0.0], atol=1e-12)
    with pytest.raises(ValueError, match="outside"):
        fine_z(m, np.array([[x1 + 1.0, y1]]))


def test_fine_measurement_refuses_bad_input() -> None:
    ok = {"origin_xy": np.zeros(2), "step_m": 10.0, "similarities": np.zeros((3, 3)), "sigma": 0.1}
    for key, bad, match in (
        ("similarities", np.zeros(9), "lattice"),
        ("similarities", np.full((3, 3), np.nan), "NaN"),
        ("step_m", 0.0, "step_m"),
        ("sigma", -1.0, "sigma"),
        ("origin_xy", np.array([np.inf, 0.0]), "origin_xy"),
    ):
        with pytest.raises(ValueError, match=match):
            FineMeasurement(**{**ok, key: bad})
    with pytest.raises(ValueError, match="threshold"):
        FineGate(0.0, 60.0)


def test_gate_mass_is_the_weight_within_one_tile() -> None:
    rng = np.random.default_rng(1)
    xy = rng.normal(0.0, 50.0, size=(1000, 2)).astype(np.float32)
    w = rng.uniform(size=1000)
    w /= w.sum()
    est = np.array([10.0, -5.0])
    gate = FineGate(0.5, 60.0)
    want = sum(w[k] for k in range(1000) if math.hypot(*(xy[k] - est)) <= 60.0)
    assert gate.mass(xy, w, est) == pytest.approx(want, rel=1e-9)
    assert gate.is_on(0.5) and not gate.is_on(0.49)


GRID = TileGrid((0.0, 0.0), 60.0, 6, 8)


def test_particle_filter_adds_the_fine_log_likelihood() -> None:
    """One step with a fine measurement: the log-weights are the normalised sum of the coarse
    (tile) and fine (point) log-likelihoods, each computed on its own."""
    rng = np.random.default_rng(2)
    m = FineMeasurement(np.array([150.0, 250.0]), 15.0, rng.uniform(0, 1, (9, 9)), 0.05)
    s = rng.uniform(-1, 1, GRID.n_tiles).astype(np.float32)
    model = GaussianModel(0.1)
    pf = ParticleFilter(GRID, model, n_particles=3000, rng=np.random.default_rng(3))
    pf.init_gaussian(np.array([210.0, 190.0]), 60.0)
    xy = pf.particles_xy.copy()
    rec = pf.step(None, s, fine=m)
    coarse = model.log_likelihood(s, GRID.index_of_xy(xy.astype(np.float64)))
    total = coarse + m.log_likelihood_xy(xy)
    ok = np.isfinite(total)
    want = total[ok] - np.logaddexp.reduce(total[ok])
    np.testing.assert_allclose(rec.log_weights[ok], want, atol=1e-9)
    assert np.all(np.isneginf(rec.log_weights[~ok]))
    # the same filter without the fine term gives the coarse weights alone
    pf2 = ParticleFilter(GRID, model, n_particles=3000, rng=np.random.default_rng(3))
    pf2.init_gaussian(np.array([210.0, 190.0]), 60.0)
    rec2 = pf2.step(None, s)
    c = coarse[np.isfinite(coarse)]
    np.testing.assert_allclose(
        rec2.log_weights[np.isfinite(coarse)], c - np.logaddexp.reduce(c), atol=1e-9
    )


def test_grid_filter_multiplies_by_the_fine_likelihood_at_every_cell() -> None:
    rng = np.random.default_rng(4)
    m = FineMeasurement(np.array([140.0, 260.0]), 15.0, rng.uniform(0, 1, (9, 11)), 0.04)
    s = rng.uniform(-1, 1, GRID.n_tiles).astype(np.float32)
    model = GaussianModel(0.1)
    kw = {"motion": MotionModel(0.02), "cell_m": 7.5, "copy_records": True}
    with_fine, without = GridFilter(GRID, model, **kw), GridFilter(GRID, model, **kw)
    for f in (with_fine, without):
        f.init_gaussian(np.array([203.0, 187.0]), 80.0)
        f.step(np.array([3.3, -2.1]), s, fine=m if f is with_fine else None)
    coarse = without.posterior.reshape(-1)
    # brute force: every cell's point through the fine likelihood, multiplied, normalised
    want = coarse * np.exp(m.log_likelihood_xy(without.cells_xy.astype(np.float64)))
    want /= want.sum()
    np.testing.assert_allclose(with_fine.posterior.reshape(-1), want, rtol=1e-6, atol=1e-15)
    # a lattice off the map leaves the posterior as the coarse one
    far = FineMeasurement(np.array([5000.0, 5000.0]), 15.0, m.similarities, 0.04)
    g = GridFilter(GRID, model, **kw)
    g.init_gaussian(np.array([203.0, 187.0]), 80.0)
    g.step(np.array([3.3, -2.1]), s, fine=far)
    np.testing.assert_allclose(g.posterior, without.posterior, rtol=1e-12)


def test_wag_fine_settings_are_validated() -> None:
    from wag.system.presets import FINE_DEFAULTS, make_config

    conf = make_config("chicago-c1", "wag-fine")
    assert conf["system"]["fine"] == FINE_DEFAULTS
    assert "fine" not in make_config("chicago-c1", "wag")["system"]  # old hashes unchanged
    conf = make_config("chicago-c1", "wag-fine", {"system": {"fine": {"threshold": 0.8}}})
    assert conf["system"]["fine"]["threshold"] == 0.8
    for key, bad in (
        ("threshold", 1.5),
        ("step_m", 0),
        ("half_m", 5.0),
        ("sigma", "guess"),
        ("checkpoint", "nope"),
    ):
        with pytest.raises(ConfigError, match=f"system.fine.{key}"):
            make_config("chicago-c1", "wag-fine", {"system": {"fine": {key: bad}}})
    with pytest.raises(ConfigError, match="system.fine"):
        make_config("chicago-c1", "wag", {"system": {"fine": {"threshold": 0.5}}})


# ---------------------------------------------------------------------------------------------
# On the synthetic world with the shipped networks
# ---------------------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def chicago(tmp_path_factory):
    from wag.nn.checkpoint import checkpoint_for
    from wag.world.world import world_for

    mp = pytest.MonkeyPatch()
    mp.setenv("WAG_DATA", str(tmp_path_factory.mktemp("fine")))
    yield world_for("chicago", 0), checkpoint_for("trinomial")[0], checkpoint_for("triplet")[0]
    mp.undo()


def test_crop_lattice_cuts_the_crops_render_aerial_gives(chicago) -> None:
    from wag.system.fine import CropLattice

    world, _, model = chicago
    lattice = CropLattice(world, model, 30.0, 15.0)
    assert (lattice.side, lattice.step_px, lattice.size_px) == (5, 16, 128)
    assert lattice.step_m == 15.0 and lattice.half_m == 30.0
    centre = world.sample_street_xy(1, np.random.default_rng(5), split="test")[0]
    c, window = lattice.window(centre)
    assert np.abs(c - centre).max() <= lattice.res / 2 + 1e-9
    crops = lattice.crops(window)
    origin = c + [-30.0, 30.0]
    m = FineMeasurement(origin, lattice.step_m, np.zeros((5, 5)), 1.0)
    for k, node in enumerate(m.centres_xy()):
        np.testing.assert_array_equal(crops[k], world.render_aerial(node, 60.0, 64))
    # the window rendered on its own is the chunk-assembled one
    assert np.mean(window == world.render_aerial(c, lattice.footprint_m, lattice.size_px)) > 0.99
    got_origin, step, emb = lattice(centre)
    np.testing.assert_allclose(got_origin, origin)
    assert emb.shape == (5, 5, 128) and step == 15.0 and lattice.calls == 1


@pytest.mark.slow
def test_fine_stage_switches_on_and_lowers_the_error(chicago, tmp_path) -> None:
    """The first 8 points of C-1 on a 17 x 27 tile window of world 0 (unseen by both networks),
    4,000 particles started at the truth, 3 filter seeds: with the fine stage on every step after
    the first, the median error of steps 2-7 falls well below the coarse system's. The Rerun
    recording shows the crop lattice at the steps the stage measured."""
    from wag.experiments.loop import RunInputs, track_route
    from wag.filter.tracker import FineStage
    from wag.nn.embed import embed_aerial_images, embed_panoramas
    from wag.rerun_log import RerunLogger, read_steps
    from wag.system.fine import CropLattice
    from wag.system.presets import make_config
    from wag.tiles.similarity import TileEmbeddings
    from wag.world import odometry

    world, coarse, fine_net = chicago
    xy = world.route("C-1").xy[:8]
    g = world.grid
    ij, _ = g.ij_of_xy(xy)
    (r0, c0), (r1, c1) = ij.min(0) - 3, ij.max(0) + 4
    x_min, _, _, y_max = g.bounds
    sub = TileGrid((x_min + c0 * g.tile_m, y_max - r1 * g.tile_m), g.tile_m, r1 - r0, c1 - c0)
    imgs = np.stack([world.render_tile(i, j) for i in range(r0, r1) for j in range(c0, c1)])
    tiles = TileEmbeddings(embed_aerial_images(coarse, imgs))
    panos = np.stack([world.render_panorama(p, size=tuple(coarse.config.pano_hw)) for p in xy])
    q, qf = embed_panoramas(coarse, panos), embed_panoramas(fine_net, panos)
    stage = FineStage(CropLattice(world, fine_net, 90.0, 15.0), FineGate(0.5, 60.0), 0.04)
    conf = make_config("chicago-c1", "wag", {"n_particles": 4000})
    errors = {}
    for name, fine in (("coarse", None), ("fine", stage)):
        e = []
        for seed in range(3):
            inputs = RunInputs(sub, xy, tiles, q, GaussianModel(0.1), fine=fine, fine_queries=qf)
            odo = odometry(xy, 0.02, np.random.default_rng([seed, 1]))
            sinks = [RerunLogger(tmp_path / f"{name}.rrd")] if seed == 0 else []
            meta = {"experiment": "chicago-c1", "system": name, "seed": seed, "grid": sub}
            steps = track_route(
                inputs,
                odo,
                {"kind": "exact", "xy": xy[0]},
                conf,
                np.random.default_rng(seed),
                sinks,
                meta,
            )
            if fine is not None:
                assert steps["fine_on"].tolist() == [False] + [True] * 7
                assert (steps["gate_mass"][1:] >= 0.5).all() and steps["t_fine_s"][0] == 0.0
            e.append(steps["error_m"].to_numpy()[2:])
        errors[name] = float(np.median(e))
    assert errors["fine"] < 0.7 * errors["coarse"], errors
    assert read_steps(tmp_path / "fine.rrd")["world/fine"] == list(range(1, 8))
    assert read_steps(tmp_path / "coarse.rrd").get("world/fine", []) == []  # static only


# ---------------------------------------------------------------------------------------------
# Denser databases (the frontier's other points)
# ---------------------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def singapore(tmp_path_factory):
    import torch

    from wag.nn import ModelConfig, SiameseNet
    from wag.world import load_world

    mp = pytest.MonkeyPatch()
    mp.setenv("WAG_DATA", str(tmp_path_factory.mktemp("dense")))
    torch.manual_seed(0)
    yield load_world("singapore", seed=0), SiameseNet(ModelConfig()).eval()
    mp.undo()


def test_dense_database_embeds_the_crop_centred_on_every_cell(singapore) -> None:
    """Overlapping 90 m crops every 45 m and a grid of 45 m tiles on synthetic Singapore (16 x 16
    tiles of 90 m): each cell's embedding is the network's embedding of the crop rendered at the
    cell's centre (enlarged by pixel doubling for the 45 m tiles); with the tile's own stride and
    footprint it is the tile database; a deleted block is rebuilt, the same."""
    from wag.nn.embed import embed_aerial_images
    from wag.tiles import dense
    from wag.tiles.cache import dense_folder

    world, model = singapore
    rng = np.random.default_rng(6)
    for stride, footprint in ((45.0, 90.0), (45.0, 45.0)):
        folder = dense_folder(world, model, stride, footprint)
        grid, e = dense.dense_embeddings(world, model, stride, footprint, False, folder)
        assert (grid.rows, grid.cols, grid.tile_m) == (32, 32, 45.0) and e.shape == (1024, 128)
        assert grid.bounds == world.grid.bounds
        cells = rng.choice(grid.n_tiles, 6, replace=False)
        crop_px = int(round(footprint / (90.0 / 64)))
        imgs = np.stack(
            [world.render_aerial(grid.center_xy_of_index(k), footprint, crop_px) for k in cells]
        )
        if crop_px < 64:
            imgs = imgs.repeat(2, axis=1).repeat(2, axis=2)
        np.testing.assert_allclose(e[cells], embed_aerial_images(model, imgs), atol=1e-5)
        (folder / "block000-000.npy").unlink()
        again = dense.dense_embeddings(world, model, stride, footprint, False, folder)[1]
        np.testing.assert_array_equal(again, e)
        assert (folder / "block000-000.npy").exists()
    grid, e = dense.dense_embeddings(world, model, 90.0, 90.0, progress=False)
    tiles = np.stack([world.render_tile(i, j) for i in range(16) for j in range(16)])
    np.testing.assert_allclose(e, embed_aerial_images(model, tiles), atol=1e-5)
    with pytest.raises(ValueError, match="divide"):
        dense.cell_grid(world.grid, 40.0)


def test_dense_systems_are_validated() -> None:
    from wag.system.presets import make_config

    conf = make_config("chicago-c1", "wag-overlap15")
    assert conf["system"]["database"] == {"stride_m": 15.0, "footprint_m": 60.0}
    with pytest.raises(ConfigError, match="system.database.stride_m"):
        make_config("chicago-c1", "wag-overlap15", {"system": {"database": {"stride_m": 25.0}}})


def test_precision_metrics_against_a_hand_made_run() -> None:
    """A 6-step table whose numbers are known: the median error from the convergence step on,
    the median odometry error against the true displacements, the fine steps."""
    import pandas as pd

    from wag.filter.steps import precision_metrics

    truth = np.array([[0, 0], [100, 0], [200, 0], [300, 0], [400, 0], [500, 0]], float)
    noise = np.array([[3, 4], [0, 1], [6, 8], [0, 2], [1, 0]], float)  # |.| = 5, 1, 10, 2, 1
    odo = np.vstack([np.full((1, 2), np.nan), np.diff(truth, axis=0) + noise])
    steps = pd.DataFrame(
        {
            "error_m": [900.0, 300.0, 9.0, 4.0, 6.0, 2.0],
            "truth_x": truth[:, 0],
            "truth_y": truth[:, 1],
            "odometry_x": odo[:, 0],
            "odometry_y": odo[:, 1],
            "fine_on": [False, False, True, True, False, True],
        }
    )
    m = precision_metrics(steps, conv=2)
    assert m["post_convergence_error_m"] == pytest.approx(np.median([9.0, 4.0, 6.0, 2.0]))
    assert m["odometry_step_error_m"] == pytest.approx(2.0)  # median of 5, 1, 10, 2, 1
    assert m["fine_steps"] == 3
    assert precision_metrics(steps, conv=None)["post_convergence_error_m"] is None


def test_frontier_points_from_hand_made_runs() -> None:
    """A frontier point's numbers are the medians over its runs of the final error and of each
    run's median error after convergence; the claim compares the fine stage with the densest
    database; the figure draws every point."""
    import pandas as pd

    from wag.figures.frontier import fig_frontier, frontier_claim, frontier_table
    from wag.studies.frontier import frontier_row

    def run(errors, rms, sim_s, fine_s=None):
        n = len(errors)
        return pd.DataFrame(
            {
                "error_m": errors,
                "rms_to_truth_m": rms,
                "t_similarity_s": [sim_s] * n,
                "truth_x": np.arange(n) * 100.0,
                "truth_y": np.zeros(n),
                "odometry_x": [np.nan] + [100.0] * (n - 1),
                "odometry_y": [np.nan] + [0.0] * (n - 1),
                "fine_on": [False] + [fine_s is not None] * (n - 1),
                "t_fine_s": [0.0] + [fine_s or 0.0] * (n - 1),
            }
        )

    coarse = [
        run([500, 40, 12, 10, 14], [900, 50, 30, 20, 25], 0.001),  # converged at 1: median 13
        run([500, 300, 20, 9, 8], [900, 200, 40, 30, 30], 0.001),  # converged at 2: median 9
        run([500, 300, 200, 100, 90], [900, 200, 90, 80, 90], 0.001),  # never
    ]
    row = frontier_row("chicago-c1", "wag", coarse, [60.0] * 3, 65536, 65536 * 512)
    assert row["final_error_m"] == 14.0  # median of 14, 8, 90
    assert row["post_convergence_error_m"] == 11.0  # median of 13 and 9 (one run never converged)
    assert row["n_converged"] == 2 and row["similarity_ms"] == pytest.approx(1.0)
    fine = [run([500, 40, 4, 3, 5], [900, 90, 10, 9, 8], 0.001, fine_s=0.05)]
    dense = [run([500, 40, 8, 7, 9], [900, 90, 20, 20, 20], 0.02)]
    rows = pd.DataFrame(
        [
            row,
            frontier_row("chicago-c1", "wag-fine", fine, [60.0], 65536, 65536 * 512),
            frontier_row("chicago-c1", "wag-overlap15", dense, [60.0], 1 << 20, (1 << 20) * 512),
        ]
    )
    assert rows["fine_ms"].tolist() == [0.0, pytest.approx(50.0), 0.0]
    claim = frontier_claim(rows)["chicago-c1"]
    assert claim["fine_m"] == 4.0 and claim["densest_m"] == 8.0 and claim["storage_ratio"] == 16.0
    assert claim["coarse_m"] == 11.0
    fig = fig_frontier(rows)
    assert len(fig.axes[0].lines) == 2 * 3  # final and after-convergence markers per point
    assert list(frontier_table(rows)["MB"]) == [33.6, 33.6, 536.9]
