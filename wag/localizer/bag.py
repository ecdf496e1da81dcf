"""ROS 2 bags as recorded drives: ``wag localize BAG`` and ``wag localize --list BAG``.

A bag is a rosbag2 folder (``metadata.yaml`` and its ``.mcap`` or ``.db3`` files) or a bare
``.mcap`` or ``.db3`` file, in either storage format, read with the ``rosbags`` library (pure
Python, no ROS install). Message types come from the bag's own definitions, else ROS 2 Humble's.
:func:`read_bag` (or :func:`load_bag`, then :meth:`BagRecording.drive` once the localiser's
kind is known) gives the same :class:`~wag.localizer.drive.Drive` a folder drive reads as, so
:func:`wag.localizer.run.run_drive` and everything after it is unchanged.

Topics:

* the images (``--image-topic``): ``sensor_msgs/msg/CompressedImage`` (JPEG or PNG) or
  ``sensor_msgs/msg/Image`` (encodings ``rgb8``, ``bgr8``, ``mono8``, ``rgba8``, ``bgra8``;
  ``mono8`` is repeated to three channels, with a warning: the networks saw colour), 360-degree
  equirectangular panoramas or a limited-field-of-view camera's frames. They become lazy images
  (:class:`BagImage`): each message is read from the bag again when it is stepped, so a long bag
  is never held in memory;
* the odometry (``--odom-topic``): ``nav_msgs/msg/Odometry``, its ``pose.pose`` position ``x,
  y`` and the yaw of its orientation;
* the truth (``--truth-topic``, optional): ``nav_msgs/msg/Odometry`` whose position is in
  metres of the tile database's east/north frame (frame ``map``), for the error metrics, and
  whose yaw gives a camera drive's true heading;
* ``/wag/drive`` (optional, ``std_msgs/msg/String``): the JSON of a folder drive's
  ``drive.json`` (:mod:`wag.localizer.drive`), which ``wag world export-drive --format mcap``
  writes, and the topics it used (``"topics": {"image": ..., "odometry": ..., "truth": ...}``).

Topic defaults: those ``/wag/drive`` names; else the bag's only image topic and its only
odometry topic (other than the truth's, and other than one named ``/ground_truth``; a line says
which were taken); several candidates, or none, is a
:class:`~wag.errors.UserError` listing the bag's topics.

Stamps. Each message's time is its ``header.stamp`` (the bag's receive time where a header
stamp is zero, with a warning). A topic's messages are sorted by stamp; messages recorded out of
order and duplicate stamps (the first kept) are counted and reported, one warning line each kind,
and so are missing messages (intervals longer than 1.5 times the topic's median interval, about
``round(dt / median) - 1`` missing in each). Nothing of that stops the drive.

Time sync (:func:`interpolate_pose`). The odometry pose is interpolated at each image's stamp:
``x, y`` linearly between the two odometry samples around it, the yaw linearly on the circle
(the shorter way round). Images before the first or after the last odometry sample are dropped,
with a counted warning. The filter gets the relative motion between consecutive images:

* for a panorama localiser, the east/north displacement ``(x_t - x_(t-1), y_t - y_(t-1))``
  (:func:`map_moves`): the odometry frame must be ENU-aligned, ``x`` east and ``y`` north (REP
  103 and REP 105's ``odom`` frame with its axes set east and north, as a robot whose odometry
  is fused with a compass or GNSS heading publishes it);
* for a camera (pose network) localiser, the body-frame move in the frame of the earlier pose
  (:func:`body_moves`): ``forward = dx cos(yaw) + dy sin(yaw)``, ``left = -dx sin(yaw) + dy
  cos(yaw)`` (REP 103: ``x`` forward, ``y`` left), and the heading change in wag's convention:
  wag's headings are degrees *clockwise* from north, ROS's yaw is counter-clockwise from ``x``
  (east), so ``dyaw_deg = -degrees(wrap(yaw_t - yaw_(t-1)))``. Any odometry frame will do.

A panorama's column 0 faces north unless ``pano_heading="odom[:DEG]"`` (``--pano-heading``): its
azimuth is then the robot's heading ``90 - degrees(yaw)`` (clockwise from north; the odometry
frame ENU-aligned) plus ``DEG`` (the camera's mounting, e.g. 180 for a 360-degree camera whose
image centre faces forward).

Motion noise (:attr:`Drive.odometry_sigma_m`, given to the filter through
:meth:`Localizer.step(odometry_sigma_m=...) <wag.localizer.Localizer.step>`):

* Covariance. Where the odometry's ``pose.covariance`` has non-zero ``x``/``y`` variances and they
  grow along the bag (cumulative pose covariance, as wheel odometry publishes it), a step's
  per-axis noise is ``sigma = sqrt(V(t) - V(t-1))``, ``V`` the mean of the ``x`` and ``y``
  variances interpolated (linearly) at the two image stamps: the variance the odometry added
  between the images (:func:`covariance_sigma`). Otherwise (zero, or not growing: a constant
  covariance is no model of the drift) the step's sigma is NaN, the localiser's configured
  ``noise_frac * |odometry|``, with a warning for a covariance that is not growing.
* Gaps. A step one of whose images lies in an odometry interval longer than ``max_gap_s``
  (``--max-gap-s``, default :data:`MAX_GAP_S`; :func:`step_gaps`) is reported (one warning: the
  count and the longest) and its sigma (the covariance's, or the configured one) is multiplied
  by ``gap / max_gap_s`` (:attr:`Drive.odometry_sigma_scale` for the configured one). The
  odometry counts the motion whether or not its messages reach the bag, so a gap *between* two
  images costs nothing; but an image stamped inside a gap gets its pose by linear
  interpolation across it, which cuts whatever corner the robot drove there (on a turn of
  radius ``R`` at speed ``v``, up to about the sagitta ``R (1 - cos(v gap / 2 R))``), an error
  that grows with the gap. The factor is 1 at the threshold, so the noise does not jump there.
"""

