"""Lattice operations of the grid filter (pure numpy / scipy, no state): the discrete
Gaussian kernel, moves by whole cells, and the move-plus-noise convolution of a 2-D array, direct
or by FFT. Arrays are ``(rows, cols)`` float64, row 0 north; moves are in cells (``down`` rows
south, ``right`` columns east); what ends off the array is dropped.
"""

from __future__ import annotations

import math

import numpy as np
import scipy.fft as sfft
import scipy.ndimage as ndi
import scipy.sparse as sp
from scipy.special import ive

#: Mass the discrete Gaussian kernel may drop in its two tails before it is renormalised: 1e-8,
#: below the particle filter's own cut (its Box-Muller draws never pass 5.77 sigma, a tail of
#: 6e-8); the variance is then exact to 2e-6 (relative) at the odometry noise of a 15 m cell.
KERNEL_TAIL = 1e-8
#: ``conv="auto"`` convolves directly up to this many kernel taps, by FFT beyond.
DIRECT_MAX_TAPS = 41


def discrete_gaussian(variance: float, tail: float = KERNEL_TAIL) -> np.ndarray:
    """``(2w + 1,)`` float64 kernel ``T(n; t) = exp(-t) I_n(t)``, ``n = -w..w``, for a variance
    ``t`` in cells^2: the smallest ``w`` whose two tails hold under ``tail``, renormalised to
    sum 1 (``[1.0]`` for ``t = 0``). The variance the cut tails held goes back to the outermost
    pair (from the centre), so the mean is 0 and the variance ``t`` exactly, to rounding."""
    t = float(variance)
    if not (t >= 0 and math.isfinite(t)):
        raise ValueError(f"variance must be a finite number of cells^2 >= 0; got {variance!r}")
    if t == 0:
        return np.ones(1)
    half = ive(np.arange(int(math.ceil(10.0 * math.sqrt(t) + 12))), t)  # T(0), T(1), ...
    beyond = 2.0 * np.cumsum(half[::-1])[::-1]  # beyond[n]: the two tails from n outwards
    w = max(1, int(np.argmax(np.append(beyond[1:], 0.0) < tail)))
    k = np.concatenate([half[w:0:-1], half[: w + 1]])
    k /= k.sum()
    d = (t - float(k @ np.arange(-w, w + 1) ** 2)) / (2 * w * w)  # a few 1e-8 of the tails
    k[0] += d
    k[-1] += d
    k[w] -= 2 * d
    return k


def discrete_gaussian_at(offsets: np.ndarray, variance: float) -> np.ndarray:
    """``T(n; t)`` at integer ``offsets`` (any shape), untruncated (``t = 0``: a unit impulse)."""
    n = np.abs(np.asarray(offsets, dtype=np.float64))
    return (n == 0).astype(np.float64) if variance == 0 else ive(n, float(variance))


def place(a: np.ndarray, out: np.ndarray, top: int, left: int) -> np.ndarray:
    """``out`` = zeros with ``a`` written so that ``a[0, 0]`` lands on ``out[top, left]``; what
    falls outside ``out`` is dropped. ``out`` may be larger than ``a``."""
    (rows, cols), (out_rows, out_cols) = a.shape, out.shape
    r0, r1 = min(max(top, 0), out_rows), max(min(top + rows, out_rows), 0)
    c0, c1 = min(max(left, 0), out_cols), max(min(left + cols, out_cols), 0)
    if r0 >= r1 or c0 >= c1:
        out.fill(0.0)
        return out
    out[:r0], out[r1:], out[r0:r1, :c0], out[r0:r1, c1:] = 0.0, 0.0, 0.0, 0.0
    out[r0:r1, c0:c1] = a[r0 - top : r1 - top, c0 - left : c1 - left]
    return out


def band_matrix(kernel: np.ndarray, n: int, down: int = 0) -> sp.csr_matrix:
    """``(n, n)`` CSR matrix ``B``: ``(B a)[i] = sum_e kernel[w + e] a[i - down - e]`` (zero
    outside ``[0, n)``): a move of ``down`` rows and the symmetric ``kernel``'s noise in one
    product, cache-friendly on row-major arrays."""
    w = len(kernel) // 2
    e = np.arange(w, -w - 1, -1)  # columns i - down - e in increasing order, as CSR wants
    cols = np.arange(n)[:, None] - down - e[None, :]
    ok = (cols >= 0) & (cols < n)
    values = np.broadcast_to(np.asarray(kernel, dtype=np.float64)[w + e], cols.shape)
    indptr = np.zeros(n + 1, dtype=np.int64)
    np.cumsum(ok.sum(axis=1), out=indptr[1:])
    return sp.csr_matrix((values[ok], cols[ok], indptr), shape=(n, n))


def convolve_direct(
    a: np.ndarray,
    kernel: np.ndarray,
    down: int,
    right: int,
    out: np.ndarray,
    work: tuple[np.ndarray, np.ndarray] | None = None,
) -> np.ndarray:
    """``out`` = ``a`` moved ``down`` rows and ``right`` columns and convolved with the
    symmetric ``kernel`` on both axes; what ends off the array is dropped after the noise (as a
    particle's move is checked against the map once it is made, noise included).

    Rows: one banded sparse product does the move and the noise. Columns: the moved array sits
    in a zero-padded one ``w`` columns wider each side (mass moved up to ``w`` cells off the map
    can still come back), convolved with :func:`scipy.ndimage.correlate1d`. ``work``: two
    ``(rows, cols + 2 w)`` float64 buffers (allocated when ``None``)."""
    w = len(kernel) // 2
    rows = band_matrix(kernel, a.shape[0], down) @ a
    shape = (a.shape[0], a.shape[1] + 2 * w)
    z, z2 = work if work is not None else (np.empty(shape), np.empty(shape))
    place(rows, z, 0, w + right)
    ndi.correlate1d(z, kernel, axis=1, output=z2, mode="constant")
    out[:] = z2[:, w : w + a.shape[1]]
    return out


def convolve_fft(
    a: np.ndarray,
    kernel: np.ndarray,
    down: int,
    right: int,
    out: np.ndarray,
    workers: int | None = None,
) -> np.ndarray:
    """As :func:`convolve_direct`, by a zero-padded real FFT (values below about 1e-16 of the
    largest become rounding noise, clipped at 0); ``workers``: :mod:`scipy.fft` threads."""
    w = len(kernel) // 2
    z = np.zeros((a.shape[0] + 2 * w, a.shape[1] + 2 * w))
    place(a, z, w + down, w + right)
    shape = tuple(sfft.next_fast_len(m, real=True) for m in z.shape)

    def spectrum(m: int, real: bool) -> np.ndarray:
        kk = np.zeros(m)
        kk[np.arange(-w, w + 1) % m] = kernel
        return (sfft.rfft(kk) if real else sfft.fft(kk)).real  # symmetric: real spectrum

    f = sfft.rfft2(z, s=shape, workers=workers)
    f *= spectrum(shape[0], False)[:, None] * spectrum(shape[1], True)[None, :]
    full = sfft.irfft2(f, s=shape, workers=workers)
    return np.maximum(full[w : w + a.shape[0], w : w + a.shape[1]], 0.0, out=out)
