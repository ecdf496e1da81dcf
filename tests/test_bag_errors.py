"""ROS 2 bags read as drives (wag.localizer.bag), on small bags written here with rosbags: the
time sync against closed forms (a robot on a circle at constant speed), the counts of messages
out of order, duplicated, missing and outside the odometry, the covariance and gap rules, the
image encodings, and bad bags ending in one line that names the topic or the file.

No network is loaded: a bag's errors come before the tile database is (``--tiles`` need not
exist).
"""

from __future__ import annotations

import io
import math
import struct
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from wag.cli import main
from wag.errors import UserError
from wag.localizer.bag import (
    body_moves,
    interpolate_pose,
    missing_messages,
    order_stamps,
    quaternion_of_yaw,
    read_bag,
    step_gaps,
    typestore,
)
from wag.localizer.panorama import read_image

TS = typestore()
T = TS.types
ODOM, CIMG, IMG = (
    "nav_msgs/msg/Odometry",
    "sensor_msgs/msg/CompressedImage",
    "sensor_msgs/msg/Image",
)
S = 1_000_000_000  # nanoseconds a second
T0 = 1_700_000_000 * S


def header(ns: int, frame: str = "x"):
    sec, nsec = divmod(int(ns), S)
    return T["std_msgs/msg/Header"](
        stamp=T["builtin_interfaces/msg/Time"](sec=sec, nanosec=nsec), frame_id=frame
    )


def odom(ns: int, x: float, y: float, yaw: float, var: float = 0.0):
    q = quaternion_of_yaw(yaw)
    cov = np.zeros(36)
    cov[0] = cov[7] = var
    pose = T["geometry_msgs/msg/Pose"](
        position=T["geometry_msgs/msg/Point"](x=x, y=y, z=0.0),
        orientation=T["geometry_msgs/msg/Quaternion"](x=q[0], y=q[1], z=q[2], w=q[3]),
    )
    vec = T["geometry_msgs/msg/Vector3"](x=0.0, y=0.0, z=0.0)
    return T[ODOM](
        header=header(ns, "odom"),
        child_frame_id="base_link",
        pose=T["geometry_msgs/msg/PoseWithCovariance"](pose=pose, covariance=cov),
        twist=T["geometry_msgs/msg/TwistWithCovariance"](
            twist=T["geometry_msgs/msg/Twist"](linear=vec, angular=vec), covariance=np.zeros(36)
        ),
    )


def picture(t: int, hw=(6, 10)) -> np.ndarray:
    return np.random.default_rng(t).integers(0, 256, (*hw, 3), dtype=np.uint8)


def png(a: np.ndarray) -> bytes:
    buf = io.BytesIO()
    Image.fromarray(a).save(buf, format="PNG")
    return buf.getvalue()


def cimg(ns: int, data: bytes, fmt: str = "png"):
    return T[CIMG](header=header(ns), format=fmt, data=np.frombuffer(data, dtype=np.uint8))


def raw_img(ns: int, a: np.ndarray, enc: str, pad: int = 0):
    """``a`` (H, W, 3) RGB as a ``sensor_msgs/Image`` of ``enc``, each row padded by ``pad``."""
    ch = {"rgb8": a, "bgr8": a[..., ::-1], "mono8": a[..., :1]}.get(enc)
    if enc in ("rgba8", "bgra8"):
        rgb = a if enc == "rgba8" else a[..., ::-1]
        ch = np.concatenate([rgb, np.full((*a.shape[:2], 1), 255, np.uint8)], axis=2)
    h, w, c = ch.shape
    rows = np.zeros((h, w * c + pad), np.uint8)
    rows[:, : w * c] = ch.reshape(h, w * c)
    return T[IMG](
        header=header(ns),
        height=h,
        width=w,
        encoding=enc,
        is_bigendian=0,
        step=w * c + pad,
        data=rows.reshape(-1),
    )


def write_bag(path: Path, messages, storage: str = "mcap", empty=()) -> Path:
    """A rosbag2 folder of ``messages`` ``(topic, type, bag time ns, message)`` in that order,
    with the topics ``empty`` ``(topic, type)`` declared but without messages."""
    from rosbags.rosbag2 import StoragePlugin, Writer

    plugin = StoragePlugin.MCAP if storage == "mcap" else StoragePlugin.SQLITE3
    with Writer(path, version=9, storage_plugin=plugin) as w:
        conns = {}
        for topic, typ in [*((m[0], m[1]) for m in messages), *empty]:
            if topic not in conns:
                conns[topic] = w.add_connection(topic, typ, typestore=TS)
        for topic, typ, ns, msg in messages:
            w.write(conns[topic], int(ns), TS.serialize_cdr(msg, typ))
    return path