from __future__ import annotations

import json
import math
import sys
import warnings
import weakref
from collections.abc import Callable, Iterator
from contextlib import contextmanager, suppress
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from wag.errors import UserError
from wag.localizer.drive import MAX_STEP_M, Drive, check_meta, long_step
from wag.localizer.panorama import probe_image

IMAGE_TYPES = ("sensor_msgs/msg/CompressedImage", "sensor_msgs/msg/Image")
ODOMETRY_TYPE = "nav_msgs/msg/Odometry"
META_TOPIC = "/wag/drive"
META_TYPE = "std_msgs/msg/String"
#: ``sensor_msgs/Image`` encodings read: channels, and the order that makes them RGB
RAW_ENCODINGS: dict[str, tuple[int, tuple[int, ...]]] = {
    "rgb8": (3, (0, 1, 2)),
    "bgr8": (3, (2, 1, 0)),
    "mono8": (1, (0, 0, 0)),
    "rgba8": (4, (0, 1, 2)),
    "bgra8": (4, (2, 1, 0)),
}
#: The longest odometry interval, seconds, an image step may span without widening its noise.
MAX_GAP_S = 1.0
#: An interval longer than this many median intervals counts as missing messages.
MISSING_FACTOR = 1.5
BAG_SUFFIXES = (".mcap", ".db3")


class BagWarning(UserWarning):
    """A problem of a bag that does not stop the drive (module doc)."""


def _default_warn(message: str) -> None:
    warnings.warn(message, BagWarning, stacklevel=3)


def typestore() -> Any:
    """ROS 2 Humble's message types (for bags that carry no definitions, and for writing)."""
    from rosbags.typesys import Stores, get_typestore

    return get_typestore(Stores.ROS2_HUMBLE)


def is_bag(path: str | Path) -> bool:
    """Whether ``path`` looks like a ROS 2 bag: a ``.mcap``/``.db3`` file, or a folder with a
    ``metadata.yaml`` (and no ``drive.csv``)."""
    p = Path(path)
    if p.is_file():
        return p.suffix.lower() in BAG_SUFFIXES
    return p.is_dir() and (p / "metadata.yaml").is_file() and not (p / "drive.csv").exists()


def _unreadable(path: Path, exc: BaseException) -> str:
    why = " ".join(str(exc).split()) or type(exc).__name__
    return (
        f"bag {path} cannot be read ({why[:200]}); it is damaged or cut short: record it again, "
        "or try `mcap recover` on an .mcap file"
    )


@contextmanager
def open_bag(path: str | Path) -> Iterator[Any]:
    """The opened ``rosbags.highlevel.AnyReader`` of the bag at ``path``; a missing path, a file
    that is no bag, or a bag that cannot be opened is a :class:`UserError` naming it."""
    from rosbags.highlevel import AnyReader

    path = Path(path)
    if not path.exists():
        raise UserError(f"bag {path}: no such file or folder")
    if path.is_dir() and not (path / "metadata.yaml").is_file():
        raise UserError(
            f"{path}: not a ROS 2 bag (a rosbag2 folder holds a metadata.yaml) nor a drive "
            "folder (a drive.csv); give the bag's folder, or its .mcap or .db3 file"
        )
    if path.is_file() and path.suffix.lower() == ".bag":
        raise UserError(
            f"{path}: a ROS 1 bag; convert it to ROS 2 first (`rosbags-convert --src {path} "
            "--dst BAG2`)"
        )
    if path.is_file() and path.suffix not in BAG_SUFFIXES:
        raise UserError(
            f"{path}: not a ROS 2 bag; give a rosbag2 folder (metadata.yaml with .mcap or .db3 "
            "files), a .mcap or .db3 file, or a drive folder"
        )
    try:
        reader = AnyReader([path], default_typestore=typestore())
        reader.open()
    except UserError:
        raise
    except Exception as exc:  # noqa: BLE001  (a damaged file raises anything from the parser)
        raise UserError(_unreadable(path, exc)) from None
    try:
        yield reader
    finally:
        with suppress(Exception):
            reader.close()


def _messages(reader: Any, path: Path, connections: list, start: int | None = None) -> Iterator:
    """``reader.messages(connections, start)``; a damaged bag is a :class:`UserError`."""
    it = reader.messages(connections=connections, start=start)
    while True:
        try:
            item = next(it)
        except StopIteration:
            return
        except Exception as exc:  # noqa: BLE001  (a damaged chunk raises anything)
            raise UserError(_unreadable(path, exc)) from None
        yield item


def _deserialize(reader: Any, raw: bytes, msgtype: str, where: str) -> Any:
    try:
        return reader.deserialize(raw, msgtype)
    except Exception as exc:  # noqa: BLE001  (a damaged message raises anything)
        why = " ".join(str(exc).split())[:200] or type(exc).__name__
        raise UserError(
            f"{where}a {msgtype} that cannot be decoded ({why}); the bag is damaged"
        ) from None


# -- listing ----------------------------------------------------------------------------------


@dataclass(frozen=True)
class TopicSummary:
    """One topic of a bag: name, type, message count, rate (Hz, from its stamps: header stamps
    where the type has a header, else the bag's times) and the span of its stamps (seconds)."""

    topic: str
    msgtype: str
    count: int
    rate_hz: float
    first_s: float
    last_s: float


