"""Recorded drives end to end: ``wag embed --out``, ``wag world export-drive``, ``wag localize``
against ``wag run`` for the same seed, bad drives, live streaming to a viewer stand-in, pacing.

The world is the synthetic Singapore (256 tiles), the network has random weights, 6 steps and
2,000 particles; the caches live under a temporary data root shared by the module's tests.
"""

from __future__ import annotations

import json
import shutil
import socket
import subprocess
import time
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
import torch
from localize_env import random_singapore

from wag.cli import main
from wag.experiments import STEP_COLUMNS, run_paths
from wag.localizer import Localizer, read_drive
from wag.localizer.run import drive_paths, run_drive

pytestmark = pytest.mark.slow

N_STEPS = 6
SETTINGS = ["--set", "n_particles=2000", "--set", "system.measurement.beta=2.0"]
COMPARED = [c for c in STEP_COLUMNS if not c.startswith("t_")]


@pytest.fixture(scope="module")
def env(tmp_path_factory):
    root = tmp_path_factory.mktemp("drive")
    exports = (("drive", []), ("turned", ["--heading", "random"]))
    ckpt, tiles, mp = random_singapore(root, N_STEPS, exports)
    run = ["run", "singapore", "--runs-dir", str(root / "runs"), "--quiet", *SETTINGS]
    run += ["--set", f"system.checkpoint={ckpt}", "--set", f"max_steps={N_STEPS}"]
    assert main(run) == 0
    yield root, ckpt, tiles
    mp.undo()


def localize(root: Path, tiles: Path, drive: str, out: str, *extra: str) -> int:
    """``wag localize`` with the torch threads of ``wag run`` here (the same kernels' splits)."""
    argv = ["localize", str(root / drive), "--tiles", str(tiles), "--out", str(root / out)]
    argv += ["--threads", str(torch.get_num_threads())]
    return main([*argv, "--quiet", *SETTINGS, *extra])


def test_an_exported_drive_localises_as_wag_run_bit_for_bit(env):
    from wag.rerun_log import read_steps

    root, _, tiles = env
    want = run_paths(root / "runs", "singapore", "wag", 0)
    ref = pd.read_parquet(want["table"])
    for drive in ("drive", "turned"):  # north-aligned, and rolled to random headings
        assert localize(root, tiles, drive, f"out-{drive}") == 0
        got = drive_paths(root / f"out-{drive}", "wag", 0)
        table = pd.read_parquet(got["table"])
        pd.testing.assert_frame_equal(table[COMPARED], ref[COMPARED], check_exact=True)
        s, r = json.loads(got["summary"].read_text()), json.loads(want["summary"].read_text())
        for k in ("average_error_m", "final_error_m", "convergence_step"):
            assert s["metrics"][k] == r["metrics"][k]
        assert s["prior"].startswith("exact:")  # the experiment's start, from drive.json
        assert read_steps(got["rrd"]) == read_steps(want["rrd"])  # same entities, same steps
    turned = read_drive(root / "turned")
    assert turned.heading_deg is not None and np.ptp(turned.heading_deg) > 0


def test_one_panorama_at_a_time_differs_only_by_float_rounding(env):
    """``--batch 1`` embeds each panorama alone (the robot's path): the embeddings differ from
    batched ones by rounding (about 1e-7), so the estimates agree closely, not bit for bit."""
    root, _, tiles = env
    assert localize(root, tiles, "drive", "out-b1", "--batch", "1") == 0
    a = pd.read_parquet(drive_paths(root / "out-b1", "wag", 0)["table"])
    b = pd.read_parquet(run_paths(root / "runs", "singapore", "wag", 0)["table"])
    np.testing.assert_allclose(a["estimate_x"], b["estimate_x"], atol=0.5)
    np.testing.assert_allclose(a["estimate_y"], b["estimate_y"], atol=0.5)
    np.testing.assert_allclose(a["true_similarity"], b["true_similarity"], atol=1e-5)


