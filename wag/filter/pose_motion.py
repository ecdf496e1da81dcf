"""The motion model of the pose filters (:mod:`wag.filter.pose`, :mod:`wag.filter.pose_grid`):
body-frame odometry rows ``(forward_m, left_m, dyaw_deg)`` with noise proportional to the
distance and a yaw noise in degrees (the project's odometry convention; ReWAG, arXiv 2308.07432,
Section III). Headings are degrees clockwise from north (:mod:`wag.filter.heading`)."""

from __future__ import annotations

import math
import numbers
from dataclasses import dataclass

import numpy as np

from wag.filter.heading import wrap_deg
from wag.filter.motion import standard_normal_f32

_DEG = np.float32(math.pi / 180.0)


def check_odometry(odometry: np.ndarray) -> np.ndarray:
    """One body-frame odometry row as ``(3,)`` float64 ``(forward_m, left_m, dyaw_deg)``."""
    u = np.asarray(odometry, dtype=np.float64).reshape(-1)
    if u.shape != (3,) or not np.all(np.isfinite(u)):
        raise ValueError(
            "odometry must be a finite (3,) body-frame row (forward_m, left_m, dyaw_deg); "
            f"got {odometry!r}"
        )
    return u


def map_displacement(odometry: np.ndarray, heading_deg: np.ndarray | float) -> np.ndarray:
    """``(..., 2)`` float64 east/north displacement of ``(..., 3)`` body-frame odometry rows
    ``(forward_m, left_m, dyaw_deg)`` from poses of heading ``heading_deg`` (``(...)`` degrees
    clockwise from north): ``f (sin theta, cos theta) + l (-cos theta, sin theta)``, the motion
    model's ``R(theta) (f, l)`` without noise."""
    odo = np.asarray(odometry, dtype=np.float64)
    th = np.radians(np.asarray(heading_deg, dtype=np.float64))
    f, left = odo[..., 0], odo[..., 1]
    return np.stack([f * np.sin(th) - left * np.cos(th), f * np.cos(th) + left * np.sin(th)], -1)


class PoseWorkspace:
    """Preallocated float32 buffers of the pose predict and estimate for ``n`` particles."""

    def __init__(self, n: int) -> None:
        self.n = int(n)
        m = 3 * self.n + (3 * self.n) % 2  # Box-Muller fills an even count
        self.noise, self.noise_work = np.empty(m, np.float32), np.empty(m, np.float32)
        self.rad, self.sin, self.cos = (np.empty(self.n, np.float32) for _ in range(3))
        self.disp = np.empty((self.n, 2), np.float32)


@dataclass(frozen=True)
class PoseMotionModel:
    """Body-frame odometry motion model over pose (the BRIEF's convention, ReWAG Section III).

    A particle at ``(x, theta)`` with odometry ``(f, l, dyaw)``::

        x'     = x + R(theta) (f + e_f, l + e_l),   e_f, e_l ~ N(0, s^2),
        theta' = theta + dyaw + e_theta,            e_theta ~ N(0, yaw_noise_deg^2)

    with ``s = noise_frac |(f, l)| + min_noise_m`` and ``R(theta) (f, l) = f (sin theta,
    cos theta) + l (-cos theta, sin theta)``: translate with the old heading, then turn. The
    translation noise is isotropic, so ``R(theta) (e_f, e_l)`` is ``N(0, s^2 I)`` in east/north
    whatever ``theta``: it is drawn there (the same distribution, one rotation fewer).

    Args:
        noise_frac: per-axis translation noise as a fraction of ``|(f, l)|`` (the paper: 0.02).
        yaw_noise_deg: standard deviation of the heading noise per step, degrees.
        min_noise_m: constant per-axis translation noise added to it, metres.
    """

    noise_frac: float = 0.02
    yaw_noise_deg: float = 1.0
    min_noise_m: float = 0.0

    def __post_init__(self) -> None:
        for name in ("noise_frac", "yaw_noise_deg", "min_noise_m"):
            v = getattr(self, name)
            if (
                isinstance(v, bool)
                or not isinstance(v, numbers.Real)
                or not (v >= 0 and math.isfinite(v))
            ):
                raise ValueError(f"PoseMotionModel.{name} must be a finite number >= 0; got {v!r}")

    def sigma_m(self, odometry: np.ndarray) -> float:
        """Per-axis translation noise (metres) of one odometry row (its first two values)."""
        u = np.asarray(odometry, dtype=np.float64).reshape(-1)
        return self.noise_frac * math.hypot(float(u[0]), float(u[1])) + self.min_noise_m

    def predict(
        self,
        particles_xy: np.ndarray,
        headings_deg: np.ndarray,
        odometry: np.ndarray,
        rng: np.random.Generator,
        work: PoseWorkspace | None = None,
    ) -> tuple[np.ndarray, np.ndarray]:
        """Move ``(N, 2)`` float32 east/north ``particles_xy`` and ``(N,)`` float32
        ``headings_deg`` in place by one ``(3,)`` odometry row; returns both.

        ``work``: a :class:`PoseWorkspace` of ``N`` (allocated when ``None``)."""
        f, left, dyaw = check_odometry(odometry)
        n = headings_deg.shape[0] if headings_deg.ndim == 1 else -1
        if particles_xy.dtype != np.float32 or particles_xy.shape != (n, 2):
            raise ValueError(
                "particles_xy must be (N, 2) float32 and headings_deg (N,) float32; got "
                f"{particles_xy.dtype} {particles_xy.shape} and {headings_deg.shape}"
            )
        if headings_deg.dtype != np.float32 or not particles_xy.flags.c_contiguous:
            raise ValueError("headings_deg must be float32 and particles_xy C-contiguous")
        w = work if work is not None and work.n == n else PoseWorkspace(n)
        z = particles_xy.view(np.complex64)[:, 0]
        # displacement e + i n = (sin t + i cos t)(f + i l): f sin - l cos, f cos + l sin
        np.multiply(headings_deg, _DEG, out=w.rad)
        d = w.disp.view(np.complex64)[:, 0]
        np.sin(w.rad, out=w.disp[:, 0])
        np.cos(w.rad, out=w.disp[:, 1])
        np.multiply(d, np.complex64(complex(f, left)), out=d)
        z += d
        s, sy = self.sigma_m((f, left)), self.yaw_noise_deg
        if s > 0 or sy > 0:
            standard_normal_f32(rng, w.noise, w.noise_work)
        if s > 0:
            e = w.noise[: 2 * n].view(np.complex64)
            e *= np.float32(s)
            z += e
        headings_deg += np.float32(dyaw)
        if sy > 0:
            e = w.noise[2 * n : 3 * n]
            e *= np.float32(sy)
            headings_deg += e
        wrap_deg(headings_deg, w.rad)
        return particles_xy, headings_deg
