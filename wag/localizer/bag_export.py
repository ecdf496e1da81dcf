"""A folder drive written as a ROS 2 bag (``wag world export-drive ROUTE DIR --format mcap``,
:func:`drive_to_bag`): the synthetic test data of :mod:`wag.localizer.bag`.

What the bag holds (``storage`` ``"mcap"`` or ``"sqlite3"``; a rosbag2 folder, ``metadata.yaml``
and one storage file):

* ``/camera/image/compressed`` (``sensor_msgs/msg/CompressedImage``, frame ``camera``): each
  image at its stamp, ``t * period_s`` after :data:`START_S` (or the drive's own stamps); a PNG
  or JPEG file's own bytes (PNG is lossless, so the bag's images decode to the folder's pixels
  exactly); a rolled panorama (``heading_deg``) turned north-up first
  (:func:`wag.localizer.panorama.north_up`, whole columns) and written as PNG;
* ``/odom`` (``nav_msgs/msg/Odometry``, frame ``odom``, child ``base_link``) at ``rate`` times
  the image rate: the drive's odometry integrated into poses at the image stamps (east/north
  moves summed from ``(0, 0)``, the yaw the direction of travel; body-frame moves composed from
  the true first heading, else north), then sampled along the piecewise-linear path between
  them (``x, y`` linear in time, the yaw linear on the circle: :func:`interpolate_pose`; the
  first and last segments continued beyond the images, so the path has corners at the inner
  images only) at stamps ``period_s / rate`` apart, each moved by a seeded uniform jitter of up
  to ``jitter`` periods, a fraction ``drop`` of them left out (seeded; never the first or last
  two) and one recorded late (after the next one: out of order). The odometry starts half a
  period before the first image and ends half a period after the last, so no image is dropped.
  Its ``pose.covariance`` is cumulative, as wheel odometry's: the ``x`` and ``y`` variances both
  grow by ``(noise_frac |u_t|)^2`` over image step ``t`` (linearly in time, from the variance of
  the longest step), ``|u_t|`` the drive's odometry step and ``noise_frac`` the drive's
  ``odometry_noise_frac`` (default 0.02), so the noise the reader takes from it
  (:func:`wag.localizer.bag.covariance_sigma`) is the filter's configured ``noise_frac * |u_t|``
  up to the interpolation; the yaw variance grows by ``yaw_noise_deg^2`` (a camera drive's) a
  step. The twist is the segment's body-frame velocity;
* ``/ground_truth`` (``nav_msgs/msg/Odometry``, frame ``map``: metres of the tile database's
  east/north frame) at the image stamps exactly, when the drive has its truth: the true position
  and heading (the yaw ``radians(90 - heading)``; a panorama drive's: the direction of travel);
* ``/wag/drive`` (``std_msgs/msg/String``): the drive's ``drive.json`` as JSON, with the topics'
  names (``"topics"``), so ``wag localize BAG`` takes the prior, the settings and the topics
  from it as it does from a folder drive.

Each message's bag time is its stamp plus a latency (:data:`LATENCY_S`), and messages are written
in bag-time order. The bag is written to a temporary folder beside ``out`` and renamed at the end.
"""

from __future__ import annotations

import heapq
import io
import json
import math
import os
import shutil
import tempfile
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np

from wag.errors import UserError
from wag.localizer.bag import (
    META_TOPIC,
    ODOMETRY_TYPE,
    interpolate_pose,
    quaternion_of_yaw,
    typestore,
    wrap_angle,
)
from wag.localizer.drive import FORMAT, Drive
from wag.localizer.panorama import north_up, read_image

IMAGE_TOPIC = "/camera/image/compressed"
ODOM_TOPIC = "/odom"
TRUTH_TOPIC = "/ground_truth"
#: the first image's stamp, seconds since the epoch (a date in 2023, as a robot's clock gives)
START_S = 1_700_000_000
#: the delay from a message's stamp to its bag (receive) time, seconds
LATENCY_S = 0.02
STORAGES = ("mcap", "sqlite3")