def test_cumulative_odometry_and_lat_lon_truth_read_as_the_displacements(env, tmp_path):
    root, _, _ = env
    drive = read_drive(root / "drive")
    folder = tmp_path / "cumulative"
    shutil.copytree(root / "drive", folder)
    pos = np.vstack([[0.0, 0.0], np.cumsum(drive.odometry_xy, axis=0)]) + [100.0, -50.0]
    lines = ["image,x_m,y_m,lat,lon"]
    for t, p in enumerate(drive.images):
        cells = [*pos[t], *drive.truth_latlon[t]]
        lines.append(",".join([p.name, *(repr(float(v)) for v in cells)]))
    (folder / "drive.csv").write_text("\n".join(lines) + "\n")
    back = read_drive(folder)
    np.testing.assert_allclose(back.odometry_xy, drive.odometry_xy, atol=1e-9)
    assert back.truth_xy is None
    from wag.geo import LocalFrame

    frame = LocalFrame(**drive.meta["frame"])
    np.testing.assert_allclose(back.truth(frame), drive.truth_xy, atol=1e-6)


def test_a_robot_drive_without_truth_or_description(env, tmp_path):
    """Only images and odometry (and a prior on the command line): a robot's own recording, so
    the system that notices it is lost (wag-recover, its lost score in the table); no error
    metrics, the truth columns NaN, and the final estimate in lat/lon."""
    root, _, tiles = env
    drive = read_drive(root / "drive")
    folder = tmp_path / "robot"
    folder.mkdir()
    lines = ["image,dx_m,dy_m"]
    for t, p in enumerate(drive.images):
        shutil.copy(p, folder / p.name)
        dx, dy = drive.odometry_xy[t - 1] if t else ("", "")
        lines.append(f"{p.name},{dx},{dy}")
    (folder / "drive.csv").write_text("\n".join(lines) + "\n")
    x, y = (float(v) for v in drive.truth_xy[0])
    prior = f"gaussian:{x + 40.0},{y - 30.0},100"
    assert localize(tmp_path, tiles, "robot", "out", "--prior", prior, "--preset", "singapore") == 0
    paths = drive_paths(tmp_path / "out", "wag-recover", 0)
    table = pd.read_parquet(paths["table"])
    s = json.loads(paths["summary"].read_text())
    assert s["system"] == "wag-recover" and table["lost"].between(0, 1).all()
    assert table[["truth_x", "error_m", "true_similarity"]].isna().all().all()
    assert (table["true_rank"] == -1).all() and "average_error_m" not in s["metrics"]
    assert s["prior"] == f"gaussian:{x + 40.0!r},{y - 30.0!r},100.0"
    lat, lon = s["metrics"]["final_estimate_latlon"]
    assert (
        abs(lat - drive.truth_latlon[-1][0]) < 0.01 and abs(lon - drive.truth_latlon[-1][1]) < 0.01
    )


def _break(folder: Path, how: str) -> str:
    """Damage a copy of the exported drive; return what the error must say."""
    csv = folder / "drive.csv"
    lines = csv.read_text().splitlines()
    if how == "missing-image":
        (folder / "000002.png").unlink()
        return f"{csv}:4: image 000002.png: no such file"
    if how == "unreadable-image":
        (folder / "000003.png").write_text("not a png\n")
        return f"{csv}:5: image {folder / '000003.png'} cannot be read"
    if how == "non-numeric":
        cells = lines[2].split(",")
        cells[1] = "abc"
        lines[2] = ",".join(cells)
        csv.write_text("\n".join(lines) + "\n")
        return f"{csv}:3: dx_m='abc' is not a number"
    if how == "row-count":
        shutil.copy(folder / "000000.png", folder / "extra.png")
        return f"{csv} has 6 rows but {folder} holds 7 images: extra.png not listed"
    if how == "unknown-column":
        lines[0] = lines[0].replace("dy_m", "dy")
        csv.write_text("\n".join(lines) + "\n")
        return f"{csv}:1: unknown column 'dy'"
    if how == "empty":
        shutil.rmtree(folder)
        folder.mkdir()
        return f"drive {folder} is empty"
    raise AssertionError(how)


@pytest.mark.parametrize(
    "how",
    ["missing-image", "unreadable-image", "non-numeric", "row-count", "unknown-column", "empty"],
)
def test_bad_drives_end_in_one_line_naming_the_file_and_line(env, tmp_path, capsys, how):
    root, _, tiles = env
    folder = tmp_path / "bad"
    shutil.copytree(root / "drive", folder)
    expected = _break(folder, how)
    out = tmp_path / "out"
    code = main(["localize", str(folder), "--tiles", str(tiles), "--out", str(out), "-q"])
    err = capsys.readouterr().err
    assert code == 2 and expected in err and "Traceback" not in err, err
    assert len(err.strip().splitlines()) == 1 and err.startswith("wag localize: ")
    assert not out.exists()  # nothing written


