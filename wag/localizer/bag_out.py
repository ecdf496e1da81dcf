"""The estimates of a drive as an MCAP file (``wag localize``'s ``<system>-seed<k>.mcap``), for
Foxglove and ``ros2 bag play``: :class:`EstimateBag`.

At each image's stamp (a bag's header stamps, or ``t`` seconds for a folder drive without
stamps; the bag time equal to it), three messages:

* ``/wag/pose`` (``geometry_msgs/msg/PoseWithCovarianceStamped``, frame ``map``): the estimate
  in metres east and north of the tile database's frame; the orientation is the estimated
  heading (a camera localiser's: yaw ``radians(90 - heading_deg)``, ROS's counter-clockwise
  from east), else the identity; the covariance (row-major 6 x 6 over ``x, y, z`` and the
  rotations about them) holds the particles' weighted covariance of ``x, y`` (m^2, the weights
  ``exp(log_weights)`` normalised: :attr:`Estimate.cov <wag.localizer.estimate.Estimate>`), a
  camera localiser's heading spread squared (rad^2) for the yaw, and :data:`UNKNOWN_VAR` for
  what is not estimated (``z``, roll, pitch, and the yaw without a heading);
* ``/wag/fix`` (``sensor_msgs/msg/NavSatFix``, frame ``map``): the estimate's latitude and
  longitude (the database's :class:`wag.geo.LocalFrame`, ``latlon_of_xy``), altitude NaN (none is
  estimated), ``position_covariance`` the same covariance in m^2 east, north, up (the up variance
  :data:`UNKNOWN_VAR`; type ``COVARIANCE_TYPE_KNOWN``), status ``STATUS_FIX`` when the filter is
  converged (90 % of the mass within a tile) and ``STATUS_NO_FIX`` before; left out, with a note,
  when the database has no lat/lon frame;
* ``/wag/diagnostics`` (``diagnostic_msgs/msg/DiagnosticArray``): one status ``wag localizer``,
  level OK when converged, WARN before, ERROR when the filter's lost score is over one half; its
  values ``spread_m``, ``mass_within_tile``, ``converged``, ``lost`` (empty for a filter without
  one), ``ess``, ``step`` and ``dropped`` (frames a real-time run dropped before this step).

Why a bare ``.mcap`` file and not a rosbag2 folder: Foxglove opens files, not folders, and
``ros2 bag play FILE.mcap`` plays a bare MCAP file (rosbag2's MCAP storage reads its own summary;
on Humble name the plugin, ``-s mcap``). The file is what rosbag2's MCAP storage writes (profile
``ros2``, CDR messages, the schemas as ``ros2msg``, a ``rosbag2`` metadata record), written by
``rosbags``' rosbag2 writer into a rosbag2 folder ``<system>-seed<k>.partial/`` while the drive
plays (a stopped drive closes it: a valid bag of its steps) and moved into place at the end
(:meth:`EstimateBag.commit`).
"""

from __future__ import annotations

import math
import os
import shutil
from pathlib import Path
from typing import Any

import numpy as np

from wag.localizer.bag import quaternion_of_yaw, typestore

POSE_TOPIC = "/wag/pose"
FIX_TOPIC = "/wag/fix"
DIAGNOSTICS_TOPIC = "/wag/diagnostics"
POSE_TYPE = "geometry_msgs/msg/PoseWithCovarianceStamped"
FIX_TYPE = "sensor_msgs/msg/NavSatFix"
DIAGNOSTICS_TYPE = "diagnostic_msgs/msg/DiagnosticArray"
#: the variance (m^2 or rad^2) written for what the localiser does not estimate
UNKNOWN_VAR = 1e6
#: the diagnostics' values, in order
DIAGNOSTIC_KEYS = ("spread_m", "mass_within_tile", "converged", "lost", "ess", "step", "dropped")


def partial_folder(path: str | Path) -> Path:
    """The rosbag2 folder an estimate MCAP ``x.mcap`` is written in until the drive ends:
    ``x.partial/`` (holding ``x.partial.mcap`` and ``metadata.yaml``)."""
    path = Path(path)
    return path.with_name(f"{path.stem}.partial")


