"""A run's files are consistent as a set, whatever stops it (issue 12, section 2).

A run is stopped at a seeded random step (a step callback raising ``KeyboardInterrupt`` or an
error there, or a real SIGINT sent to a subprocess waiting at that step), then rerun with and
without ``overwrite``. Each time the final set must equal an uninterrupted run's, file by file
(the tables up to their timing columns, the summaries up to timings and file sizes, the
recordings step by step), an earlier complete set must be left byte for byte, and the stopped
run's recording must be a readable ``.rrd`` of exactly the steps done, under its partial name.
"""

from __future__ import annotations

import hashlib
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from synthetic_runs import N_STEPS, TIMING, conf_for, particle_steps, run, synthetic_inputs

from wag.config import ConfigError
from wag.experiments import run_paths
from wag.experiments.runner import run_many
from wag.io import partial_path
from wag.rerun_log import read_steps

#: Seeded random steps to stop at (never the first or the last).
STOP_AT = [int(k) for k in np.random.default_rng(2024).integers(1, N_STEPS - 1, size=2)]


class StopAt:
    """Step callback raising ``error`` at step ``k`` (after the Rerun logger logged it)."""

    def __init__(self, k: int, error: type[BaseException] = KeyboardInterrupt) -> None:
        self.k, self.error = k, error

    def start(self, meta: dict) -> None:
        pass

    def step(self, record) -> None:
        if record.step == self.k:
            raise self.error(f"stopped at step {self.k}")

    def close(self, error: BaseException | None) -> None:
        pass


def files(runs_dir: Path, seed: int = 0) -> dict[str, Path]:
    return run_paths(runs_dir, "chicago-c1", "wag", seed)


def snapshot(runs_dir: Path, seed: int = 0) -> dict[str, bytes]:
    return {k: p.read_bytes() for k, p in files(runs_dir, seed).items()}


def leftovers(runs_dir: Path) -> list[str]:
    """Partial and temporary files in the experiment's folder."""
    folder = runs_dir / "chicago-c1"
    return sorted(p.name for p in folder.iterdir() if ".partial" in p.name or ".tmp-" in p.name)


def assert_same_run(got_dir: Path, want_dir: Path, seed: int = 0) -> None:
    """The set under ``got_dir`` is the uninterrupted run's under ``want_dir``."""
    got, want = files(got_dir, seed), files(want_dir, seed)
    pd.testing.assert_frame_equal(
        pd.read_parquet(got["table"]).drop(columns=TIMING),
        pd.read_parquet(want["table"]).drop(columns=TIMING),
    )
    with np.load(got["clouds"]) as a, np.load(want["clouds"]) as b:
        assert sorted(a.files) == sorted(b.files)
        for k in a.files:
            np.testing.assert_array_equal(a[k], b[k])
    drop = ("timings_s", "output_bytes", "output_sha256", "outputs")
    sa, sb = (json.loads(p["summary"].read_text()) for p in (got, want))
    assert {k: v for k, v in sa.items() if k not in drop} == {
        k: v for k, v in sb.items() if k not in drop
    }
    assert sa["outputs"] == {k: str(p) for k, p in got.items()}
    # every file the summary lists is there with the size it records
    assert sa["output_bytes"] == {k: got[k].stat().st_size for k in ("table", "clouds", "rrd")}
    assert sa["output_sha256"] == {
        k: hashlib.sha256(got[k].read_bytes()).hexdigest() for k in ("table", "clouds", "rrd")
    }
    assert read_steps(got["rrd"]) == read_steps(want["rrd"])
    assert particle_steps(got["rrd"]) == list(range(N_STEPS))


@pytest.fixture(scope="module")
def reference(tmp_path_factory) -> Path:
    """An uninterrupted run with a recording."""
    root = tmp_path_factory.mktemp("reference")
    run(conf_for(), 0, root, rerun=True)
    return root


@pytest.mark.parametrize("k", STOP_AT)
def test_an_interrupted_overwrite_keeps_the_old_set_and_a_readable_partial(tmp_path, reference, k):
    conf = conf_for()
    calls: list = []
    run(conf, 0, tmp_path, calls, rerun=True)
    before = snapshot(tmp_path)
    with pytest.raises(KeyboardInterrupt):
        run(conf, 0, tmp_path, calls, rerun=True, overwrite=True, callbacks=[StopAt(k)])
    assert snapshot(tmp_path) == before  # the complete set is untouched
    partial = partial_path(files(tmp_path)["rrd"])
    assert leftovers(tmp_path) == [partial.name]
    assert particle_steps(partial) == list(range(k + 1))  # a valid recording of the steps done
    # without overwrite the complete set is reused and the stale partial recording removed
    run(conf, 0, tmp_path, calls, rerun=True)
    assert len(calls) == 2 and snapshot(tmp_path) == before and leftovers(tmp_path) == []
    # interrupted again, then redone with overwrite: the new set replaces the old one whole
    with pytest.raises(KeyboardInterrupt):
        run(conf, 0, tmp_path, calls, rerun=True, overwrite=True, callbacks=[StopAt(k)])
    run(conf, 0, tmp_path, calls, rerun=True, overwrite=True)
    assert len(calls) == 4 and leftovers(tmp_path) == []
    assert_same_run(tmp_path, reference)


@pytest.mark.parametrize("error", [KeyboardInterrupt, RuntimeError])
def test_a_stopped_first_run_leaves_no_set_and_its_rerun_is_complete(tmp_path, reference, error):
    conf, k = conf_for(), STOP_AT[0]
    with pytest.raises(error, match=f"step {k}"):
        run(conf, 0, tmp_path, rerun=True, callbacks=[StopAt(k, error)])
    paths = files(tmp_path)
    assert not any(p.exists() for p in paths.values())  # no final-named file at all
    assert particle_steps(partial_path(paths["rrd"])) == list(range(k + 1))
    calls: list = []
    run(conf, 0, tmp_path, calls, rerun=True)  # not done: run, and the partial replaced
    assert len(calls) == 1 and leftovers(tmp_path) == []
    assert_same_run(tmp_path, reference)