def _has_header(store: Any, msgtype: str) -> bool:
    try:
        fields = store.fielddefs[msgtype][1]
    except KeyError:
        return False
    return bool(fields) and fields[0][0] == "header"


def header_stamp_ns(raw: bytes | memoryview) -> int:
    """The ``header.stamp`` (nanoseconds) of a CDR message whose first field is a
    ``std_msgs/Header``: ``int32 sec`` and ``uint32 nanosec`` after the 4-byte encapsulation
    header (its second byte 1: little-endian), read without decoding the rest (an image)."""
    b = bytes(raw[:12])
    order = "little" if b[1] == 1 else "big"
    sec = int.from_bytes(b[4:8], order, signed=True)
    return sec * 1_000_000_000 + int.from_bytes(b[8:12], order, signed=False)


def list_topics(path: str | Path) -> list[TopicSummary]:
    """The topics of the bag at ``path`` (module doc), read through once."""
    path = Path(path)
    with open_bag(path) as reader:
        conns = list(reader.connections)
        store = reader.typestore
        stamps: dict[str, list[int]] = {c.topic: [] for c in conns}
        types = {c.topic: c.msgtype for c in conns}
        header = {c.topic: _has_header(store, c.msgtype) for c in conns}
        for conn, log_ns, raw in _messages(reader, path, conns):
            t = header_stamp_ns(raw) if header[conn.topic] and len(raw) >= 12 else 0
            stamps[conn.topic].append(t if t > 0 else log_ns)
    out = []
    for topic in sorted(stamps):
        s = np.unique(np.asarray(stamps[topic], dtype=np.int64))
        span = (s[-1] - s[0]) / 1e9 if s.size else 0.0
        rate = (s.size - 1) / span if s.size > 1 and span > 0 else float("nan")
        first, last = (s[0] / 1e9, s[-1] / 1e9) if s.size else (math.nan, math.nan)
        out.append(TopicSummary(topic, types[topic], len(stamps[topic]), rate, first, last))
    return out


def format_topics(path: str | Path, rows: list[TopicSummary]) -> str:
    """``wag localize --list``'s table of :func:`list_topics`."""
    n = sum(r.count for r in rows)
    firsts = [r.first_s for r in rows if math.isfinite(r.first_s)]
    lasts = [r.last_s for r in rows if math.isfinite(r.last_s)]
    span = max(lasts) - min(firsts) if firsts else 0.0
    wt = max([len("topic"), *(len(r.topic) for r in rows)])
    wy = max([len("type"), *(len(r.msgtype) for r in rows)])
    lines = [f"{path}: {len(rows)} topics, {n:,} messages over {span:.1f} s"]
    lines.append(f"  {'topic':<{wt}}  {'type':<{wy}}  {'messages':>9}  {'rate':>10}")
    for r in rows:
        rate = f"{r.rate_hz:.2f} Hz" if math.isfinite(r.rate_hz) else "-"
        lines.append(f"  {r.topic:<{wt}}  {r.msgtype:<{wy}}  {r.count:>9,}  {rate:>10}")
    return "\n".join(lines)


# -- time sync (pure functions) -----------------------------------------------------------------


def wrap_angle(a: Any) -> Any:
    """Angles (radians) wrapped to ``[-pi, pi]``."""
    return np.arctan2(np.sin(a), np.cos(a))


def yaw_of_quaternion(x: float, y: float, z: float, w: float) -> float:
    """The yaw (radians, counter-clockwise about ``z``) of a unit quaternion."""
    return math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))


def quaternion_of_yaw(yaw: float) -> tuple[float, float, float, float]:
    """``(x, y, z, w)`` of the rotation by ``yaw`` radians about ``z``."""
    return 0.0, 0.0, math.sin(yaw / 2.0), math.cos(yaw / 2.0)


def order_stamps(stamps_ns: Any) -> tuple[np.ndarray, int, int]:
    """``(kept, out_of_order, duplicates)`` of a topic's stamps in recorded order: the indices
    of the messages kept, sorted by stamp (of equal stamps the first recorded), the number of
    messages whose stamp is earlier than one recorded before them, and of duplicate stamps."""
    s = np.asarray(stamps_ns, dtype=np.int64).reshape(-1)
    if s.size == 0:
        return np.zeros(0, dtype=np.int64), 0, 0
    late = int(np.sum(s[1:] < np.maximum.accumulate(s)[:-1]))
    order = np.argsort(s, kind="stable")
    ss = s[order]
    dup = np.r_[False, ss[1:] == ss[:-1]]
    return order[~dup], late, int(dup.sum())


def missing_messages(stamps_s: Any) -> tuple[int, float]:
    """``(about how many messages are missing, the median interval)`` of sorted stamps
    (seconds): each interval ``dt`` over :data:`MISSING_FACTOR` medians counts ``round(dt /
    median) - 1``."""
    d = np.diff(np.asarray(stamps_s, dtype=np.float64))
    if d.size == 0:
        return 0, float("nan")
    med = float(np.median(d))
    if not med > 0:
        return 0, med
    long = d[d > MISSING_FACTOR * med]
    return int(np.sum(np.maximum(np.rint(long / med) - 1, 0))), med