class EstimateBag:
    """The output MCAP of a drive (module doc), written step by step.

    Args:
        path: the final ``.mcap`` file.
        frame: the database's :class:`wag.geo.LocalFrame`, or ``None`` (no ``/wag/fix``).
        tile_m: a tile's side, metres (the mass within one tile).
    """

    def __init__(self, path: str | Path, frame: Any, tile_m: float) -> None:
        from rosbags.rosbag2 import StoragePlugin, Writer

        self.path = Path(path)
        self.folder = partial_folder(self.path)
        self.frame, self.tile_m = frame, float(tile_m)
        self.ts = typestore()
        self.n = 0
        if self.folder.exists():
            shutil.rmtree(self.folder)  # an earlier stopped run's
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self.writer = Writer(self.folder, version=9, storage_plugin=StoragePlugin.MCAP)
        self.writer.open()
        self.conns = {
            POSE_TOPIC: self.writer.add_connection(POSE_TOPIC, POSE_TYPE, typestore=self.ts),
            DIAGNOSTICS_TOPIC: self.writer.add_connection(
                DIAGNOSTICS_TOPIC, DIAGNOSTICS_TYPE, typestore=self.ts
            ),
        }
        if frame is not None:
            self.conns[FIX_TOPIC] = self.writer.add_connection(
                FIX_TOPIC, FIX_TYPE, typestore=self.ts
            )
        self._open = True

    @property
    def has_fix(self) -> bool:
        return FIX_TOPIC in self.conns

    def write(self, est: Any, stamp_ns: int, dropped: int = 0) -> None:
        """The three messages of one step's :class:`~wag.localizer.estimate.Estimate` at
        ``stamp_ns`` (module doc)."""
        t = self.ts.types
        stamp_ns = int(stamp_ns)
        cov = np.asarray(est.cov, dtype=np.float64).reshape(2, 2)
        xy = np.asarray(est.xy, dtype=np.float64).reshape(2)
        heading = getattr(est, "heading_deg", None)
        yaw = math.radians(90.0 - float(heading)) if heading is not None else 0.0
        q = quaternion_of_yaw(yaw) if heading is not None else (0.0, 0.0, 0.0, 1.0)
        pcov = np.zeros(36)
        pcov[[0, 1, 6, 7]] = cov[0, 0], cov[0, 1], cov[1, 0], cov[1, 1]
        spread = getattr(est, "heading_spread_deg", None)
        pcov[[14, 21, 28]] = UNKNOWN_VAR
        pcov[35] = (
            math.radians(float(spread)) ** 2 if heading is not None and spread else UNKNOWN_VAR
        )
        header = self._header(stamp_ns, "map")
        pose = t["geometry_msgs/msg/Pose"](
            position=t["geometry_msgs/msg/Point"](x=float(xy[0]), y=float(xy[1]), z=0.0),
            orientation=t["geometry_msgs/msg/Quaternion"](x=q[0], y=q[1], z=q[2], w=q[3]),
        )
        msg = t[POSE_TYPE](
            header=header,
            pose=t["geometry_msgs/msg/PoseWithCovariance"](pose=pose, covariance=pcov),
        )
        self._write(POSE_TOPIC, POSE_TYPE, stamp_ns, msg)
        converged = bool(est.converged)
        if self.has_fix:
            self._write(FIX_TOPIC, FIX_TYPE, stamp_ns, self._fix(header, xy, cov, converged))
        mass = float(est.mass_within(self.tile_m))
        lost = getattr(est, "lost", None)
        values = {
            "spread_m": f"{float(est.spread_m):.6g}",
            "mass_within_tile": f"{mass:.6g}",
            "converged": str(converged).lower(),
            "lost": "" if lost is None else f"{float(lost):.6g}",
            "ess": f"{float(est.ess):.6g}",
            "step": str(int(est.step)),
            "dropped": str(int(dropped)),
        }
        self._write(
            DIAGNOSTICS_TOPIC,
            DIAGNOSTICS_TYPE,
            stamp_ns,
            self._diagnostics(header, values, converged, lost),
        )
        self.n += 1

    def _header(self, stamp_ns: int, frame_id: str) -> Any:
        t = self.ts.types
        sec, nsec = divmod(stamp_ns, 1_000_000_000)
        stamp = t["builtin_interfaces/msg/Time"](sec=sec, nanosec=nsec)
        return t["std_msgs/msg/Header"](stamp=stamp, frame_id=frame_id)

    def _fix(self, header: Any, xy: np.ndarray, cov: np.ndarray, converged: bool) -> Any:
        t = self.ts.types
        Status, Fix = t["sensor_msgs/msg/NavSatStatus"], t[FIX_TYPE]
        lat, lon = (float(v) for v in self.frame.latlon_of_xy(xy[None])[0])
        enu = np.zeros(9)
        enu[[0, 1, 3, 4]] = cov[0, 0], cov[0, 1], cov[1, 0], cov[1, 1]
        enu[8] = UNKNOWN_VAR
        status = Status(status=Status.STATUS_FIX if converged else Status.STATUS_NO_FIX, service=0)
        return Fix(
            header=header,
            status=status,
            latitude=lat,
            longitude=lon,
            altitude=float("nan"),
            position_covariance=enu,
            position_covariance_type=Fix.COVARIANCE_TYPE_KNOWN,
        )

    def _diagnostics(self, header: Any, values: dict[str, str], converged: bool, lost: Any) -> Any:
        t = self.ts.types
        Status, KeyValue = (
            t["diagnostic_msgs/msg/DiagnosticStatus"],
            t["diagnostic_msgs/msg/KeyValue"],
        )
        is_lost = lost is not None and float(lost) > 0.5
        level = Status.ERROR if is_lost else Status.OK if converged else Status.WARN
        message = "lost" if is_lost else "converged" if converged else "not converged"
        status = Status(
            level=level,
            name="wag localizer",
            message=message,
            hardware_id="",
            values=[KeyValue(key=k, value=values[k]) for k in DIAGNOSTIC_KEYS],
        )
        return t[DIAGNOSTICS_TYPE](header=header, status=[status])

    def _write(self, topic: str, msgtype: str, stamp_ns: int, msg: Any) -> None:
        self.writer.write(self.conns[topic], stamp_ns, self.ts.serialize_cdr(msg, msgtype))

    def close(self) -> None:
        """Finish the partial bag (a valid rosbag2 folder of the steps so far). Idempotent."""
        if self._open:
            self._open = False
            self.writer.close()

    def commit(self) -> Path:
        """Close, then move the partial folder's MCAP file to :attr:`path` and remove the
        folder."""
        self.close()
        inner = self.folder / f"{self.folder.name}.mcap"
        os.replace(inner, self.path)
        shutil.rmtree(self.folder, ignore_errors=True)
        return self.path
