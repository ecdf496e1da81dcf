"""The small synthetic scenario the run-stage tests share (helpers, not tests).

Its tile database is random unit vectors on a 1.44 km grid, and its query at each step is the
true tile's vector plus noise, so a run's results can be checked against independent
computations. :func:`run` runs an experiment on it in this process; :func:`install_synthetic`
gives ``wag run`` the same inputs in place of the world's (in this process or a subprocess);
:func:`hold_at` holds every run of a process at a step.
"""

from __future__ import annotations

import os
import time
from pathlib import Path

import numpy as np

from wag.experiments import STEP_COLUMNS, RunInputs, make_config, run_experiment
from wag.filter.measurement import ExponentialModel, GaussianModel
from wag.geo import TileGrid
from wag.tiles.similarity import TileEmbeddings

GRID = TileGrid((0.0, 0.0), 60.0, 24, 24)  # 1.44 km square
N_STEPS = 24
DIM = 24
#: The step table's timing columns (they differ from run to run).
TIMING = [c for c in STEP_COLUMNS if c.startswith("t_")]


def synthetic_inputs(conf: dict) -> RunInputs:
    rng = np.random.default_rng(1234)
    e = rng.standard_normal((GRID.n_tiles, DIM)).astype(np.float32)
    e /= np.linalg.norm(e, axis=1, keepdims=True)
    # a route of 100 m steps turning slowly, inside the grid
    heading = np.cumsum(np.r_[0.0, np.full(N_STEPS - 1, 0.25)])
    xy = np.cumsum(np.c_[np.cos(heading), np.sin(heading)] * 100.0, axis=0) + [500.0, 500.0]
    idx = GRID.index_of_xy(xy)
    assert np.all(idx >= 0)
    q = e[idx] + 0.35 * rng.standard_normal((N_STEPS, DIM)).astype(np.float32)
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    meas = conf["system"]["measurement"]
    model = (
        GaussianModel(meas["sigma"])
        if meas["kind"] == "gaussian"
        else ExponentialModel(1.5 if meas["beta"] == "fit" else meas["beta"])
    )
    return RunInputs(
        GRID, xy, TileEmbeddings(e), q.astype(np.float32), model, provenance={"synthetic": True}
    )


def conf_for(system: str = "wag", **over) -> dict:
    base = {"n_particles": 3000, "init": {"sigma_m": 300.0, "offset_m": 150.0}}
    return make_config("chicago-c1", system, {**base, **over})


def run(conf: dict, seed: int, runs_dir, calls: list | None = None, **kw):
    def prepare(c):
        if calls is not None:
            calls.append(1)
        return synthetic_inputs(c)

    return run_experiment(
        conf,
        seed,
        runs_dir,
        rerun=kw.pop("rerun", False),
        progress=False,
        prepare=prepare,
        fingerprint={"world_version": "synthetic-test"},
        **kw,
    )


def particle_steps(rrd: Path) -> list[int]:
    """The steps at which a recording logged the particles."""
    from wag.rerun_log import read_steps

    return read_steps(rrd)["world/particles"]


def install_synthetic(set_attr=setattr) -> None:
    """Give ``wag run`` the synthetic scenario in place of the world and the checkpoints
    (``set_attr``: ``monkeypatch.setattr`` in this process, ``setattr`` in a subprocess)."""
    import wag.experiments.inputs as inputs
    import wag.nn.unseen as protocol
    import wag.system.build as build

    set_attr(
        inputs, "prepare_inputs", lambda conf, progress=True, database=None: synthetic_inputs(conf)
    )
    set_attr(build, "fingerprint", lambda conf: {"world_version": "synthetic-test"})
    set_attr(inputs, "prewarm", lambda *a, **k: None)
    set_attr(protocol, "check_unseen", lambda confs, allow=False: [])


def hold_at(step: int, marker: Path, release: Path) -> None:
    """Make every run of this process stop at ``step``: write ``marker``, wait for ``release``."""
    import wag.experiments.runner as runner

    class HoldAt:
        def start(self, meta):
            pass

        def close(self, error):
            pass

        def step(self, record):
            if record.step == step:
                marker.write_text(str(os.getpid()))
                deadline = time.monotonic() + 120
                while not release.exists() and time.monotonic() < deadline:
                    time.sleep(0.02)

    original = runner.track_route

    def track_route(inputs, odo, init, conf, rng, callbacks=(), *args, **kw):
        return original(inputs, odo, init, conf, rng, [*callbacks, HoldAt()], *args, **kw)

    runner.track_route = track_route