def interpolate_pose(t_s: Any, xy: Any, yaw: Any, tq_s: Any) -> tuple[np.ndarray, np.ndarray]:
    """``(xy (M, 2), yaw (M,))`` of a pose track (``t_s`` increasing seconds, ``(N, 2)`` metres,
    ``(N,)`` radians) at ``tq_s`` ``(M,)`` inside its span: ``x, y`` linear between the samples
    around each, the yaw linear on the circle (the shorter way between consecutive samples),
    wrapped to ``[-pi, pi]``; exact at the samples' own times."""
    t = np.asarray(t_s, dtype=np.float64)
    tq = np.asarray(tq_s, dtype=np.float64)
    p = np.asarray(xy, dtype=np.float64).reshape(-1, 2)
    out = np.stack([np.interp(tq, t, p[:, 0]), np.interp(tq, t, p[:, 1])], axis=1)
    y = np.asarray(yaw, dtype=np.float64)
    # yaw_i + the shortest turn to the next, times the fraction (exact at the samples)
    i = np.clip(np.searchsorted(t, tq, side="right") - 1, 0, max(len(t) - 2, 0))
    if len(t) == 1:
        return out, np.full(tq.shape, y[0])
    frac = (tq - t[i]) / (t[i + 1] - t[i])
    turn = wrap_angle(y[i + 1] - y[i])
    at = np.where(frac == 1.0, y[i + 1], y[i] + frac * turn)  # frac 0: y[i] itself
    return out, np.where(np.abs(at) > math.pi, wrap_angle(at), at)


def map_moves(xy: Any) -> np.ndarray:
    """``(T - 1, 2)`` east/north displacements between consecutive poses ``(T, 2)``."""
    return np.diff(np.asarray(xy, dtype=np.float64).reshape(-1, 2), axis=0)


def body_moves(xy: Any, yaw: Any) -> np.ndarray:
    """``(T - 1, 3)`` wag body-frame moves ``(forward_m, left_m, dyaw_deg)`` between consecutive
    poses (``(T, 2)`` metres, ``(T,)`` ROS yaw radians): the displacement in the frame of the
    earlier pose and the heading change clockwise, ``-degrees(wrap(yaw_t - yaw_(t-1)))``."""
    p = np.asarray(xy, dtype=np.float64).reshape(-1, 2)
    y = np.asarray(yaw, dtype=np.float64)
    d = np.diff(p, axis=0)
    c, s = np.cos(y[:-1]), np.sin(y[:-1])
    fwd = c * d[:, 0] + s * d[:, 1]
    left = -s * d[:, 0] + c * d[:, 1]
    return np.stack([fwd, left, -np.degrees(wrap_angle(np.diff(y)))], axis=1)


def step_gaps(t_odom_s: Any, t_img_s: Any) -> np.ndarray:
    """``(T - 1,)`` for each image step, the longer of the odometry intervals its two images'
    poses are interpolated across (seconds): for each image stamp, the interval from the last
    odometry sample at or before it to the first at or after it (0 on a sample's own stamp)."""
    t = np.asarray(t_odom_s, dtype=np.float64)
    ti = np.asarray(t_img_s, dtype=np.float64)
    lo = np.clip(np.searchsorted(t, ti, side="right") - 1, 0, len(t) - 1)
    hi = np.clip(np.searchsorted(t, ti, side="left"), 0, len(t) - 1)
    around = t[hi] - t[lo]
    return np.maximum(around[:-1], around[1:])


def covariance_sigma(t_odom_s: Any, var_m2: Any, t_img_s: Any) -> np.ndarray:
    """``(T - 1,)`` per-axis noise (metres) of each image step from the odometry's cumulative
    position variance ``var_m2`` ``(N,)`` (the mean of ``x`` and ``y``): ``sqrt`` of its growth
    between the two image stamps, interpolated linearly there (module doc)."""
    v = np.interp(np.asarray(t_img_s, float), np.asarray(t_odom_s, float), np.asarray(var_m2))
    return np.sqrt(np.maximum(np.diff(v), 0.0))


# -- reading ------------------------------------------------------------------------------------


@dataclass
class PoseTrack:
    """A ``nav_msgs/Odometry`` topic, sorted by stamp (module doc): stamps (ns and s), ``(N, 2)``
    positions (metres), ``(N,)`` yaws (radians, ROS's), ``(N,)`` mean ``x``/``y`` variances."""

    topic: str
    stamps_ns: np.ndarray
    xy: np.ndarray
    yaw: np.ndarray
    var_m2: np.ndarray

    @property
    def stamps_s(self) -> np.ndarray:
        return self.stamps_ns / 1e9

    def covers(self, t_s: np.ndarray) -> np.ndarray:
        """Which of the stamps ``t_s`` (seconds) lie inside the track's span."""
        s = self.stamps_s
        return (t_s >= s[0]) & (t_s <= s[-1])


