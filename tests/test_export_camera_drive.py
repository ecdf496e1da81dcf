"""``wag world export-drive ROUTE DIR --camera fov90``: the camera experiment's views, body-frame
odometry and true headings, read back by :func:`wag.localizer.read_drive` (issue 28)."""

from __future__ import annotations

import numpy as np
from PIL import Image

from wag.cli import main
from wag.localizer import read_drive
from wag.system.seeding import scenario_rng
from wag.world import Camera, body_odometry
from wag.world.world import world_for


def test_a_camera_drive_holds_the_experiments_views_and_body_odometry(tmp_path, monkeypatch):
    monkeypatch.setenv("WAG_DATA", str(tmp_path / "data"))
    folder = tmp_path / "fov90"
    argv = ["world", "export-drive", "C-1", str(folder), "--camera", "fov90", "--steps", "3"]
    assert main([*argv, "--seed", "2", "-q"]) == 0
    drive = read_drive(folder)
    assert drive.meta["experiment"] == "chicago-c1-fov90" and drive.meta["format_version"] == 2
    assert drive.camera == Camera.from_name("fov90") and drive.odometry_xy is None
    route = world_for("chicago", 0).route("C-1")
    assert np.array_equal(drive.truth_xy, route.xy[:3])
    assert np.array_equal(drive.true_heading_deg, np.mod(route.heading_deg[:3], 360.0))
    want = body_odometry(
        route.xy[:3],
        drive.true_heading_deg,
        0.02,
        1.0,
        scenario_rng("chicago-c1-fov90", 2, "odometry"),
    )
    assert np.array_equal(drive.odometry_body, want)  # the stream `wag run` draws
    w = world_for("chicago", 0)
    for t in range(3):
        img = np.asarray(Image.open(drive.images[t]))
        view = w.render_view(route.xy[t], route.heading_deg[t], drive.camera, 0)
        assert img.shape == (32, 32, 3) and np.array_equal(img, view)


def test_a_camera_no_experiment_drives_is_refused(tmp_path, monkeypatch, capsys):
    monkeypatch.setenv("WAG_DATA", str(tmp_path / "data"))
    argv = ["world", "export-drive", "C-1", str(tmp_path / "d"), "--camera", "fov50", "-q"]
    assert main(argv) != 0
    assert "--camera fov50: no experiment drives route 'C-1'" in capsys.readouterr().err
    argv = ["world", "export-drive", "C-1", str(tmp_path / "e"), "--camera", "fov90"]
    assert main([*argv, "--heading", "random", "-q"]) != 0
    assert "--heading rolls panoramas" in capsys.readouterr().err
    assert not (tmp_path / "d").exists() or not any((tmp_path / "d").iterdir())