def image_poses(drive: Drive) -> tuple[np.ndarray, np.ndarray]:
    """``((T, 2) positions, (T,) ROS yaws)`` of the drive's odometry integrated at its images
    (module doc)."""
    if drive.odometry_body is None:
        u = np.asarray(drive.odometry_xy, dtype=np.float64)
        xy = np.vstack([[0.0, 0.0], np.cumsum(u, axis=0)])
        yaw = np.empty(len(xy))
        yaw[1:] = np.arctan2(u[:, 1], u[:, 0])
        still = np.hypot(u[:, 0], u[:, 1]) == 0
        for k in np.flatnonzero(still):  # a step without motion keeps the heading
            yaw[k + 1] = yaw[k] if k > 0 else 0.0
        yaw[0] = yaw[1] if len(yaw) > 1 else 0.0
        return xy, yaw
    body = np.asarray(drive.odometry_body, dtype=np.float64)
    th = drive.true_heading_deg
    psi = math.radians(90.0 - float(th[0])) if th is not None else math.pi / 2
    xy, yaw = [np.zeros(2)], [wrap_angle(psi)]
    for f, left, dyaw in body:
        c, s = math.cos(psi), math.sin(psi)
        xy.append(xy[-1] + np.array([f * c - left * s, f * s + left * c]))
        psi -= math.radians(dyaw)
        yaw.append(float(wrap_angle(psi)))
    return np.array(xy), np.array(yaw, dtype=np.float64)


def odometry_stamps(
    image_s: np.ndarray, rate: int, jitter: float, drop: float, rng: np.random.Generator
) -> tuple[np.ndarray, int]:
    """``(the odometry's stamps, seconds, increasing; the place of the one recorded late)``
    (module doc)."""
    t0, t1 = float(image_s[0]), float(image_s[-1])
    period = (t1 - t0) / max(len(image_s) - 1, 1) / rate
    n = int(round((t1 - t0) / period)) + 2
    t = t0 - 0.5 * period + period * np.arange(n)
    t[1:-1] += rng.uniform(-jitter, jitter, n - 2) * period
    t[-1] = max(t[-1], t1 + 0.5 * period)
    keep = np.ones(n, dtype=bool)
    inner = np.arange(2, n - 2)
    if inner.size and drop > 0:
        k = max(1, int(round(drop * inner.size)))
        keep[rng.choice(inner, size=min(k, inner.size), replace=False)] = False
    t = t[keep]
    late = int(rng.integers(2, max(3, len(t) - 3)))
    return t, late


def drive_to_bag(
    drive: Drive,
    out: str | Path,
    rng: np.random.Generator,
    *,
    storage: str = "mcap",
    period_s: float = 1.0,
    rate: int = 10,
    jitter: float = 0.2,
    drop: float = 0.03,
    frame: Any = None,
) -> Path:
    """Write ``drive`` as a ROS 2 bag folder ``out`` (module doc); ``rng`` draws the odometry's
    jitter, drops and late message; ``frame`` (a :class:`wag.geo.LocalFrame`) converts a lat/lon
    truth (default: the drive's ``drive.json`` frame). Returns ``out``."""
    from rosbags.rosbag2 import StoragePlugin, Writer

    if storage not in STORAGES:
        raise UserError(f"--format {storage!r}: a bag's storage is mcap or sqlite3")
    out = Path(out)
    if out.exists() and (not out.is_dir() or any(out.iterdir())):
        raise UserError(f"{out} already exists; choose a new folder for the bag")
    ts = typestore()
    stamps_ns = _image_stamps_ns(drive, period_s)
    img_s = stamps_ns / 1e9
    xy, yaw = image_poses(drive)
    var = _cumulative_var(drive)
    yaw_var = np.radians(float(drive.meta.get("yaw_noise_deg", 0.0))) ** 2 * np.arange(
        1, len(xy) + 1
    )
    t_odo, late = odometry_stamps(img_s, rate, jitter, drop, rng)
    t_odo = np.rint(t_odo * 1e9).astype(np.int64) / 1e9  # the poses at the stamps as written
    truth = _truth(drive, frame)
    plugin = StoragePlugin.MCAP if storage == "mcap" else StoragePlugin.SQLITE3
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{out.name}.tmp-", dir=out.parent))
    bag = tmp / out.name
    try:
        with Writer(bag, version=9, storage_plugin=plugin) as w:
            conns = {
                IMAGE_TOPIC: w.add_connection(
                    IMAGE_TOPIC, "sensor_msgs/msg/CompressedImage", typestore=ts
                ),
                ODOM_TOPIC: w.add_connection(ODOM_TOPIC, ODOMETRY_TYPE, typestore=ts),
                META_TOPIC: w.add_connection(META_TOPIC, "std_msgs/msg/String", typestore=ts),
            }
            if truth is not None:
                conns[TRUTH_TOPIC] = w.add_connection(TRUTH_TOPIC, ODOMETRY_TYPE, typestore=ts)
            meta = _meta(drive, truth is not None)
            String = ts.types["std_msgs/msg/String"]
            w.write(
                conns[META_TOPIC],
                int(stamps_ns[0]),
                ts.serialize_cdr(String(data=json.dumps(meta)), "std_msgs/msg/String"),
            )
            streams = [
                _image_messages(drive, stamps_ns, ts),
                _odom_messages(t_odo, late, img_s, xy, yaw, var, yaw_var, ts),
            ]
            if truth is not None:
                streams.append(_truth_messages(stamps_ns, *truth, ts))
            for log_ns, topic, data in heapq.merge(*streams, key=lambda m: m[0]):
                w.write(conns[topic], log_ns, data)
        if out.exists():
            out.rmdir()
        os.replace(bag, out)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    return out