def test_export_and_embed_refuse_bad_requests(env, tmp_path, capsys):
    root, ckpt, tiles = env
    d, drive, port = str(tmp_path / "d"), str(root / "drive"), _free_port()
    cases = [
        (["world", "export-drive", "C-9", d], "route 'C-9': no experiment drives it"),
        (["world", "export-drive", "singapore", drive, "--world", "singapore"], "holds a drive"),
        (["world", "export-drive", "C-1", d, "--size", "7x9"], "--size '7x9'"),
        (["embed", "singapore", str(ckpt), "--out", str(tmp_path / "t.npy")], "is an .npz file"),
        (["localize", drive, "--tiles", str(tmp_path / "no.npz")], "no such file; make one"),
        (["localize", drive, "--tiles", str(tiles), "--prior", "gauss:1"], "--prior 'gauss:1'"),
        (
            [
                "localize",
                drive,
                "--tiles",
                str(tiles),
                "--connect",
                f"rerun+http://127.0.0.1:{port}",
            ],
            "no Rerun viewer answers there",
        ),
    ]
    for argv, expected in cases:
        assert main(argv) == 2, argv
        err = capsys.readouterr().err
        assert expected in err and len(err.strip().splitlines()) == 1, err


def _read(path: Path) -> tuple[dict, set]:
    """``(steps per entity of the recording, entity paths of the blueprint)`` of an .rrd."""
    import warnings

    import rerun as rr

    from wag.rerun_log import read_steps

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # a file still being received has no footer yet
        reader = rr.chunk.RrdReader(path)
        blueprint = {c.entity_path for b in reader.blueprints() for c in reader.stream(store=b)}
        return read_steps(path), blueprint


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def test_live_streaming_reaches_a_viewer_and_the_file_is_still_written(env, tmp_path):
    """The viewer stand-in is Rerun's own server saving what it receives (``rerun --save``, no
    display): it must get the very entities and steps of the recorded file."""
    from wag.rerun_log import rerun_executable

    root, _, tiles = env
    port = _free_port()
    received = tmp_path / "received.rrd"
    viewer = subprocess.Popen(
        [str(rerun_executable()), "--port", str(port), "--save", str(received)],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    try:
        deadline = time.monotonic() + 30
        while time.monotonic() < deadline:  # until it listens
            with socket.socket() as s:
                if s.connect_ex(("127.0.0.1", port)) == 0:
                    break
            time.sleep(0.1)
        url = f"rerun+http://127.0.0.1:{port}/proxy"
        assert localize(root, tiles, "drive", "out-live", "--connect", url) == 0
        saved = drive_paths(root / "out-live", "wag", 0)["rrd"]
        want = _read(saved)
        deadline = time.monotonic() + 30
        got: tuple = ({}, set())
        while time.monotonic() < deadline and got != want:
            time.sleep(0.2)
            try:
                got = _read(received)
            except Exception:  # noqa: BLE001  (still being written)
                got = ({}, set())
    finally:
        viewer.terminate()
        viewer.wait(timeout=30)
    steps, blueprint = got
    assert got == want and blueprint and steps["world/particles"] == list(range(N_STEPS))
    assert "ground/panorama" in steps


def test_realtime_paces_the_drive_by_the_odometry(env, tmp_path):
    root, ckpt, tiles = env
    drive = read_drive(root / "drive")
    loc = Localizer.from_files(
        tiles, ckpt, prior=None, overrides={"n_particles": 500}, preset="singapore"
    )
    waits: list[float] = []
    t0 = time.perf_counter()
    paths = drive_paths(tmp_path, "wag", 0)
    run_drive(drive, loc, paths, realtime_m_s=1.0, progress=False, sleep=waits.append)
    took = time.perf_counter() - t0
    dist = np.cumsum(np.hypot(*drive.odometry_xy.T))  # metres to steps 1 to T - 1, at 1 m/s
    assert len(waits) == N_STEPS - 1
    assert np.all(np.abs(np.array(waits) - dist) <= took)