def circle_bag(path: Path, odom_ns, image_ns, r=50.0, w=0.2, var_rate=0.0, storage="mcap"):
    """A robot on a circle of radius ``r`` turning ``w`` rad/s counter-clockwise (speed ``r
    w``), its odometry at ``odom_ns`` and its images at ``image_ns`` (after ``T0``)."""
    msgs, images = [], sorted(image_ns)
    for ns in sorted({*odom_ns, *image_ns}):
        if ns in image_ns:
            msgs.append(("/cam", CIMG, T0 + ns, cimg(T0 + ns, png(picture(images.index(ns))))))
        if ns in odom_ns:
            th = w * ns / S
            m = odom(
                T0 + ns, r * math.cos(th), r * math.sin(th), th + math.pi / 2, var_rate * ns / S
            )
            msgs.append(("/odom", ODOM, T0 + ns, m))
    return write_bag(path, msgs, storage)


def _quiet(m: str) -> None:
    pass


# -- time sync against closed forms ------------------------------------------------------------


def test_body_moves_on_a_circle_are_its_chords_to_the_sagitta():
    """At odometry stamps the interpolation is exact, so the body-frame move between two images
    is the chord: forward ``R sin a``, left ``R (1 - cos a)``, heading ``-a`` clockwise (``a``
    the angle turned). Between stamps ``h`` apart, linear interpolation is off the arc by at
    most the sagitta ``R (1 - cos(w h / 2))`` (and the yaw, linear in time on a circle, is
    exact), so each move is within twice that."""
    r, w = 50.0, 0.2
    rng = np.random.default_rng(5)
    t_odo = np.sort(np.r_[0.0, rng.uniform(0.0, 10.0, 80), 10.0])
    t_img = np.arange(0.5, 10.0, 1.0)
    xy = np.stack([r * np.cos(w * t_odo), r * np.sin(w * t_odo)], axis=1)
    yaw = w * t_odo + math.pi / 2
    a = w * np.diff(t_img)
    exact = np.stack([r * np.sin(a), r * (1 - np.cos(a)), -np.degrees(a)], axis=1)
    pos, ang = interpolate_pose(t_odo, xy, yaw, t_img)
    got = body_moves(pos, ang)
    h = np.diff(t_odo).max()
    sag = r * (1 - math.cos(w * h / 2))
    assert sag > 1e-3  # the bound is not vacuous
    np.testing.assert_array_less(np.abs(got[:, :2] - exact[:, :2]), 2 * sag + 1e-9)
    np.testing.assert_allclose(got[:, 2], exact[:, 2], atol=1e-9)
    # images at odometry stamps: exact
    pos, ang = interpolate_pose(t_odo, xy, yaw, t_odo[[3, 20, 50]])
    a = w * np.diff(t_odo[[3, 20, 50]])
    want = np.stack([r * np.sin(a), r * (1 - np.cos(a)), -np.degrees(a)], axis=1)
    np.testing.assert_allclose(body_moves(pos, ang), want, atol=1e-9)


