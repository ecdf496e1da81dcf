"""Motion model of the particle filter: odometry plus Gaussian noise proportional to its length.

The paper (Section RESULTS) simulates odometry as the true displacement plus noise proportional
to the displacement: 2 % in Chicago, 5 % in Singapore. The filter propagates every particle with
the measured odometry and noise of the same size::

    x_k <- x_k + u_t + e_k,    e_k ~ N(0, s_t^2 I_2),    s_t = noise_frac * |u_t| + min_noise_m

``s_t`` is the standard deviation **per axis** (east and north), in metres.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

_TWO_PI = np.float32(2.0 * math.pi)


def standard_normal_f32(
    rng: np.random.Generator, out: np.ndarray, work: np.ndarray | None = None
) -> np.ndarray:
    """Fill ``out`` (float32, C-contiguous, even size) with standard normal draws (Box-Muller).

    About three times faster than ``rng.standard_normal(out=..., dtype=np.float32)`` on the
    project's CPU because numpy vectorises float32 ``log``, ``sin`` and ``cos``. The uniforms are
    24-bit (``k / 2^24``), so the radius is bounded by ``sqrt(2 * 24 ln 2) = 5.77``: draws beyond
    5.77 standard deviations (probability 6e-8 in radius) do not occur. ``work`` is an optional
    float32 buffer of ``out.size`` elements.
    """
    if out.dtype != np.float32 or not out.flags.c_contiguous or out.size % 2:
        raise ValueError(
            f"out must be a C-contiguous float32 array of even size; got {out.dtype}, {out.shape}"
        )
    flat = out.reshape(-1)
    h = flat.size // 2
    u = work.reshape(-1) if work is not None else np.empty(flat.size, dtype=np.float32)
    # 24-bit uniforms k / 2^24 from the generator's raw 64-bit words (two per word): exact in
    # float32 and faster than rng.random(dtype=float32)
    raw = rng.bit_generator.random_raw(flat.size // 2 + flat.size % 2).view(np.uint32)[: flat.size]
    np.right_shift(raw, np.uint32(8), out=raw)
    np.copyto(u, raw, casting="unsafe")
    np.multiply(u, np.float32(2.0**-24), out=u)
    r, a = u[:h], u[h:]
    np.subtract(np.float32(1.0), r, out=r)  # (0, 1]: log is finite
    np.log(r, out=r)
    np.multiply(r, np.float32(-2.0), out=r)
    np.sqrt(r, out=r)
    np.multiply(a, _TWO_PI, out=a)
    np.cos(a, out=flat[:h])
    np.sin(a, out=flat[h:])
    np.multiply(flat[:h], r, out=flat[:h])
    np.multiply(flat[h:], r, out=flat[h:])
    return out


@dataclass(frozen=True)
class MotionModel:
    """Odometry motion model with noise proportional to the odometry length.

    Args:
        noise_frac: per-axis noise standard deviation as a fraction of ``|odometry|`` (the paper:
            0.02 Chicago, 0.05 Singapore).
        min_noise_m: constant per-axis standard deviation added to it, metres (0 in the paper).
    """

    noise_frac: float = 0.02
    min_noise_m: float = 0.0

    def __post_init__(self) -> None:
        if not (self.noise_frac >= 0 and math.isfinite(self.noise_frac)):
            raise ValueError(
                f"MotionModel.noise_frac must be a finite number >= 0; got {self.noise_frac}"
            )
        if not (self.min_noise_m >= 0 and math.isfinite(self.min_noise_m)):
            raise ValueError(
                f"MotionModel.min_noise_m must be a finite number >= 0; got {self.min_noise_m}"
            )

    def sigma_m(self, odometry_xy: np.ndarray) -> float:
        """Per-axis noise standard deviation in metres for one odometry vector ``(2,)``."""
        u = np.asarray(odometry_xy, dtype=np.float64)
        return self.noise_frac * math.hypot(float(u[0]), float(u[1])) + self.min_noise_m

    def predict(
        self,
        particles_xy: np.ndarray,
        odometry_xy: np.ndarray,
        rng: np.random.Generator,
        noise: np.ndarray | None = None,
        work: np.ndarray | None = None,
    ) -> np.ndarray:
        """Move ``particles_xy`` ``(N, 2) float32`` (east/north metres) in place and return it.

        ``noise`` and ``work`` are optional preallocated ``(N, 2) float32`` buffers.
        """
        u = np.asarray(odometry_xy, dtype=np.float64).reshape(-1)
        if u.shape != (2,) or not np.all(np.isfinite(u)):
            raise ValueError(
                "odometry_xy must be a finite (2,) east/north displacement in metres; "
                f"got {odometry_xy!r}"
            )
        if particles_xy.dtype != np.float32 or particles_xy.ndim != 2 or particles_xy.shape[1] != 2:
            raise ValueError(
                "particles_xy must be (N, 2) float32; "
                f"got {particles_xy.dtype} {particles_xy.shape}"
            )
        s = self.sigma_m(u)
        if s > 0:
            if noise is None:
                noise = np.empty_like(particles_xy)
            standard_normal_f32(rng, noise, work)
            np.multiply(noise, np.float32(s), out=noise)
            particles_xy += noise
        # adding a (2,) vector by broadcasting runs an inner loop of length 2 (20 times slower);
        # viewed as complex64 the (N, 2) float32 array takes one contiguous scalar add
        if particles_xy.flags.c_contiguous:
            particles_xy.view(np.complex64)[:, 0] += np.complex64(complex(u[0], u[1]))
        else:
            particles_xy += u.astype(np.float32)
        return particles_xy