def _image_stamps_ns(drive: Drive, period_s: float) -> np.ndarray:
    if drive.stamps_ns is not None:
        return np.asarray(drive.stamps_ns, dtype=np.int64)
    steps = np.arange(len(drive), dtype=np.int64)
    return START_S * 1_000_000_000 + steps * int(round(period_s * 1e9))


def _cumulative_var(drive: Drive) -> np.ndarray:
    """``(T,)`` the odometry's cumulative per-axis position variance at the images, m^2 (from
    that of the longest step, so that it stays positive continued before the first image)."""
    noise = float(drive.meta.get("odometry_noise_frac", 0.02))
    grow = (noise * drive.step_m) ** 2
    return float(grow.max(initial=0.0)) + np.r_[0.0, np.cumsum(grow)]


def _truth(drive: Drive, frame: Any) -> tuple[np.ndarray, np.ndarray] | None:
    """``((T, 2) true positions, (T,) their ROS yaws)``, or ``None`` without the truth."""
    if frame is None and "frame" in drive.meta:
        from wag.geo import LocalFrame

        frame = LocalFrame(**drive.meta["frame"])
    if drive.truth_xy is None and (drive.truth_latlon is None or frame is None):
        return None
    xy = np.asarray(drive.truth(frame), dtype=np.float64)
    if drive.true_heading_deg is not None:
        yaw = np.radians(90.0 - np.asarray(drive.true_heading_deg, dtype=np.float64))
    else:
        d = np.diff(xy, axis=0)
        yaw = np.r_[0.0, np.arctan2(d[:, 1], d[:, 0])]
        yaw[0] = yaw[1] if len(yaw) > 1 else 0.0
    return xy, yaw


def _meta(drive: Drive, has_truth: bool) -> dict[str, Any]:
    version = 1 if drive.odometry_body is None and drive.camera is None else 2
    meta = {"format": FORMAT, "format_version": version, **drive.meta}
    meta.pop("bag", None)
    meta["topics"] = {
        "image": IMAGE_TOPIC,
        "odometry": ODOM_TOPIC,
        **({"truth": TRUTH_TOPIC} if has_truth else {}),
    }
    meta["panorama_heading"] = "north"
    return meta


def _header(ts: Any, stamp_ns: int, frame_id: str) -> Any:
    Header, Time = ts.types["std_msgs/msg/Header"], ts.types["builtin_interfaces/msg/Time"]
    sec, nsec = divmod(int(stamp_ns), 1_000_000_000)
    return Header(stamp=Time(sec=sec, nanosec=nsec), frame_id=frame_id)


def _image_messages(drive: Drive, stamps_ns: np.ndarray, ts: Any) -> Iterator:
    """``(bag time ns, topic, CDR)`` of each image (module doc), in order."""
    Msg = ts.types["sensor_msgs/msg/CompressedImage"]
    for t, src in enumerate(drive.images):
        data, fmt = _encoded(drive, t, src)
        msg = Msg(
            header=_header(ts, int(stamps_ns[t]), "camera"),
            format=fmt,
            data=np.frombuffer(data, dtype=np.uint8),
        )
        log = int(stamps_ns[t]) + int(LATENCY_S * 1e9)
        yield log, IMAGE_TOPIC, ts.serialize_cdr(msg, "sensor_msgs/msg/CompressedImage")


def _encoded(drive: Drive, t: int, src: Any) -> tuple[bytes, str]:
    """The image's PNG or JPEG bytes and format: a file's own, else encoded as PNG (a rolled
    panorama turned north-up first)."""
    from PIL import Image

    heading = None if drive.heading_deg is None else float(drive.heading_deg[t])
    if isinstance(src, (str, Path)) and heading is None:
        with Image.open(src) as im:
            kind = im.format
        if kind in ("PNG", "JPEG"):
            return Path(src).read_bytes(), kind.lower()
    image = north_up(read_image(src, drive.where(t)), heading)
    buf = io.BytesIO()
    Image.fromarray(np.ascontiguousarray(image)).save(buf, format="PNG")
    return buf.getvalue(), "png"