class _ImageStream:
    """A bag's image messages read again in order, for :class:`BagImage` (module doc): one open
    reader going forward (a request behind it restarts it at that message's time); messages it
    passes that a later image (in stamp order) still needs are kept until asked for, the others
    dropped, so it holds no more than the bag's disorder."""

    def __init__(self, path: Path, topic: str, msgtype: str, order: dict) -> None:
        self.path, self.topic, self.msgtype = path, topic, msgtype
        self.order = order  # key -> index in stamp order
        self.cache: dict[tuple[int, int], bytes] = {}
        self._ctx: Any = None
        self.reader: Any = None
        self._it: Iterator | None = None
        self._pos: tuple[int, int] | None = None
        self._last = (-1, -1)
        self._finalizer: Any = None

    def _restart(self, start_ns: int) -> None:
        self.close()
        self._ctx = open_bag(self.path)
        self.reader = self._ctx.__enter__()
        self._finalizer = weakref.finalize(self, _close_ctx, self._ctx)
        conns = [c for c in self.reader.connections if c.topic == self.topic]
        self._it = _messages(self.reader, self.path, conns, start=start_ns)
        self._last = (start_ns, -1)
        self._pos = None

    def get(self, key: tuple[int, int]) -> bytes:
        """The raw message ``key`` (``(bag time ns, place among the topic's messages of that
        time)``)."""
        want = self.order[key]
        for k in [k for k in self.cache if self.order[k] < want]:
            del self.cache[k]  # an image passed over (a dropped frame)
        if key in self.cache:
            return self.cache.pop(key)
        if self._it is None or self._pos is None or key <= self._pos:
            self._restart(key[0])
        assert self._it is not None
        for _, log_ns, raw in self._it:
            ordinal = self._last[1] + 1 if log_ns == self._last[0] else 0
            self._last = (log_ns, ordinal)
            k = (int(log_ns), ordinal)
            self._pos = k
            if k == key:
                return bytes(raw)
            if self.order.get(k, -1) > want:
                self.cache[k] = bytes(raw)  # recorded before an earlier-stamped one
        raise UserError(f"bag {self.path}: {self.topic}: a message is gone (changed on disk?)")

    def close(self) -> None:
        if self._finalizer is not None:
            self._finalizer()
        self._ctx = self.reader = self._it = self._finalizer = None


def _close_ctx(ctx: Any) -> None:
    with suppress(Exception):
        ctx.__exit__(None, None, None)


@dataclass
class BagImage:
    """One image message of a bag, read when it is stepped
    (:class:`wag.localizer.panorama.LazyImage`): ``load()`` gives a ``CompressedImage``'s JPEG or
    PNG bytes, or an ``Image``'s ``(H, W, 3)`` uint8 RGB array."""

    name: str
    stamp_ns: int
    key: tuple[int, int]
    place: int
    stream: _ImageStream = field(repr=False)

    def load(self) -> bytes | np.ndarray:
        raw = self.stream.get(self.key)
        where = f"bag {self.stream.path}: {self.name}: "
        msg = _deserialize(self.stream.reader, raw, self.stream.msgtype, where)
        return image_payload(msg, self.stream.msgtype, where)


def image_payload(msg: Any, msgtype: str, where: str) -> bytes | np.ndarray:
    """A decoded image message's picture: a ``CompressedImage``'s encoded bytes, or an
    ``Image``'s ``(H, W, 3)`` uint8 RGB array (:data:`RAW_ENCODINGS`); a :class:`UserError`
    for another format or encoding, or data too short for its size."""
    if msgtype == IMAGE_TYPES[0]:
        fmt = str(msg.format).lower()
        if "depth" in fmt or not (fmt == "" or "jpeg" in fmt or "jpg" in fmt or "png" in fmt):
            raise UserError(
                f"{where}CompressedImage format {msg.format!r}: wag reads JPEG or PNG images"
            )
        return np.asarray(msg.data, dtype=np.uint8).tobytes()
    enc = str(msg.encoding).lower()
    if enc not in RAW_ENCODINGS:
        raise UserError(
            f"{where}Image encoding {msg.encoding!r}: wag reads {', '.join(RAW_ENCODINGS)} (or a "
            "CompressedImage topic)"
        )
    ch, order = RAW_ENCODINGS[enc]
    h, w, step = int(msg.height), int(msg.width), int(msg.step)
    data = np.asarray(msg.data, dtype=np.uint8).reshape(-1)
    if h < 1 or w < 1 or step < w * ch or data.size < h * step:
        raise UserError(
            f"{where}Image of {h}x{w} {enc} (step {step}) with {data.size} bytes of data: too "
            "few; the message is damaged"
        )
    a = data[: h * step].reshape(h, step)[:, : w * ch].reshape(h, w, ch)
    return np.ascontiguousarray(a[..., list(order)])


