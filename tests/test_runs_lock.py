"""The runs folder cannot lie either (issue 25, sections 2 and 3): one writer per run, nothing
left behind by a killed or terminated run, a finished run reused only when every file is the one
its summary records (size and sha256), and a full disk or a runs folder that is a file read as
one line.

``wag run`` is driven through :func:`wag.cli.main`, in this process and in subprocesses, on the
small synthetic scenario of ``synthetic_runs`` (its inputs put in place of the world's); a
subprocess can be held at a step of its run (it writes a marker there and waits for a release
file), so a second writer, a SIGKILL or a SIGTERM meets it in the middle of its run.
"""

from __future__ import annotations

import errno
import hashlib
import json
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pandas as pd
import pytest
from synthetic_runs import TIMING, conf_for, install_synthetic, particle_steps, run

from wag.errors import UserError, is_user_error
from wag.experiments import run_paths
from wag.experiments.runlock import RunLockedError, lock_path, run_lock
from wag.io import DiskFullError, partial_path

EXPERIMENT = "chicago-c1"
SETTINGS = ["n_particles=3000", "init.sigma_m=300.0", "init.offset_m=150.0"]


SCRIPT = """
import sys
from pathlib import Path
sys.path.insert(0, {tests!r})
from synthetic_runs import hold_at, install_synthetic
install_synthetic()
hold_at({step}, Path({marker!r}), Path({release!r}))
from wag.cli import main
sys.exit(main({argv!r}))
"""


def cli_args(runs: Path, seed: int = 0, *extra: str) -> list[str]:
    args = ["run", EXPERIMENT, "--system", "wag", "--seeds", str(seed), "--runs-dir", str(runs)]
    for s in SETTINGS:
        args += ["--set", s]
    return [*args, "--quiet", *extra]


class Held:
    """A ``wag run`` subprocess held at ``step`` of its run."""

    def __init__(self, tmp: Path, runs: Path, step: int = 3, seed: int = 0) -> None:
        self.marker, self.release = tmp / f"at-step-{seed}", tmp / f"release-{seed}"
        script = SCRIPT.format(
            tests=str(Path(__file__).parent),
            step=step,
            marker=str(self.marker),
            release=str(self.release),
            argv=cli_args(runs, seed),
        )
        env = {**os.environ, "PYTHONPATH": os.pathsep.join(sys.path), "WAG_DATA": str(tmp / "d")}
        self.proc = subprocess.Popen(
            [sys.executable, "-c", script], env=env, stderr=subprocess.PIPE, text=True
        )
        deadline = time.monotonic() + 120
        while not self.marker.exists():
            if self.proc.poll() is not None:
                raise AssertionError(self.proc.stderr.read())
            assert time.monotonic() < deadline, "the subprocess never reached the step"
            time.sleep(0.02)

    def finish(self, sig: int | None = None) -> tuple[int, str]:
        if sig is None:
            self.release.write_text("go")
        else:
            self.proc.send_signal(sig)
        try:
            err = self.proc.communicate(timeout=120)[1]
        finally:
            if self.proc.poll() is None:
                self.proc.kill()
        return self.proc.returncode, err


@pytest.fixture
def cli(tmp_path, monkeypatch):
    """``wag run`` in this process on the synthetic scenario, with a temporary data root."""
    install_synthetic(monkeypatch.setattr)
    monkeypatch.setenv("WAG_DATA", str(tmp_path / "d"))
    return tmp_path / "runs"


def leftovers(runs: Path) -> list[str]:
    return sorted(
        p.name for p in (runs / EXPERIMENT).iterdir() if p.name.startswith(".") or ".lock" in p.name
    )


def same_run(a: dict[str, Path], b: dict[str, Path]) -> None:
    pd.testing.assert_frame_equal(
        pd.read_parquet(a["table"]).drop(columns=TIMING),
        pd.read_parquet(b["table"]).drop(columns=TIMING),
    )