def _odometry_msg(
    ts: Any,
    stamp_ns: int,
    frame_id: str,
    xy: Any,
    yaw: float,
    var: float,
    yaw_var: float,
    twist: tuple[float, float, float],
) -> Any:
    t = ts.types
    q = quaternion_of_yaw(float(yaw))
    cov = np.zeros(36)
    cov[0] = cov[7] = var
    cov[35] = yaw_var
    pose = t["geometry_msgs/msg/Pose"](
        position=t["geometry_msgs/msg/Point"](x=float(xy[0]), y=float(xy[1]), z=0.0),
        orientation=t["geometry_msgs/msg/Quaternion"](x=q[0], y=q[1], z=q[2], w=q[3]),
    )
    vec = t["geometry_msgs/msg/Vector3"]
    tw = t["geometry_msgs/msg/Twist"](
        linear=vec(x=twist[0], y=twist[1], z=0.0), angular=vec(x=0.0, y=0.0, z=twist[2])
    )
    return t[ODOMETRY_TYPE](
        header=_header(ts, stamp_ns, frame_id),
        child_frame_id="base_link",
        pose=t["geometry_msgs/msg/PoseWithCovariance"](pose=pose, covariance=cov),
        twist=t["geometry_msgs/msg/TwistWithCovariance"](twist=tw, covariance=np.zeros(36)),
    )


def _odom_messages(
    t_odo: np.ndarray,
    late: int,
    img_s: np.ndarray,
    xy: np.ndarray,
    yaw: np.ndarray,
    var: np.ndarray,
    yaw_var: np.ndarray,
    ts: Any,
) -> Iterator:
    """``(bag time ns, topic, CDR)`` of the odometry (module doc), in bag-time order."""
    img_s, xy, yaw, var, yaw_var = _extended(img_s, xy, yaw, var, yaw_var)
    pos, ang = interpolate_pose(img_s, xy, yaw, t_odo)
    v, vy = np.interp(t_odo, img_s, var), np.interp(t_odo, img_s, yaw_var)
    seg = np.clip(np.searchsorted(img_s, t_odo, side="right") - 1, 0, len(img_s) - 2)
    dt = np.diff(img_s)
    step = np.diff(xy, axis=0)
    turn = wrap_angle(np.diff(yaw))
    out = []
    for k, t in enumerate(t_odo):
        i = seg[k]
        c, s = math.cos(ang[k]), math.sin(ang[k])
        vx, vyw = step[i] / dt[i]
        twist = (c * vx + s * vyw, -s * vx + c * vyw, float(turn[i] / dt[i]))
        stamp = int(round(t * 1e9))
        log = stamp + int(LATENCY_S * 1e9) // 10
        if k == late:  # recorded after the next one
            log = int(round(t_odo[k + 1] * 1e9)) + int(LATENCY_S * 1e9)
        msg = _odometry_msg(ts, stamp, "odom", pos[k], ang[k], v[k], vy[k], twist)
        out.append((log, ODOM_TOPIC, ts.serialize_cdr(msg, ODOMETRY_TYPE)))
    out.sort(key=lambda m: m[0])
    yield from out


def _extended(
    img_s: np.ndarray, xy: np.ndarray, yaw: np.ndarray, var: np.ndarray, yaw_var: np.ndarray
) -> tuple[np.ndarray, ...]:
    """The image poses with one more before the first and after the last, each its segment
    continued (the odometry before the first image moves as into the second: no corner at the
    ends)."""
    head, tail = img_s[0] - (img_s[1] - img_s[0]), img_s[-1] + (img_s[-1] - img_s[-2])

    def ext(a: np.ndarray) -> np.ndarray:
        a = np.asarray(a, dtype=np.float64)
        return np.concatenate([[2 * a[0] - a[1]], a, [2 * a[-1] - a[-2]]])

    y0 = yaw[0] - wrap_angle(yaw[1] - yaw[0])
    y1 = yaw[-1] + wrap_angle(yaw[-1] - yaw[-2])
    xy2 = np.stack([ext(xy[:, 0]), ext(xy[:, 1])], axis=1)
    return np.r_[head, img_s, tail], xy2, np.r_[y0, yaw, y1], ext(var), ext(yaw_var)


def _truth_messages(stamps_ns: np.ndarray, xy: np.ndarray, yaw: np.ndarray, ts: Any) -> Iterator:
    """``(bag time ns, topic, CDR)`` of the truth at each image stamp."""
    for t, stamp in enumerate(stamps_ns):
        msg = _odometry_msg(ts, int(stamp), "map", xy[t], float(yaw[t]), 0.0, 0.0, (0, 0, 0))
        yield int(stamp) + int(LATENCY_S * 1e9), TRUTH_TOPIC, ts.serialize_cdr(msg, ODOMETRY_TYPE)