@dataclass
class BagRecording:
    """What :func:`load_bag` read of a bag: its images (sorted by stamp, deduplicated), the
    odometry and truth tracks, the ``/wag/drive`` description and the warnings so far; a
    :class:`Drive` once the localiser's kind is known (:meth:`drive`)."""

    path: Path
    image_topic: str
    image_type: str
    images: list[BagImage]
    odometry: PoseTrack
    truth: PoseTrack | None
    meta: dict[str, Any]
    warn: Callable[[str], None]
    notes: list[str] = field(default_factory=list)

    def _warn(self, message: str) -> None:
        self.notes.append(message)
        self.warn(message)

    @property
    def image_stamps_ns(self) -> np.ndarray:
        return np.array([im.stamp_ns for im in self.images], dtype=np.int64)

    def sync(
        self,
        max_gap_s: float = MAX_GAP_S,
        max_step_m: float = MAX_STEP_M,
        pano_heading: str | None = None,
    ) -> dict[str, Any]:
        """The time sync (module doc), whatever the localiser: the images inside the odometry's
        span, the interpolated poses at their stamps, the motion noise, the headings and the
        truth; the warnings once (a second call with the same settings reuses it). A step longer
        than ``max_step_m`` or fewer than two images is a :class:`UserError`."""
        key = (float(max_gap_s), float(max_step_m), pano_heading)
        if getattr(self, "_synced", (None,))[0] == key:
            return self._synced[1]
        if not max_gap_s > 0:
            raise UserError(f"--max-gap-s {max_gap_s:g}: give a number of seconds > 0")
        offset = parse_pano_heading(pano_heading)
        odo = self.odometry
        stamps_ns = self.image_stamps_ns
        t_img = stamps_ns / 1e9
        inside = odo.covers(t_img)
        images = [im for im, ok in zip(self.images, inside, strict=True) if ok]
        if not inside.all():
            before = int(np.sum(t_img < odo.stamps_s[0]))
            self._warn(
                f"{self.image_topic}: {int((~inside).sum())} images outside the odometry's "
                f"{odo.stamps_s[0]:.3f}..{odo.stamps_s[-1]:.3f} s dropped ({before} before, "
                f"{int((~inside).sum()) - before} after)"
            )
        if len(images) < 2:
            raise UserError(
                f"bag {self.path}: {len(images)} images of {self.image_topic} lie within the "
                f"odometry's stamps ({odo.topic}, {odo.stamps_s[0]:.3f}..{odo.stamps_s[-1]:.3f} "
                "s); a drive needs at least two"
            )
        stamps_ns, t_img = stamps_ns[inside], t_img[inside]
        xy, yaw = interpolate_pose(odo.stamps_s, odo.xy, odo.yaw, t_img)
        moves = map_moves(xy)  # as long as the body-frame moves
        k = long_step(moves, max_step_m)
        if k is not None:
            raise UserError(
                f"bag {self.path}: {odo.topic}: the odometry moves {np.hypot(*moves[k]):.3g} m "
                f"between the images at {t_img[k]:.3f} and {t_img[k + 1]:.3f} s, more than "
                f"--max-step-m {max_step_m:g}; is it in metres?"
            )
        sigma, scale = self._noise(t_img, max_gap_s)
        synced = {
            "images": images,
            "stamps_ns": stamps_ns,
            "t": t_img,
            "xy": xy,
            "yaw": yaw,
            "sigma": sigma,
            "scale": scale,
            "heading": None if offset is None else np.mod(90.0 - np.degrees(yaw) + offset, 360.0),
            "truth": self._truth(t_img),
        }
        self._synced = (key, synced)
        return synced

    def drive(
        self,
        body: bool = False,
        max_gap_s: float = MAX_GAP_S,
        max_step_m: float = MAX_STEP_M,
        pano_heading: str | None = None,
    ) -> Drive:
        """The bag as a :class:`Drive` (:meth:`sync`, module doc): east/north odometry, or with
        ``body`` (a camera localiser) body-frame odometry and the truth's headings;
        ``pano_heading`` ``None``/``"north"`` or ``"odom[:DEG]"``."""
        s = self.sync(max_gap_s, max_step_m, pano_heading)
        moves = body_moves(s["xy"], s["yaw"]) if body else map_moves(s["xy"])
        truth_xy, truth_yaw = s["truth"]
        true_heading = None
        if body and truth_yaw is not None:
            true_heading = np.mod(90.0 - np.degrees(truth_yaw), 360.0)
        images = s["images"]
        return Drive(
            folder=self.path,
            images=images,
            lines=[im.place for im in images],
            odometry_xy=None if body else moves,
            heading_deg=s["heading"],
            truth_xy=truth_xy,
            meta=self._meta(len(images)),
            odometry_body=moves if body else None,
            true_heading_deg=true_heading,
            stamps_s=s["t"],
            odometry_sigma_m=s["sigma"],
            odometry_sigma_scale=s["scale"],
            stamps_ns=s["stamps_ns"],
            locations=[f"bag {self.path}: {im.name}: " for im in images],
        )

    def _noise(self, t_img: np.ndarray, max_gap_s: float) -> tuple[Any, Any]:
        """``(odometry_sigma_m, odometry_sigma_scale)`` of the steps (module doc)."""
        odo = self.odometry
        v = odo.var_m2
        sigma = None
        if np.any(v > 0):
            if np.any(np.diff(v) > 0):
                sigma = covariance_sigma(odo.stamps_s, v, t_img)
            else:
                self._warn(
                    f"{odo.topic}: the pose covariance does not grow along the bag (not a "
                    "cumulative covariance); the configured odometry noise is used"
                )
        gaps = step_gaps(odo.stamps_s, t_img)
        wide = gaps > max_gap_s
        scale = None
        if wide.any():
            self._warn(
                f"{odo.topic}: {int(wide.sum())} image steps span an odometry gap over "
                f"--max-gap-s {max_gap_s:g} s (the longest {gaps.max():.2f} s); their motion "
                "noise is widened by gap / max-gap-s"
            )
            factor = np.where(wide, gaps / max_gap_s, 1.0)
            if sigma is not None:
                sigma = sigma * factor
            else:
                scale = factor
        return sigma, scale

    def _truth(self, t_img: np.ndarray) -> tuple[Any, Any]:
        """The truth at the image stamps (positions, and the yaws), or ``(None, None)``."""
        tr = self.truth
        if tr is None:
            return None, None
        if not tr.covers(t_img).all():
            self._warn(
                f"{tr.topic}: the truth does not cover every image's stamp; the drive is "
                "localised without it (no error metrics)"
            )
            return None, None
        return interpolate_pose(tr.stamps_s, tr.xy, tr.yaw, t_img)

    def _meta(self, n: int) -> dict[str, Any]:
        """The drive's description: the bag's ``/wag/drive`` and what was read (``"bag"``)."""
        meta = {k: v for k, v in self.meta.items() if k != "topics"}
        meta["bag"] = {
            "path": str(self.path),
            "image_topic": self.image_topic,
            "image_type": self.image_type,
            "odometry_topic": self.odometry.topic,
            "truth_topic": None if self.truth is None else self.truth.topic,
            "n_images": n,
            "warnings": list(self.notes),
        }
        return meta