def test_a_second_writer_of_a_run_stops_naming_the_lock_and_the_other_pid(tmp_path, cli, capsys):
    from wag.cli import main

    held = Held(tmp_path, cli)
    lock = lock_path(run_paths(cli, EXPERIMENT, "wag", 0)["summary"])
    assert main(cli_args(cli)) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and str(lock) in err and f"pid {held.proc.pid}" in err
    assert "wag run" in err and "wait for it to finish" in err
    assert main(cli_args(cli, 0, "--overwrite")) == 2  # --overwrite does not bypass it
    assert main(cli_args(cli, 1)) == 0  # another seed into the same folder goes on beside it
    rc, stderr = held.finish()
    assert rc == 0, stderr
    assert leftovers(cli) == []  # both locks gone
    p0, p1 = (run_paths(cli, EXPERIMENT, "wag", k) for k in (0, 1))
    s0 = json.loads(p0["summary"].read_text())
    assert s0["output_sha256"]["rrd"] == hashlib.sha256(p0["rrd"].read_bytes()).hexdigest()
    assert s0["config"]["n_particles"] == 3000 and p1["summary"].exists()
    capsys.readouterr()
    assert main(cli_args(cli)) == 0 and "(reused)" in capsys.readouterr().out


def test_a_killed_runs_lock_is_taken_over_and_its_temporaries_swept(tmp_path, cli, capsys):
    from wag.cli import main

    reference = tmp_path / "reference"
    assert main(cli_args(reference)) == 0
    held = Held(tmp_path, cli)
    rc, _ = held.finish(signal.SIGKILL)
    assert rc == -signal.SIGKILL
    left = leftovers(cli)  # what a SIGKILL leaves: the lock and the streamed recording's temporary
    paths = run_paths(cli, EXPERIMENT, "wag", 0)
    assert lock_path(paths["summary"]).name in left
    assert any(n.startswith(f".{partial_path(paths['rrd']).name}.tmp-") for n in left), left
    stray = paths["summary"].parent / f".{paths['summary'].name}.tmp-abc123.json"
    stray.write_bytes(b"x" * 1000)  # as left by a kill while the summary was being written
    other = paths["summary"].parent / ".wag-seed10.json.tmp-abc123.json"  # another run's
    other.write_text("{}")
    capsys.readouterr()
    assert main(cli_args(cli)) == 0
    assert leftovers(cli) == [other.name]  # this run's temporaries and lock gone, not others'
    same_run(paths, run_paths(reference, EXPERIMENT, "wag", 0))


def test_sigterm_is_an_interrupt_with_a_message_and_leaves_only_the_partial_recording(
    tmp_path, cli
):
    from wag.cli import main

    reference = tmp_path / "reference"
    assert main(cli_args(reference)) == 0
    held = Held(tmp_path, cli, step=4)
    rc, err = held.finish(signal.SIGTERM)
    assert rc == 143, err
    assert err.strip().splitlines()[-1] == "terminated (SIGTERM); rerun the same command to resume"
    paths = run_paths(cli, EXPERIMENT, "wag", 0)
    partial = partial_path(paths["rrd"])
    assert leftovers(cli) == [] and sorted(p.name for p in paths["summary"].parent.iterdir()) == [
        partial.name
    ]
    assert particle_steps(partial) == list(range(5))  # a readable recording of the steps done
    assert main(cli_args(cli)) == 0
    assert leftovers(cli) == [] and not partial.exists()
    same_run(paths, run_paths(reference, EXPERIMENT, "wag", 0))


def test_a_file_changed_in_place_is_not_reused(tmp_path):
    conf = conf_for(max_steps=6)
    calls: list = []
    run(conf, 0, tmp_path, calls, rerun=True)
    p = run_paths(tmp_path, EXPERIMENT, "wag", 0)
    for k in ("rrd", "table", "clouds"):
        good = p[k].read_bytes()
        flipped = bytearray(good)
        flipped[len(flipped) // 2] ^= 0x01  # one bit, the same size
        p[k].write_bytes(bytes(flipped))
        n = len(calls)
        run(conf, 0, tmp_path, calls, rerun=True)
        assert len(calls) == n + 1, f"a flipped {k} was reused"
        s = json.loads(p["summary"].read_text())
        assert s["output_sha256"][k] == hashlib.sha256(p[k].read_bytes()).hexdigest()
        run(conf, 0, tmp_path, calls, rerun=True)
        assert len(calls) == n + 1  # whole again: reused
    s = json.loads(p["summary"].read_text())
    del s["output_sha256"]  # a summary from before the sha256 were recorded
    p["summary"].write_text(json.dumps(s))
    run(conf, 0, tmp_path, calls, rerun=True)
    assert len(calls) == 5 and "output_sha256" in json.loads(p["summary"].read_text())


def test_a_lock_names_its_holder_and_goes_with_it(tmp_path):
    summary = tmp_path / "e" / "wag-seed0.json"
    code = (
        "import sys, time; from wag.experiments.runlock import run_lock\n"
        f"with run_lock({str(summary)!r}):\n"
        "    print('held', flush=True); time.sleep(60)\n"
    )
    proc = subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.PIPE, text=True)
    try:
        assert proc.stdout.readline().strip() == "held"
        with pytest.raises(RunLockedError, match=f"pid {proc.pid}") as info:
            with run_lock(summary):
                pass
        assert is_user_error(info.value) and str(lock_path(summary)) in str(info.value)
        holder = json.loads(lock_path(summary).read_text())
        assert holder["pid"] == proc.pid and holder["host"]
    finally:
        proc.kill()
        proc.wait()
    with run_lock(summary) as lock:  # the kernel let go of it with the process: taken over
        assert json.loads(lock.read_text())["pid"] == os.getpid()
    assert not lock_path(summary).exists()