@pytest.mark.parametrize("storage", ["mcap", "sqlite3"])
def test_a_circle_bag_reads_as_its_chords_and_its_east_north_moves(tmp_path, storage):
    odo = [k * S // 10 for k in range(0, 101)]  # 10 Hz, images on odometry stamps: exact
    img = [k * S for k in range(1, 10)]
    bag = circle_bag(tmp_path / "c", odo, img, storage=storage)
    body = read_bag(bag, body=True, warn=_quiet, say=_quiet)
    a = 0.2
    want = [50 * math.sin(a), 50 * (1 - math.cos(a)), -math.degrees(a)]
    np.testing.assert_allclose(body.odometry_body, np.tile(want, (8, 1)), atol=1e-9)
    assert body.odometry_xy is None and body.odometry_sigma_m is None
    np.testing.assert_array_equal(body.stamps_ns, [T0 + n for n in img])
    enu = read_bag(bag, warn=_quiet, say=_quiet)
    th = 0.2 * np.arange(1, 10)
    np.testing.assert_allclose(enu.odometry_xy, np.diff(50 * np.c_[np.cos(th), np.sin(th)], axis=0))
    for t in range(9):
        np.testing.assert_array_equal(read_image(enu.images[t]), picture(t))


def test_order_stamps_counts_late_and_duplicate_messages():
    s = [0, 10, 20, 15, 30, 30, 40, 35, 50, 50, 50]
    kept, late, dup = order_stamps(s)
    assert late == 2 and dup == 3  # 15 after 20, 35 after 40; 30 once and 50 twice again
    assert [s[i] for i in kept] == [0, 10, 15, 20, 30, 35, 40, 50]
    assert list(kept[[4, 7]]) == [4, 8]  # of equal stamps the first recorded
    t = np.r_[np.arange(0, 10) * 0.1, np.arange(14, 20) * 0.1, np.arange(21, 30) * 0.1]
    assert missing_messages(t) == (5, pytest.approx(0.1))  # 0.9..1.4 lacks 4, 1.9..2.1 one


def test_disorder_in_a_bag_is_one_warning_line_each_kind(tmp_path):
    odo = [k * S // 10 for k in range(0, 51)]
    img = [k * S for k in range(1, 5)]
    msgs = []
    for ns in odo:
        msgs.append(("/odom", ODOM, T0 + ns, odom(T0 + ns, ns / S, 0.0, 0.0)))
    late = msgs.pop(10)  # recorded after the next one: out of order
    msgs.insert(11, (*late[:2], msgs[10][2] + 1, late[3]))
    msgs.insert(20, msgs[20])  # a duplicate
    del msgs[30:33]  # three missing
    for k, ns in enumerate(img):
        msgs.append(("/cam", CIMG, T0 + ns + 5, cimg(T0 + ns, png(picture(k)))))
    after = T0 + 54 * S // 10  # after the odometry (not so late as to count as missing images)
    msgs.append(("/cam", CIMG, after, cimg(after, png(picture(9)))))
    warns: list[str] = []
    drive = read_bag(write_bag(tmp_path / "b", msgs), warn=warns.append, say=_quiet)
    assert warns == [
        "/odom: 1 messages recorded out of order (sorted by their stamps)",
        "/odom: 1 messages with a duplicate stamp (the first of each kept)",
        "/odom: about 3 messages missing (intervals over 1.5 x the median 0.100 s)",
        "/cam: 1 images outside the odometry's 1700000000.000..1700000005.000 s dropped "
        "(0 before, 1 after)",
    ]
    assert len(drive) == 4 and drive.meta["bag"]["warnings"] == warns
    np.testing.assert_allclose(drive.odometry_xy, np.tile([1.0, 0.0], (3, 1)), atol=1e-6)


def test_a_gap_widens_the_steps_of_an_image_inside_it_by_gap_over_max_gap(tmp_path):
    """Odometry at 10 Hz but none from 2.5 s to 5 s, the image at 3 s inside that gap; the
    variance grows 0.04 m^2 a second. The two steps of that image are widened 2.5 times; the
    step 1 s to 2 s is not, and no step would be for a gap between images (the odometry counts
    the motion across it)."""
    odo = [k * S // 10 for k in range(0, 81) if not 25 < k < 50]
    img = [S, 2 * S, 3 * S, 6 * S, 7 * S]
    bag = circle_bag(tmp_path / "g", odo, img, var_rate=0.04)
    warns: list[str] = []
    drive = read_bag(bag, warn=warns.append, say=_quiet, max_gap_s=1.0)
    gaps = step_gaps(np.array(odo) / S, np.array(img) / S)
    np.testing.assert_allclose(gaps, [0.0, 2.5, 2.5, 0.0], atol=1e-9)
    want = np.sqrt(0.04 * np.diff(np.array(img) / S)) * [1.0, 2.5, 2.5, 1.0]
    np.testing.assert_allclose(drive.odometry_sigma_m, want)
    assert any("2 image steps span an odometry gap" in w and "longest 2.50 s" in w for w in warns)
    # without a covariance the configured noise is widened instead
    no_cov = read_bag(circle_bag(tmp_path / "h", odo, img), warn=_quiet, say=_quiet)
    assert no_cov.odometry_sigma_m is None
    np.testing.assert_allclose(no_cov.odometry_sigma_scale, [1.0, 2.5, 2.5, 1.0])
    assert no_cov.step_sigma(1, lambda u: 0.02 * math.hypot(*u[:2])) == pytest.approx(
        2.5 * 0.02 * np.hypot(*no_cov.odometry_xy[1])
    )
    assert no_cov.step_sigma(0, lambda u: 1.0) is None  # the configured noise, unchanged
    between = [S, 2 * S, 6 * S, 7 * S]  # the gap between two images
    assert (
        read_bag(
            circle_bag(tmp_path / "i", odo, between), warn=_quiet, say=_quiet
        ).odometry_sigma_scale
        is None
    )


def test_covariance_gives_the_noise_only_when_it_grows(tmp_path):
    """A variance growing at 0.09 m^2/s is ``sqrt(0.09 dt)`` per step; a constant one is no
    model of the drift: the configured noise, with a warning."""
    odo = [k * S // 10 for k in range(0, 51)]
    img = [S, 2 * S, 4 * S]
    drive = read_bag(circle_bag(tmp_path / "a", odo, img, var_rate=0.09), warn=_quiet, say=_quiet)
    np.testing.assert_allclose(drive.odometry_sigma_m, [0.3, 0.3 * math.sqrt(2)])
    msgs = [("/odom", ODOM, T0 + n, odom(T0 + n, n / S, 0.0, 0.0, 0.5)) for n in odo]
    msgs += [("/cam", CIMG, T0 + n, cimg(T0 + n, png(picture(0)))) for n in img]
    warns: list[str] = []
    flat = read_bag(write_bag(tmp_path / "b", msgs), warn=warns.append, say=_quiet)
    assert flat.odometry_sigma_m is None and "does not grow" in warns[0]


@pytest.mark.parametrize("enc", ["rgb8", "bgr8", "mono8", "rgba8", "bgra8"])
def test_raw_images_of_each_encoding_read_as_rgb(tmp_path, enc):
    odo = [k * S // 10 for k in range(0, 31)]
    msgs = [("/odom", ODOM, T0 + n, odom(T0 + n, n / S, 0.0, 0.0)) for n in odo]
    pics = [picture(t, (5, 7)) for t in range(3)]
    msgs += [("/img", IMG, T0 + t * S, raw_img(T0 + t * S, pics[t], enc, pad=3)) for t in range(3)]
    warns: list[str] = []
    drive = read_bag(write_bag(tmp_path / enc, msgs), warn=warns.append, say=_quiet)
    for t in range(3):
        want = np.repeat(pics[t][..., :1], 3, axis=2) if enc == "mono8" else pics[t]
        np.testing.assert_array_equal(read_image(drive.images[t]), want)
    assert any("mono8" in w for w in warns) == (enc == "mono8")


def test_images_recorded_out_of_order_read_back_in_stamp_order(tmp_path):
    """Images whose bag times disagree with their stamps: the lazy reader serves each by stamp,
    keeps only what a later image still needs, and goes back when asked to."""
    odo = [k * S // 10 for k in range(0, 81)]
    msgs = [("/odom", ODOM, T0 + n, odom(T0 + n, n / S, 0.0, 0.0)) for n in odo]
    log = [1, 3, 2, 4, 7, 5, 6]  # the image stamped k s was recorded at log[k - 1] s
    for k, at in enumerate(log, start=1):
        msgs.append(("/cam", CIMG, T0 + at * S + 1, cimg(T0 + k * S, png(picture(k)))))
    msgs.sort(key=lambda m: m[2])
    warns: list[str] = []
    drive = read_bag(write_bag(tmp_path / "o", msgs), warn=warns.append, say=_quiet)
    assert "/cam: 2 messages recorded out of order (sorted by their stamps)" in warns
    stream = drive.images[0].stream
    for t in range(7):
        np.testing.assert_array_equal(read_image(drive.images[t]), picture(t + 1))
        assert len(stream.cache) <= 2
    assert not stream.cache
    np.testing.assert_array_equal(read_image(drive.images[1]), picture(2))  # backwards


def test_panorama_heading_from_the_odometry_and_its_mount(tmp_path):
    odo = [k * S // 10 for k in range(0, 31)]
    img = [S, 2 * S]
    bag = circle_bag(tmp_path / "p", odo, img)
    drive = read_bag(bag, pano_heading="odom:90", warn=_quiet, say=_quiet)
    yaw = 0.2 * np.array([1.0, 2.0]) + math.pi / 2
    np.testing.assert_allclose(drive.heading_deg, np.mod(90 - np.degrees(yaw) + 90, 360))
    assert read_bag(bag, warn=_quiet, say=_quiet).heading_deg is None
    with pytest.raises(UserError, match="--pano-heading 'east'"):
        read_bag(bag, pano_heading="east", warn=_quiet, say=_quiet)


def test_zero_header_stamps_fall_back_to_the_bag_time(tmp_path):
    odo = [k * S // 10 for k in range(0, 31)]
    msgs = [("/odom", ODOM, T0 + n, odom(T0 + n, n / S, 0.0, 0.0)) for n in odo]
    msgs += [("/cam", CIMG, T0 + t * S, cimg(0, png(picture(t)))) for t in (1, 2)]
    warns: list[str] = []
    drive = read_bag(write_bag(tmp_path / "z", msgs), warn=warns.append, say=_quiet)
    assert "/cam: 2 messages with a zero header stamp; their bag time used" in warns
    np.testing.assert_array_equal(drive.stamps_ns, [T0 + S, T0 + 2 * S])


def test_list_prints_topics_types_counts_and_rates(tmp_path, capsys):
    odo = [k * S // 20 for k in range(0, 101)]  # 20 Hz for 5 s
    bag = circle_bag(tmp_path / "l", odo, [k * S for k in range(0, 6)])
    assert main(["localize", "--list", str(bag)]) == 0
    out = capsys.readouterr().out
    assert f"{bag}: 2 topics, 107 messages over 5.0 s" in out
    assert "/cam" in out and "sensor_msgs/msg/CompressedImage" in out and "1.00 Hz" in out
    assert "/odom" in out and "nav_msgs/msg/Odometry" in out and "20.00 Hz" in out
    assert main(["localize", "--list", str(bag / "l.mcap")]) == 0  # the bare file too


# -- bad bags: one line naming the topic or the file -------------------------------------------


def _good(tmp_path: Path, name: str = "good", **kw) -> Path:
    odo = [k * S // 10 for k in range(0, 41)]
    return circle_bag(tmp_path / name, odo, [k * S for k in range(1, 4)], **kw)


def _first_message_length(raw: bytes) -> int:
    """The offset of the length of the first message record inside the first chunk of an
    uncompressed MCAP (records: opcode u8, length u64)."""
    pos = 8
    while raw[pos] != 0x06:
        pos += 9 + struct.unpack_from("<Q", raw, pos + 1)[0]
    body = pos + 9
    q = body + 28 + 4 + struct.unpack_from("<I", raw, body + 28)[0] + 8
    while raw[q] != 0x05:
        q += 9 + struct.unpack_from("<Q", raw, q + 1)[0]
    return q + 1


def _case(tmp_path: Path, how: str) -> tuple[list[str], str]:
    """``(wag localize's arguments, what its error must say)`` of a bad bag."""
    good = _good(tmp_path)
    if how == "missing-topic":
        return [
            str(good),
            "--image-topic",
            "/nope",
        ], f"bag {good}: no topic '/nope' (--image-topic)"
    if how == "wrong-type":
        return [str(good), "--odom-topic", "/cam"], (
            "topic /cam is sensor_msgs/msg/CompressedImage, but --odom-topic needs "
            "nav_msgs/msg/Odometry"
        )
    if how == "no-odometry-messages":
        msgs = [("/cam", CIMG, T0 + S, cimg(T0 + S, png(picture(0))))]
        bag = write_bag(tmp_path / "n", msgs, empty=[("/odom", ODOM)])
        return [str(bag)], f"bag {bag}: topic /odom has no messages"
    if how == "no-odometry-topic":
        bag = write_bag(tmp_path / "n", [("/cam", CIMG, T0 + S, cimg(T0 + S, png(picture(0))))])
        return [str(bag)], f"bag {bag}: no odometry topic (nav_msgs/msg/Odometry)"
    if how == "two-image-topics":
        m = [
            ("/a", CIMG, T0, cimg(T0, png(picture(0)))),
            ("/b", CIMG, T0, cimg(T0, png(picture(1)))),
        ]
        bag = write_bag(tmp_path / "t", m)
        return [str(bag)], "2 image topics (/a, /b); choose one with --image-topic"
    if how == "truncated":
        f = good / "good.mcap"
        f.write_bytes(f.read_bytes()[: f.stat().st_size // 2])
        return [str(f)], f"bag {f} cannot be read (File end magic is invalid.)"
    if how == "corrupt-chunk":
        f = good / "good.mcap"
        raw = bytearray(f.read_bytes())
        at = _first_message_length(raw)
        raw[at : at + 8] = struct.pack("<Q", 2**40)
        f.write_bytes(bytes(raw))
        return [str(good)], f"bag {good} cannot be read (Truncated record"
    if how == "not-a-bag":
        f = tmp_path / "notes.txt"
        f.write_text("not a bag\n")
        return [str(f)], f"{f}: not a ROS 2 bag"
    if how == "missing-file":
        return [
            str(tmp_path / "gone.mcap")
        ], f"bag {tmp_path / 'gone.mcap'}: no such file or folder"
    if how == "junk-mcap":
        f = tmp_path / "junk.mcap"
        f.write_bytes(b"hello" * 20)
        return [str(f)], f"bag {f} cannot be read (File magic is invalid.)"
    if how == "depth-images":
        odo = [("/odom", ODOM, T0 + n, odom(T0 + n, 0.0, 0.0, 0.0)) for n in (0, S, 2 * S)]
        m = [*odo, ("/cam", CIMG, T0 + S, cimg(T0 + S, b"\0" * 16, "16UC1; compressedDepth"))]
        bag = write_bag(tmp_path / "d", m)
        return [str(bag)], "/cam message 0: CompressedImage format '16UC1; compressedDepth'"
    if how == "images-outside":
        odo = [("/odom", ODOM, T0 + n, odom(T0 + n, 0.0, 0.0, 0.0)) for n in (5 * S, 6 * S)]
        m = [*odo, *(("/cam", CIMG, T0 + k * S, cimg(T0 + k * S, png(picture(0)))) for k in (1, 2))]
        bag = write_bag(tmp_path / "o", m)
        return [str(bag)], f"bag {bag}: 0 images of /cam lie within the odometry's stamps (/odom"
    raise AssertionError(how)


@pytest.mark.parametrize(
    "how",
    [
        "missing-topic",
        "wrong-type",
        "no-odometry-messages",
        "no-odometry-topic",
        "two-image-topics",
        "truncated",
        "corrupt-chunk",
        "not-a-bag",
        "missing-file",
        "junk-mcap",
        "depth-images",
        "images-outside",
    ],
)
def test_bad_bags_end_in_one_line_naming_the_topic_or_file(tmp_path, capsys, how):
    argv, expected = _case(tmp_path, how)
    out = tmp_path / "out"
    code = main(["localize", *argv, "--tiles", str(tmp_path / "no.npz"), "--out", str(out), "-q"])
    err = capsys.readouterr().err
    assert code == 2 and "Traceback" not in err, err
    last = err.strip().splitlines()[-1]
    assert last.startswith("wag localize: ") and expected in last, err
    assert not out.exists()  # nothing written


def test_list_and_bag_options_are_refused_where_they_do_not_apply(tmp_path, capsys):
    folder = tmp_path / "d"
    folder.mkdir()
    (folder / "drive.csv").write_text("image,dx_m,dy_m\n")
    cases = [
        (["localize", "--list", str(folder)], "--list " + str(folder)),
        (["localize", str(folder), "--tiles", "t.npz", "--image-topic", "/x"], "--image-topic is"),
        (["localize", str(folder), "--tiles", "t.npz", "--realtime"], "--realtime without a speed"),
        (["localize", str(_good(tmp_path))], "--tiles TILES.npz is required"),
        (
            ["localize", str(_good(tmp_path, "r")), "--tiles", "t", "--realtime", "fast"],
            "--realtime",
        ),
        (
            ["localize", str(_good(tmp_path, "m")), "--tiles", "t", "--max-gap-s", "0"],
            "--max-gap-s",
        ),
    ]
    for argv, expected in cases:
        assert main(argv) == 2, argv
        err = capsys.readouterr().err
        assert expected in err and len(err.strip().splitlines()) == 1, err