def parse_pano_heading(text: str | None) -> float | None:
    """``None``/``"north"`` -> ``None`` (north-aligned); ``"odom"`` -> 0; ``"odom:DEG"`` ->
    ``DEG``; else a :class:`UserError`."""
    if text is None or text == "north":
        return None
    head, _, deg = str(text).partition(":")
    if head == "odom":
        try:
            v = float(deg) if deg else 0.0
        except ValueError:
            v = math.nan
        if math.isfinite(v):
            return v
    raise UserError(
        f"--pano-heading {text!r}: give north (column 0 faces north) or odom[:DEG] (column 0 "
        "faces the odometry's heading plus DEG degrees clockwise)"
    )


def _pick(
    path: Path,
    topics: dict[str, str],
    given: str | None,
    meta_name: str | None,
    types: tuple[str, ...],
    option: str,
    what: str,
    exclude: tuple[str | None, ...],
    say: Callable[[str], None],
) -> str:
    """The topic of ``what`` (module doc's defaults); a :class:`UserError` naming the topic
    and the bag's topics for a missing one or one of the wrong type."""
    listing = ", ".join(f"{t} ({ty})" for t, ty in sorted(topics.items())) or "none"
    if given is not None:
        if given not in topics:
            raise UserError(f"bag {path}: no topic {given!r} ({option}); its topics: {listing}")
        if topics[given] not in types:
            raise UserError(
                f"bag {path}: topic {given} is {topics[given]}, but {option} needs "
                f"{' or '.join(types)}; its topics: {listing}"
            )
        return given
    if meta_name is not None and topics.get(meta_name) in types:
        return meta_name
    cands = [t for t, ty in sorted(topics.items()) if ty in types and t not in exclude]
    if len(cands) == 1:
        say(f"{what}: {cands[0]} ({topics[cands[0]]}), the bag's only one")
        return cands[0]
    if not cands:
        raise UserError(
            f"bag {path}: no {what} topic ({' or '.join(types)}); its topics: {listing}"
        )
    raise UserError(
        f"bag {path}: {len(cands)} {what} topics ({', '.join(cands)}); choose one with {option}"
    )


def load_bag(
    path: str | Path,
    image_topic: str | None = None,
    odom_topic: str | None = None,
    truth_topic: str | None = None,
    warn: Callable[[str], None] | None = None,
    say: Callable[[str], None] | None = None,
) -> BagRecording:
    """Read a bag's topics (module doc): every message once (the images' stamps and formats,
    each checked as a folder drive's files are, without keeping their pixels). ``warn`` gets
    each warning line (default :class:`BagWarning`), ``say`` each note of a topic taken by
    default (default: stderr)."""
    path = Path(path)
    warn = warn or _default_warn
    say = say or (lambda m: print(m, file=sys.stderr))
    with open_bag(path) as reader:
        topics = {c.topic: c.msgtype for c in reader.connections}
        meta = _read_meta_topic(reader, path, topics)
        named = meta.get("topics", {}) if isinstance(meta.get("topics"), dict) else {}
        truth_topic = truth_topic if truth_topic is not None else named.get("truth")
        if truth_topic is not None and truth_topic not in topics and "truth" in named:
            truth_topic = None  # the description's truth topic, left out of this bag
        image_topic = _pick(
            path, topics, image_topic, named.get("image"), IMAGE_TYPES, "--image-topic",
            "image", (), say,
        )  # fmt: skip
        if truth_topic is not None:
            _pick(path, topics, truth_topic, None, (ODOMETRY_TYPE,), "--truth-topic", "", (), say)
        odom_topic = _pick(
            path, topics, odom_topic, named.get("odometry"), (ODOMETRY_TYPE,), "--odom-topic",
            "odometry", (truth_topic, "/ground_truth"), say,
        )  # fmt: skip
        notes: list[str] = []

        def note(m: str) -> None:
            notes.append(m)
            warn(m)

        stream = {image_topic: [], odom_topic: [], **({truth_topic: []} if truth_topic else {})}
        conns = [c for c in reader.connections if c.topic in stream]
        last: dict[str, tuple[int, int]] = {}
        for conn, log_ns, raw in _messages(reader, path, conns):
            k = len(stream[conn.topic])
            where = f"bag {path}: {conn.topic} message {k}: "
            if conn.topic == image_topic:
                prev = last.get(conn.topic, (-1, -1))
                ordinal = prev[1] + 1 if prev[0] == log_ns else 0
                last[conn.topic] = (log_ns, ordinal)
                stream[conn.topic].append(
                    _image_entry(reader, raw, conn.msgtype, where, (int(log_ns), ordinal), k)
                )
            else:
                msg = _deserialize(reader, raw, conn.msgtype, where)
                stream[conn.topic].append(_pose_entry(msg, int(log_ns)))
        image_type = topics[image_topic]
    if not stream[image_topic]:
        raise UserError(f"bag {path}: topic {image_topic} has no messages; record the images")
    if not stream[odom_topic]:
        raise UserError(
            f"bag {path}: topic {odom_topic} has no messages; record the odometry too "
            "(nav_msgs/msg/Odometry)"
        )
    odometry = _track(odom_topic, stream[odom_topic], note)
    truth = None
    if truth_topic is not None:
        if not stream[truth_topic]:
            raise UserError(f"bag {path}: topic {truth_topic} (--truth-topic) has no messages")
        truth = _track(truth_topic, stream[truth_topic], note)
    images = _images(path, image_topic, image_type, stream[image_topic], note)
    return BagRecording(path, image_topic, image_type, images, odometry, truth, meta, warn, notes)