def test_a_runs_folder_that_is_a_file_is_one_line_before_any_work(tmp_path, cli, capsys):
    from wag.cli import main

    cli.mkdir()
    (cli / EXPERIMENT).write_text("not a folder")
    assert main(cli_args(cli)) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and f"{cli / EXPERIMENT}" in err and "is a file" in err
    assert "--runs-dir" in err and sorted(p.name for p in cli.iterdir()) == [EXPERIMENT]
    with pytest.raises(UserError, match="is a file"):
        run(conf_for(max_steps=4), 0, cli)


def test_a_full_disk_is_one_line_and_leaves_the_old_set_whole(tmp_path, cli, monkeypatch, capsys):
    from wag.cli import main

    assert main(cli_args(cli)) == 0
    paths = run_paths(cli, EXPERIMENT, "wag", 0)
    before = {k: p.read_bytes() for k, p in paths.items()}
    real = pd.DataFrame.to_parquet

    def full(self, path, *a, **kw):  # half the file written, then the disk is full
        real(self, path, *a, **kw)
        Path(path).write_bytes(Path(path).read_bytes()[:100])
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC), str(path))

    monkeypatch.setattr(pd.DataFrame, "to_parquet", full)
    capsys.readouterr()
    assert main(cli_args(cli, 0, "--overwrite")) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and "no space left on the device" in err
    assert str(partial_path(paths["table"])) in err and "free some space" in err
    assert {k: p.read_bytes() for k, p in paths.items()} == before  # the old set, byte for byte
    assert sorted(p.name for p in paths["summary"].parent.iterdir()) == sorted(
        p.name for p in paths.values()
    )  # no temporary, partial or lock file left
    with pytest.raises(DiskFullError):
        run(conf_for(max_steps=4), 1, cli)


@pytest.mark.skipif(shutil.which("unshare") is None, reason="needs unshare for a small tmpfs")
def test_a_really_full_disk_is_one_line(tmp_path):
    """A real ENOSPC: ``wag run`` into a 256 KB tmpfs (a private mount namespace), where the
    recording and the table cannot all fit."""
    probe = subprocess.run(
        ["unshare", "-rm", "sh", "-c", f"mount -t tmpfs -o size=64k tmpfs {tmp_path}"],
        capture_output=True,
    )
    if probe.returncode != 0:
        pytest.skip("no private mounts here (unshare -rm)")
    runs = tmp_path / "runs"
    code = (
        f"import sys; sys.path.insert(0, {str(Path(__file__).parent)!r})\n"
        "from synthetic_runs import install_synthetic; install_synthetic()\n"
        "from wag.cli import main\n"
        f"sys.exit(main({cli_args(runs)!r}))\n"
    )
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(sys.path), "WAG_DATA": str(tmp_path / "d")}
    shell = (
        f"mount -t tmpfs -o size=256k tmpfs {tmp_path} && "
        f'{sys.executable} -c "$CODE"; rc=$?; ls -A {runs}/{EXPERIMENT}; exit $rc'
    )
    out = subprocess.run(
        ["unshare", "-rm", "sh", "-c", shell],
        env={**env, "CODE": code},
        capture_output=True,
        text=True,
        timeout=300,
    )
    # one line of ours (Rerun's file writer logs its own lines around it)
    ours = [line for line in out.stderr.splitlines() if line.startswith("wag run: ")]
    assert out.returncode == 2, out.stderr
    assert len(ours) == 1 and "no space left on the device" in ours[0], out.stderr
    assert "Traceback" not in out.stderr
    assert out.stdout.split() == [], out.stdout  # nothing half-written left in the folder