def test_a_bad_threshold_fails_before_the_loop_and_writes_nothing(tmp_path):
    run(conf_for(), 0, tmp_path, rerun=True)
    before = snapshot(tmp_path)
    conf = conf_for()
    conf["converged_m"] = "abc"  # as `--set converged_m=abc` would give before validation
    with pytest.raises(ConfigError, match="converged_m='abc'"):
        run(conf, 0, tmp_path, rerun=True, overwrite=True)
    assert snapshot(tmp_path) == before and leftovers(tmp_path) == []


def test_done_is_decided_from_every_file_of_the_set(tmp_path):
    conf = conf_for(max_steps=6)
    calls: list = []
    run(conf, 0, tmp_path, calls, rerun=True)
    p = files(tmp_path)
    full = p["rrd"].read_bytes()
    p["rrd"].write_bytes(full[: len(full) // 2])  # a recording replaced by a shorter one
    run(conf, 0, tmp_path, calls, rerun=True)
    assert len(calls) == 2 and particle_steps(p["rrd"]) == list(range(6))  # redone, whole again
    run(conf, 0, tmp_path, calls, rerun=False)  # a recording is not needed: reused
    assert len(calls) == 2
    p["rrd"].unlink()
    run(conf, 0, tmp_path, calls, rerun=False)  # still reused: the recording is not needed
    assert len(calls) == 2
    run(conf, 0, tmp_path, calls, rerun=True)  # needed now: redone
    assert len(calls) == 3 and particle_steps(p["rrd"]) == list(range(6))
    s = json.loads(p["summary"].read_text())
    del s["output_bytes"]  # a summary from before sizes were recorded cannot vouch for its set
    p["summary"].write_text(json.dumps(s))
    run(conf, 0, tmp_path, calls, rerun=True)
    assert len(calls) == 4 and "output_bytes" in json.loads(p["summary"].read_text())
    run(conf, 0, tmp_path, calls, rerun=False, overwrite=True)  # no recording: the old one goes
    assert len(calls) == 5 and not p["rrd"].exists() and leftovers(tmp_path) == []


SIGINT_SCRIPT = """
import signal, sys, time
from pathlib import Path
signal.signal(signal.SIGINT, signal.default_int_handler)  # even if started with SIGINT ignored
sys.path.insert(0, {tests!r})
from synthetic_runs import conf_for, run

class WaitAt:  # at step k: say so, then wait for the signal
    def start(self, meta): pass
    def close(self, error): pass
    def step(self, record):
        if record.step == {k}:
            Path({marker!r}).write_text("at step")
            time.sleep(60)

run(conf_for(), 0, Path({runs!r}), rerun=True, overwrite=True, callbacks=[WaitAt()])
"""


@pytest.mark.slow
def test_sigint_to_a_running_process(tmp_path, reference):
    """A real Ctrl-C: a subprocess reruns a complete set with overwrite and is sent SIGINT while
    it waits at a seeded random step."""
    k = STOP_AT[1]
    run(conf_for(), 0, tmp_path, rerun=True)
    before = snapshot(tmp_path)
    marker = tmp_path / "at-step"
    script = SIGINT_SCRIPT.format(
        tests=str(Path(__file__).parent), k=k, marker=str(marker), runs=str(tmp_path)
    )
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(sys.path)}
    proc = subprocess.Popen(
        [sys.executable, "-c", script], env=env, stderr=subprocess.PIPE, text=True
    )
    try:
        deadline = time.monotonic() + 300
        while not marker.exists():
            assert proc.poll() is None, proc.stderr.read()
            assert time.monotonic() < deadline, "the subprocess never reached the step"
            time.sleep(0.05)
        proc.send_signal(signal.SIGINT)
        err = proc.communicate(timeout=120)[1]
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode != 0 and "KeyboardInterrupt" in err
    marker.unlink()
    assert snapshot(tmp_path) == before
    partial = partial_path(files(tmp_path)["rrd"])
    assert leftovers(tmp_path) == [partial.name]
    assert particle_steps(partial) == list(range(k + 1))
    run(conf_for(), 0, tmp_path, rerun=True, overwrite=True)
    assert leftovers(tmp_path) == []
    assert_same_run(tmp_path, reference)


def test_run_many_says_which_runs_it_reused(tmp_path):
    lines: list[str] = []
    kw = {
        "overrides": {"n_particles": 2000, "init": {"sigma_m": 300.0, "offset_m": 150.0}},
        "rerun": "first",
        "progress": False,
        "log": lines.append,
        "prepare": synthetic_inputs,
        "fingerprint": lambda c: {"world_version": "synthetic-test"},
    }
    first = run_many(["chicago-c1"], ["wag"], [0, 1], tmp_path, **kw)
    assert [(o.seed, o.ran) for o in first] == [(0, True), (1, True)]
    assert files(tmp_path, 0)["rrd"].exists() and not files(tmp_path, 1)["rrd"].exists()
    again = run_many(["chicago-c1"], ["wag"], lambda c: [0, 2], tmp_path, **kw)
    assert [(o.seed, o.ran) for o in again] == [(0, False), (2, True)]
    assert "seed 0" in lines[2] and "(reused)" in lines[2]
    assert "seed 2" in lines[3] and "reused" not in lines[3] and " s)" in lines[3]
    assert all(line.endswith(str(o.summary)) for line, o in zip(lines, first + again, strict=True))
