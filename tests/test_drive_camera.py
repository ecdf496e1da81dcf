"""Recorded drives of a limited-field-of-view camera (wag.localizer.drive): body-frame odometry,
true headings and the camera in drive.json, written and read back exactly; panorama drives keep
their version-1 files byte for byte; bad camera drives are refused with the line at fault."""

from __future__ import annotations

import json

import numpy as np
import pytest

from wag.errors import UserError
from wag.localizer.drive import read_drive, write_drive
from wag.world import Camera, body_odometry


def _images(n, hw=(4, 6)):
    rng = np.random.default_rng(0)
    return [rng.integers(0, 256, (*hw, 3), dtype=np.uint8) for _ in range(n)]


def _route(n=5):
    xy = np.cumsum(np.r_[[[100.0, 200.0]], np.full((n - 1, 2), [3.0, 4.0])], axis=0)
    heading = np.array([36.869897645844, 40.0, 350.0, 10.0, 180.0])[:n]
    return xy, heading


def test_a_panorama_drive_is_still_format_1_byte_for_byte(tmp_path):
    xy, _ = _route(3)
    odo = np.diff(xy, axis=0)
    write_drive(tmp_path / "d", _images(3), odo, None, xy, None, {"experiment": "singapore"})
    csv = (tmp_path / "d" / "drive.csv").read_text()
    assert csv == (
        "image,dx_m,dy_m,true_x_m,true_y_m\n"
        "000000.png,,,100.0,200.0\n"
        "000001.png,3.0,4.0,103.0,204.0\n"
        "000002.png,3.0,4.0,106.0,208.0\n"
    )
    meta = json.loads((tmp_path / "d" / "drive.json").read_text())
    assert meta == {"format": "wag-drive", "format_version": 1, "experiment": "singapore"}
    drive = read_drive(tmp_path / "d")
    assert drive.odometry_body is None and drive.camera is None and drive.true_heading_deg is None
    assert np.array_equal(drive.step_m, [5.0, 5.0])


def test_a_camera_drive_round_trips(tmp_path):
    xy, heading = _route()
    odo = body_odometry(xy, heading, 0.02, 1.0, np.random.default_rng(4))
    cam = Camera("pinhole", 90.0, (4, 6), mount_yaw_deg=-15.0)
    write_drive(
        tmp_path / "c",
        _images(5),
        None,
        truth_xy=xy,
        meta={"experiment": "singapore", "seed": 3},
        odometry_body=odo,
        true_heading_deg=heading,
        camera=cam,
    )
    header = (tmp_path / "c" / "drive.csv").read_text().splitlines()[0]
    assert header == "image,forward_m,left_m,dyaw_deg,true_x_m,true_y_m,true_heading_deg"
    meta = json.loads((tmp_path / "c" / "drive.json").read_text())
    assert meta["format_version"] == 2 and meta["camera"]["name"] == "fov90"
    drive = read_drive(tmp_path / "c")
    assert drive.odometry_xy is None
    assert np.array_equal(drive.odometry_body, odo) and np.array_equal(
        drive.true_heading_deg, heading
    )
    assert drive.camera == cam and np.array_equal(drive.truth_xy, xy)
    assert np.allclose(drive.step_m, np.hypot(odo[:, 0], odo[:, 1]))
    cut = drive.truncated(3)
    assert cut.odometry_body.shape == (2, 3) and cut.true_heading_deg.shape == (3,)
    assert np.array_equal(cut.odometry_body, odo[:2]) and cut.camera == cam


def _camera_drive(folder, rows, header="image,forward_m,left_m,dyaw_deg", meta=None):
    folder.mkdir()
    for k, img in enumerate(_images(len(rows))):
        from PIL import Image

        Image.fromarray(img).save(folder / f"{k}.png")
    lines = [header] + [f"{k}.png,{r}" for k, r in enumerate(rows)]
    (folder / "drive.csv").write_text("\n".join(lines) + "\n")
    if meta is not None:
        (folder / "drive.json").write_text(json.dumps(meta))
    return folder


@pytest.mark.parametrize(
    "header,rows,meta,match",
    [
        ("image,forward_m,left_m", [",", "1,2"], None, "forward_m without dyaw_deg"),
        (
            "image,forward_m,left_m,dyaw_deg,heading_deg",
            [",,,0", "1,0,0,0"],
            None,
            "true_heading_deg",
        ),  # noqa: E501
        (
            "image,dx_m,dy_m,forward_m,left_m,dyaw_deg",
            [",,,,", "1,0,1,0,0"],
            None,
            "one of the three",
        ),  # noqa: E501
        ("image,forward_m,left_m,dyaw_deg", [",,", "1,0,270"], None, "dyaw_deg=270"),
        ("image,forward_m,left_m,dyaw_deg", [",,", "1500,0,0"], None, "max-step-m"),
        ("image,forward_m,left_m,dyaw_deg", [",,", "1,x,0"], None, "left_m='x'"),
        (
            "image,forward_m,left_m,dyaw_deg",
            [",,", "1,0,0"],
            {
                "format": "wag-drive",
                "format_version": 2,
                "camera": {"kind": "pinhole", "fov_deg": 200, "size": [4, 6]},
            },  # noqa: E501
            "fov_deg must be in",
        ),
        (
            "image,forward_m,left_m,dyaw_deg",
            [",,", "1,0,0"],
            {
                "format": "wag-drive",
                "format_version": 2,
                "camera": {"kind": "pinhole", "size": [4, 6]},
            },  # noqa: E501
            "no 'fov_deg'",
        ),
        (
            "image,forward_m,left_m,dyaw_deg",
            [",,", "1,0,0"],
            {"format": "wag-drive", "format_version": 3},
            "newer than this wag",
        ),
    ],
)
def test_bad_camera_drives_are_refused(tmp_path, header, rows, meta, match):
    folder = _camera_drive(tmp_path / "bad", rows, header, meta)
    with pytest.raises(UserError, match=match):
        read_drive(folder)


def test_write_drive_takes_one_odometry(tmp_path):
    with pytest.raises(ValueError, match="give one odometry"):
        write_drive(tmp_path / "x", _images(2), np.zeros((1, 2)), odometry_body=np.zeros((1, 3)))
    with pytest.raises(ValueError, match="give one odometry"):
        write_drive(tmp_path / "y", _images(2), None)
