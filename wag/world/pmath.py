"""Portable maths for the world generator: the same bits on every CPU.

numpy picks its transcendental kernels at run time by instruction set. On a CPU with AVX-512,
``np.exp`` and ``np.log`` in float64 run numpy's own AVX512F code, and ``np.power``,
``np.arctan2``, ``np.tan`` and friends run Intel's SVML (AVX512_SKX). Elsewhere they call the C
library, or numpy's AVX2 code. Each is accurate to a few ULP, but they are not the same ULP, so a
world rendered on an Intel Xeon differed from one rendered on an AMD EPYC without AVX-512 in a
few pixels: one grey level where a value sat on a rounding boundary (issue 25). BLAS kernels
(``np.dot``, ``@``, ``np.linalg.norm``) likewise sum in an order that depends on the CPU.

Everything here is built only from IEEE-754 operations that are correctly rounded on every
CPU and in every numpy SIMD path (``+ - * /``, ``sqrt``, ``rint``, ``floor``, comparisons,
``ldexp``/``frexp``), with a fixed order of evaluation (Horner's rule, no fused multiply-add:
numpy never fuses two ufunc calls). So the results are the same bits on any IEEE-754 machine,
whatever numpy dispatches to. They are accurate to about 2 ULP in float64 (checked against
``math`` in ``tests/test_pmath.py``); float32 inputs are computed in float64 and rounded once.

The world generator (``wag.world``) calls these instead of numpy's, and its sampled digests in
``data_manifest.yaml`` are checked under emulated older CPUs in ``.ci/run``. Scalars in, Python
floats out; arrays in, arrays of the input's float type out (float64 for integer input).

Not covered, deliberately: numpy's random ``Generator`` (PCG64 and its distributions are
integer and C-library code, the same on every CPU with FMA, which every x86-64-v3 CPU has) and
``scipy.ndimage``'s filters (plain C compiled for the baseline; only their kernels' ``exp`` was
CPU-dependent, so :func:`gaussian_filter` builds the kernel here).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

__all__ = [
    "arctan2",
    "cos",
    "exp",
    "gaussian_filter",
    "hypot",
    "log",
    "norm",
    "power",
    "resize",
    "sin",
    "sincos",
    "tan",
]

# fdlibm's split constants: the high parts have trailing zero bits, so n * HI is exact for
# the |n| the generator meets (below 2**20).
_LN2_HI = 6.93147180369123816490e-01
_LN2_LO = 1.90821492927058770002e-10
_INV_LN2 = 1.44269504088896338700e00
_PIO2_1 = 1.57079632673412561417e00  # first 33 bits of pi/2
_PIO2_2 = 6.07710050630396597660e-11  # next 33 bits
_PIO2_3 = 2.02226624879595063154e-21  # the rest
_INV_PIO2 = 6.36619772367581382433e-01
_PI = 3.14159265358979311600e00
_PI_LO = 1.2246467991473531772e-16  # pi - _PI
_PIO2 = 1.57079632679489655800e00
_PIO4 = 7.85398163397448278999e-01

_FACT = [1.0]
for _k in range(1, 24):
    _FACT.append(_FACT[-1] * _k)
#: Taylor coefficients: exp on |r| <= ln2/2 to r**15 (remainder < 2e-19)
_EXP_C = [1.0 / _FACT[k] for k in range(16)]
#: sin(r)/r and cos(r) in r**2 on |r| <= pi/4 (remainders below 1e-19)
_SIN_C = [(-1.0) ** k / _FACT[2 * k + 1] for k in range(10)]
_COS_C = [(-1.0) ** k / _FACT[2 * k] for k in range(11)]
#: atanh(s)/s in s**2 on |s| <= 3 - 2 sqrt(2) = 0.1716 (for log; remainder below 1e-19)
_ATANH_C = [1.0 / (2 * k + 1) for k in range(12)]
#: atan(u)/u in u**2 on |u| <= tan(pi/16) = 0.199 (remainder below 1e-19)
_ATAN_C = [(-1.0) ** k / (2 * k + 1) for k in range(14)]


def _scalar(*xs: Any) -> bool:
    """Plain Python numbers (``float``, ``int``, ``np.float64``): the scalar path, the same
    operations in the same order on Python floats (IEEE-754 doubles, no fused multiply-add), so
    the same bits as the array path at a fiftieth of its overhead."""
    return all(isinstance(x, (float, int)) and not isinstance(x, bool) for x in xs)


def _rint_s(v: float) -> float:
    """``np.rint``: half to even (as Python's ``round``), and the sign of a zero kept."""
    return math.copysign(float(round(v)), v)


def _horner_s(coef: list[float], t: float) -> float:
    p = coef[-1]
    for c in reversed(coef[:-1]):
        p = p * t + c
    return p


def _exp_s(x: float) -> float:
    if x != x:
        return x
    if x > 709.782712893384:
        return math.inf
    if x < -745.2:
        return 0.0
    n = _rint_s(min(max(x, -1100.0), 1100.0) * _INV_LN2)
    r = (x - n * _LN2_HI) - n * _LN2_LO
    p = _horner_s(_EXP_C, r)
    h = math.floor(n * 0.5)
    return math.ldexp(math.ldexp(p, h), int(n - h))


def _log_s(x: float) -> float:
    if x != x:
        return x
    if x < 0:
        return math.nan
    if x == 0:
        return -math.inf
    if x == math.inf:
        return math.inf
    m, e = math.frexp(x)
    if m < 0.70710678118654752440:
        m, e = m + m, e - 1
    e = float(e)
    f = m - 1.0
    s = f / (2.0 + f)
    lm = 2.0 * s * _horner_s(_ATANH_C, s * s)
    return e * _LN2_HI + (lm + e * _LN2_LO)


def _sincos_s(x: float) -> tuple[float, float]:
    if not math.isfinite(x):
        return math.nan, math.nan
    n = _rint_s(x * _INV_PIO2)
    r = ((x - n * _PIO2_1) - n * _PIO2_2) - n * _PIO2_3
    z = r * r
    sr, cr = r * _horner_s(_SIN_C, z), _horner_s(_COS_C, z)
    return ((sr, cr), (cr, -sr), (-sr, -cr), (-cr, sr))[int(n % 4.0)]


def _atan2_s(y: float, x: float) -> float:
    if y != y or x != x:
        return math.nan
    ay, ax = abs(y), abs(x)
    big, small = max(ay, ax), min(ay, ax)
    t = small / big if big > 0 else 0.0
    u = t / (1.0 + math.sqrt(1.0 + t * t))
    u = u / (1.0 + math.sqrt(1.0 + u * u))
    a = 4.0 * (u * _horner_s(_ATAN_C, u * u))
    if ay > ax:
        a = (_PIO2 - a) + 0.5 * _PI_LO
    if math.copysign(1.0, x) < 0:
        a = (_PI - a) + _PI_LO
    if math.copysign(1.0, y) < 0:
        a = -a
    if ay == 0 and math.copysign(1.0, x) > 0:
        a = math.copysign(0.0, y)
    return a


def _hypot_s(x: float, y: float) -> float:
    ax, ay = abs(x), abs(y)
    if math.isinf(ax) or math.isinf(ay):
        return math.inf
    if ax != ax or ay != ay:
        return math.nan
    big, small = max(ax, ay), min(ax, ay)
    q = small / big if big > 0 else 0.0
    return big * math.sqrt(1.0 + q * q)


def _in(x: Any) -> tuple[np.ndarray, Any, bool]:
    """``x`` as a float64 array, the float type to return, and whether it was a scalar."""
    a = np.asarray(x)
    scalar = a.ndim == 0 and not isinstance(x, np.ndarray)
    out_dtype = a.dtype if a.dtype in (np.float32, np.float16) else np.float64
    return a.astype(np.float64), out_dtype, scalar


def _out(y: np.ndarray, dtype: Any, scalar: bool) -> Any:
    if scalar:
        return float(y) if dtype == np.float64 else dtype.type(y)
    return y.astype(dtype, copy=False)


def _horner(coef: list[float], t: np.ndarray) -> np.ndarray:
    p = np.full_like(t, coef[-1])
    for c in reversed(coef[:-1]):
        p *= t
        p += c
    return p


def _exp64(x: np.ndarray) -> np.ndarray:
    with np.errstate(over="ignore", invalid="ignore"):
        n = np.rint(np.clip(x, -1100.0, 1100.0) * _INV_LN2)
        r = (x - n * _LN2_HI) - n * _LN2_LO
        p = _horner(_EXP_C, r)
        # ldexp in two halves, so 2**n never overflows before a subnormal result
        h = np.floor(n * 0.5)
        y = np.ldexp(np.ldexp(p, h.astype(np.int32)), (n - h).astype(np.int32))
    y = np.where(x > 709.782712893384, np.inf, y)
    y = np.where(x < -745.2, 0.0, y)
    return np.where(np.isnan(x), x, y)


def exp(x: Any) -> Any:
    """``e**x``, the same bits on every CPU (about 1 ULP)."""
    if _scalar(x):
        return _exp_s(float(x))
    a, dt, s = _in(x)
    return _out(_exp64(a), dt, s)


def _log64(x: np.ndarray) -> np.ndarray:
    with np.errstate(divide="ignore", invalid="ignore"):
        m, e = np.frexp(np.where(x > 0, x, 1.0))  # m in [0.5, 1)
        small = m < 0.70710678118654752440
        m = np.where(small, m + m, m)  # [0.707, 1.414)
        e = (e - small).astype(np.float64)
        f = m - 1.0  # exact (Sterbenz)
        s = f / (2.0 + f)
        z = s * s
        lm = 2.0 * s * _horner(_ATANH_C, z)
        y = e * _LN2_HI + (lm + e * _LN2_LO)
    y = np.where(x == 0, -np.inf, y)
    y = np.where(x < 0, np.nan, y)
    y = np.where(np.isposinf(x), np.inf, y)
    return np.where(np.isnan(x), x, y)


def log(x: Any) -> Any:
    """Natural logarithm, the same bits on every CPU (about 1 ULP)."""
    if _scalar(x):
        return _log_s(float(x))
    a, dt, s = _in(x)
    return _out(_log64(a), dt, s)


def _reduce(x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``x = n pi/2 + r`` with ``|r| <= pi/4`` (Cody-Waite in three parts); ``n mod 4``."""
    n = np.rint(x * _INV_PIO2)
    r = ((x - n * _PIO2_1) - n * _PIO2_2) - n * _PIO2_3
    q = np.mod(n, 4.0).astype(np.int8)
    return r, q


def _sincos64(x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    fin = np.isfinite(x)
    r, q = _reduce(np.where(fin, x, 0.0))
    z = r * r
    sr = r * _horner(_SIN_C, z)
    cr = _horner(_COS_C, z)
    sn = np.choose(q, [sr, cr, -sr, -cr])
    cs = np.choose(q, [cr, -sr, -cr, sr])
    return np.where(fin, sn, np.nan), np.where(fin, cs, np.nan)


def sincos(x: Any) -> tuple[Any, Any]:
    """``(sin x, cos x)`` from one argument reduction, the same bits on every CPU."""
    if _scalar(x):
        return _sincos_s(float(x))
    a, dt, s = _in(x)
    sn, cs = _sincos64(a)
    return _out(sn, dt, s), _out(cs, dt, s)


def sin(x: Any) -> Any:
    """Sine, the same bits on every CPU (about 1 ULP for ``|x| < 1e6``)."""
    return sincos(x)[0]


def cos(x: Any) -> Any:
    """Cosine, the same bits on every CPU (about 1 ULP for ``|x| < 1e6``)."""
    return sincos(x)[1]


def tan(x: Any) -> Any:
    """Tangent as ``sin / cos`` of one reduction, the same bits on every CPU (about 2 ULP)."""
    if _scalar(x):
        sn, cs = _sincos_s(float(x))
        return sn / cs if cs != 0 else math.copysign(math.inf, sn)
    a, dt, s = _in(x)
    sn, cs = _sincos64(a)
    with np.errstate(divide="ignore", invalid="ignore"):
        return _out(sn / cs, dt, s)


def _atan01(t: np.ndarray) -> np.ndarray:
    """``atan(t)`` for ``t`` in ``[0, 1]``: two half-angle steps
    (``atan t = 2 atan(t / (1 + sqrt(1 + t^2)))``), then the series on ``|u| <= tan(pi/16)``."""
    u = t / (1.0 + np.sqrt(1.0 + t * t))
    u = u / (1.0 + np.sqrt(1.0 + u * u))
    return 4.0 * (u * _horner(_ATAN_C, u * u))


def arctan2(y: Any, x: Any) -> Any:
    """``atan2(y, x)`` in ``[-pi, pi]`` with C99's signs and zeros for finite inputs, the same
    bits on every CPU (about 2 ULP)."""
    if _scalar(y, x):
        return _atan2_s(float(y), float(x))
    ya, dty, sy = _in(y)
    xa, dtx, sx = _in(x)
    dt = np.result_type(dty, dtx)
    ya, xa = np.broadcast_arrays(ya, xa)
    ay, ax = np.abs(ya), np.abs(xa)
    big, small = np.maximum(ay, ax), np.minimum(ay, ax)
    with np.errstate(divide="ignore", invalid="ignore"):
        t = np.where(big > 0, small / np.where(big > 0, big, 1.0), 0.0)
    a = _atan01(t)
    a = np.where(ay > ax, (_PIO2 - a) + 0.5 * _PI_LO, a)  # atan(big/small) = pi/2 - atan(t)
    a = np.where(np.signbit(xa), (_PI - a) + _PI_LO, a)
    a = np.where(np.signbit(ya), -a, a)
    a = np.where((ay == 0) & ~np.signbit(xa), np.where(np.signbit(ya), -0.0, 0.0), a)
    a = np.where(np.isnan(ya) | np.isnan(xa), np.nan, a)
    return _out(a, dt, sy and sx)


def hypot(x: Any, y: Any) -> Any:
    """``sqrt(x^2 + y^2)``, scaled so it neither overflows nor underflows, the same bits on
    every CPU (about 1 ULP)."""
    if _scalar(x, y):
        return _hypot_s(float(x), float(y))
    xa, dtx, sx = _in(x)
    ya, dty, sy = _in(y)
    dt = np.result_type(dtx, dty)
    ax, ay = np.abs(xa), np.abs(ya)
    big, small = np.maximum(ax, ay), np.minimum(ax, ay)
    with np.errstate(divide="ignore", invalid="ignore"):
        q = np.where(big > 0, small / np.where(big > 0, big, 1.0), 0.0)
        h = big * np.sqrt(1.0 + q * q)
    h = np.where(np.isinf(ax) | np.isinf(ay), np.inf, h)
    return _out(h, dt, sx and sy)


def power(x: Any, p: float) -> Any:
    """``x**p`` for ``x >= 0`` as ``exp(p log x)`` (``0**p = 0`` for ``p > 0``), the same bits
    on every CPU (a few ULP in float64; float32 results are correctly rounded almost always)."""
    if _scalar(x):
        x = float(x)
        if x < 0:
            raise ValueError("pmath.power takes x >= 0 only")
        if p == 0 or x == 1.0:
            return 1.0
        return _exp_s(float(p) * _log_s(x))
    a, dt, s = _in(x)
    if np.any(a < 0):
        raise ValueError("pmath.power takes x >= 0 only")
    with np.errstate(divide="ignore", invalid="ignore"):
        y = _exp64(float(p) * _log64(a))
    y = np.where(a == 1.0, 1.0, y)
    if p == 0:
        y = np.ones_like(a)
    return _out(y, dt, s)


def norm(v: Any, axis: int | None = None, keepdims: bool = False) -> Any:
    """Euclidean norm ``sqrt(sum(v**2))`` with numpy's pairwise sum (no BLAS, whose order of
    summation depends on the CPU)."""
    a = np.asarray(v, np.float64)
    r = np.sqrt(np.sum(a * a, axis=axis, keepdims=keepdims))
    return float(r) if np.ndim(r) == 0 else r


# ---------------------------------------------------------------------------------------------
# Filters: scipy.ndimage's correlation with kernels built here
# ---------------------------------------------------------------------------------------------


def gaussian_kernel1d(sigma: float, radius: int) -> np.ndarray:
    """scipy.ndimage's order-0 Gaussian kernel (``exp(-x^2 / 2 sigma^2)``, normalised), with
    this module's :func:`exp`."""
    x = np.arange(-radius, radius + 1)
    phi = _exp64(-0.5 / (sigma * sigma) * x**2)
    return phi / phi.sum()


def gaussian_filter(
    image: np.ndarray,
    sigma: Any,
    mode: str = "nearest",
    cval: float = 0.0,
    truncate: float = 4.0,
) -> np.ndarray:
    """``scipy.ndimage.gaussian_filter`` (order 0) with a portable kernel: the same axes, radius
    (``int(truncate * sigma + 0.5)``), boundary modes and correlation, so only the kernel's
    ``exp`` differs (and only by ULPs)."""
    from scipy import ndimage as ndi

    image = np.asarray(image)
    sig = np.broadcast_to(np.asarray(sigma, np.float64), (image.ndim,))
    out = np.array(image, copy=True)
    for axis, sd in enumerate(sig):
        if sd > 1e-15:
            w = gaussian_kernel1d(float(sd), int(float(truncate) * float(sd) + 0.5))
            out = ndi.correlate1d(out, w[::-1], axis=axis, mode=mode, cval=cval)
    return out


def gaussian(image: np.ndarray, sigma: float, mode: str = "nearest") -> np.ndarray:
    """``skimage.filters.gaussian`` of a float64 image (no channel axis) with a portable
    kernel; ``mode`` is scipy.ndimage's."""
    a = np.asarray(image)
    if a.dtype != np.float64:
        raise TypeError("pmath.gaussian takes a float64 image")
    return gaussian_filter(a, sigma, mode=mode)


#: skimage.transform's boundary modes (np.pad's names) -> scipy.ndimage's
_NDI_MODE = {
    "constant": "constant",
    "edge": "nearest",
    "symmetric": "reflect",
    "reflect": "mirror",
    "wrap": "wrap",
}


def resize(
    image: np.ndarray, output_shape: tuple[int, ...], order: int = 1, mode: str = "reflect"
) -> np.ndarray:
    """``skimage.transform.resize(image, output_shape, order, mode, anti_aliasing=True,
    preserve_range=True)`` with a portable anti-aliasing kernel.

    skimage filters with ``sigma = max(0, (factor - 1) / 2)`` per axis, then calls
    ``scipy.ndimage.zoom``; here the filter is :func:`gaussian_filter` and skimage does the
    rest (with ``anti_aliasing=False``). Its clipping to the input's range is the same: the
    filtered image lies within the input's range, and linear interpolation within the
    filtered one's.
    """
    from skimage.transform import resize as sk_resize

    img = np.asarray(image)
    out_shape = tuple(int(s) for s in output_shape)
    if len(out_shape) == img.ndim - 1:
        out_shape = out_shape + (img.shape[-1],)
    if img.dtype not in (np.float32, np.float64):
        img = img.astype(np.float64)
    factors = np.divide(img.shape, out_shape)
    if np.any(factors > 1):
        sigma = np.maximum(0.0, (factors - 1.0) / 2.0)
        img = gaussian_filter(img, sigma, mode=_NDI_MODE[mode])
    return sk_resize(
        img, out_shape, order=order, mode=mode, anti_aliasing=False, preserve_range=True
    )