def read_bag(
    path: str | Path,
    image_topic: str | None = None,
    odom_topic: str | None = None,
    truth_topic: str | None = None,
    *,
    body: bool = False,
    max_gap_s: float = MAX_GAP_S,
    max_step_m: float = MAX_STEP_M,
    pano_heading: str | None = None,
    warn: Callable[[str], None] | None = None,
    say: Callable[[str], None] | None = None,
) -> Drive:
    """:func:`load_bag` then :meth:`BagRecording.drive`."""
    rec = load_bag(path, image_topic, odom_topic, truth_topic, warn, say)
    return rec.drive(body, max_gap_s, max_step_m, pano_heading)


def _read_meta_topic(reader: Any, path: Path, topics: dict[str, str]) -> dict[str, Any]:
    """The bag's ``/wag/drive`` description (its last message), checked, or ``{}``."""
    if topics.get(META_TOPIC) != META_TYPE:
        return {}
    conns = [c for c in reader.connections if c.topic == META_TOPIC]
    text = None
    for conn, _, raw in _messages(reader, path, conns):
        text = _deserialize(reader, raw, conn.msgtype, f"bag {path}: {META_TOPIC}: ").data
    if text is None:
        return {}
    where = f"bag {path}: {META_TOPIC}"
    try:
        meta = json.loads(text)
    except ValueError as exc:
        raise UserError(f"{where}: not valid JSON ({exc}); drop the topic") from None
    return check_meta(meta, where)


def _stamp(header: Any) -> int:
    return int(header.stamp.sec) * 1_000_000_000 + int(header.stamp.nanosec)


def _pose_entry(msg: Any, log_ns: int) -> tuple[int, int, float, float, float, float]:
    """``(stamp ns, bag time ns, x, y, yaw, mean x/y variance)`` of an Odometry message."""
    p, q = msg.pose.pose.position, msg.pose.pose.orientation
    cov = np.asarray(msg.pose.covariance, dtype=np.float64).reshape(-1)
    var = 0.5 * (float(cov[0]) + float(cov[7])) if cov.size >= 8 else 0.0
    yaw = yaw_of_quaternion(float(q.x), float(q.y), float(q.z), float(q.w))
    return _stamp(msg.header), log_ns, float(p.x), float(p.y), yaw, var


def _image_entry(
    reader: Any, raw: bytes, msgtype: str, where: str, key: tuple[int, int], k: int
) -> tuple[int, int, tuple[int, int], int, bool]:
    """``(stamp ns, bag time ns, key, place, grey)`` of an image message, its picture checked
    (a CompressedImage's header read by PIL; an Image's encoding and size)."""
    msg = _deserialize(reader, raw, msgtype, where)
    pic = image_payload(msg, msgtype, where)
    if isinstance(pic, bytes):
        probe_image(pic, where)
    grey = msgtype == IMAGE_TYPES[1] and str(msg.encoding).lower() == "mono8"
    return _stamp(msg.header), key[0], key, k, grey


def _stamps_of(topic: str, entries: list, note: Callable[[str], None]) -> np.ndarray:
    """Each entry's header stamp, its bag time where the stamp is zero (with a warning)."""
    s = np.array([e[0] for e in entries], dtype=np.int64)
    zero = s <= 0
    if zero.any():
        s[zero] = np.array([e[1] for e in entries], dtype=np.int64)[zero]
        note(f"{topic}: {int(zero.sum())} messages with a zero header stamp; their bag time used")
    return s


def _ordered(topic: str, stamps: np.ndarray, note: Callable[[str], None]) -> np.ndarray:
    """The kept messages' indices in stamp order, with the warnings of :func:`order_stamps` and
    :func:`missing_messages`."""
    kept, late, dup = order_stamps(stamps)
    if late:
        note(f"{topic}: {late} messages recorded out of order (sorted by their stamps)")
    if dup:
        note(f"{topic}: {dup} messages with a duplicate stamp (the first of each kept)")
    missing, med = missing_messages(stamps[kept] / 1e9)
    if missing:
        note(
            f"{topic}: about {missing} messages missing (intervals over {MISSING_FACTOR:g} x "
            f"the median {med:.3f} s)"
        )
    return kept


def _track(topic: str, entries: list, note: Callable[[str], None]) -> PoseTrack:
    stamps = _stamps_of(topic, entries, note)
    kept = _ordered(topic, stamps, note)
    a = np.array([e[2:] for e in entries], dtype=np.float64)[kept]
    bad = ~np.all(np.isfinite(a), axis=1)
    if bad.any():
        note(f"{topic}: {int(bad.sum())} messages with a pose that is not finite dropped")
        kept, a = kept[~bad], a[~bad]
    if not kept.size:
        raise UserError(f"{topic}: no message with a finite pose")
    return PoseTrack(topic, stamps[kept], a[:, :2], a[:, 2], a[:, 3])


def _images(
    path: Path, topic: str, msgtype: str, entries: list, note: Callable[[str], None]
) -> list[BagImage]:
    stamps = _stamps_of(topic, entries, note)
    kept = _ordered(topic, stamps, note)
    if any(entries[i][4] for i in kept):
        note(f"{topic}: mono8 (grey) images, repeated to RGB; the networks were trained on colour")
    order = {entries[i][2]: j for j, i in enumerate(kept)}
    stream = _ImageStream(path, topic, msgtype, order)
    return [
        BagImage(
            f"{topic} #{entries[i][3]} (stamp {stamps[i] / 1e9:.3f} s)",
            int(stamps[i]),
            entries[i][2],
            entries[i][3],
            stream,
        )
        for i in kept
    ]
