"""Similarity of a query embedding against the tile embeddings (one GEMV per step).

Embeddings are L2-normalised, so the dot product is the cosine similarity the measurement models
use. :class:`TileEmbeddings` stores the ``(n_tiles, D)`` matrix in one of three dtypes:

* ``float32``: MKL's matrix-vector product, exact to float32 rounding. The matrix is stored
  transposed, ``(D, n_tiles)`` (``layout="columns"``), so the product streams it as ``D``
  scaled row additions. On an AMD EPYC without AVX-512 that runs at the memory read bound
  (1.77 ms against a 1.93 ms read of Chicago's 32 MB, one thread), where the
  ``(n_tiles, D)`` dot-product form runs at 2.3 times it (4.45 ms; MKL takes a generic code
  path for it on non-Intel CPUs). Above 4 GiB the matrix keeps its rows (``layout="rows"``):
  the transposed copy would double the memory of a country's tile embeddings;
* ``bfloat16``: half the bytes; ``torch.mv`` in bfloat16 (float32 accumulation, result rounded
  to bfloat16: about 3 significant digits, a step of 0.004 near a similarity of 1);
* ``int8``: a quarter of the bytes, symmetric quantisation with one scale per tile row
  (``scale="row"``) or one for the matrix (``scale="global"``). The product runs in fbgemm's
  dynamically quantised linear kernel (the query is quantised to 8 bits per call, the output is
  float32), or in a chunked dequantise-and-multiply (exact to float32 rounding, slower).

**The int8 kernel is checked once, when the tiles are stored.** fbgemm multiplies the unsigned
8-bit query by the signed 8-bit tiles. Without AVX-512 VNNI it sums each pair of products in a
saturating int16 (``vpmaddubsw``): 2 x 255 x 127 overflows, and on unit vectors of D = 128 the
similarities come out wrong by up to 0.1, a whole measurement sigma. With ``reduce_range`` the
query has 7 bits (2 x 127 x 127 fits) at twice the query rounding. So the constructor runs
(1) a probe that saturates for sure (tile rows of +-127, queries quantised to 255 in pairs) and
(2) a sample of the real rows with seeded random and tile-row queries, both against the exact
float64 product with the stored matrix, and takes the first kernel whose error stays within the
rigorous bound of its query rounding: ``fbgemm`` (8-bit query), ``fbgemm-reduced`` (7-bit), else
``dequant``. :attr:`TileEmbeddings.kernel` says which ran; :attr:`TileEmbeddings.kernel_error`
is its measured error. The bound for a query ``q`` and a stored row ``w``: half the query step
(``(max(q, 0) - min(q, 0)) / 255``, or ``/ 127``) times ``sum |w_i|``, plus float32 rounding.

The benchmark (``benchmarks/bench_filter.py``) measures each dtype against the memory read bound
and its effect on localization accuracy, and prints the int8 kernel and its error. On the
synthetic embedding world (Chicago grid, D = 128, top-1 retrieval 20 %, 150 steps, 100k
particles), measured on a CPU with AVX-512 VNNI (kernel ``fbgemm``), all four storages gave the
same average and final error within 0.5 m (similarity errors: bfloat16 <= 0.002, int8 per-row
<= 0.006, global <= 0.008, against a measurement sigma of 0.1), so ``int8`` with per-row scales
is the recommended storage for speed and memory (a quarter of float32's bytes, about 3 times
faster); ``float32`` stays the default because it is exact. Threads: the kernels use torch's
intra-op pool; set ``torch.set_num_threads`` in the caller (the filter itself is single-threaded
numpy).
"""

from __future__ import annotations

import warnings
from typing import Any

import numpy as np
import torch

STORAGE_DTYPES = ("float32", "bfloat16", "int8")
INT8_SCALES = ("row", "global")
KERNELS = ("auto", "fbgemm", "dequant")
LAYOUTS = ("auto", "columns", "rows")
#: float32 tile embeddings up to this size are stored transposed (``layout="auto"``)
COLUMNS_MAX_BYTES = 4 << 30
_CHUNK = 8192
_CHECK_SEED = 0  # the build-time kernel check's queries and row sample (deterministic)
_CHECK_ROWS = 16384  # real rows compared per check (all of them when there are fewer)
_U32 = 2.0**-24  # float32 unit roundoff
# what a missing or broken quantized backend raises when the kernel is built or run
_BACKEND_ERRORS = (RuntimeError, AttributeError, NotImplementedError)


def _quantized_ops_available() -> bool:
    try:
        return hasattr(torch.ops.quantized, "linear_dynamic") and hasattr(
            torch.ops.quantized, "linear_prepack"
        )
    except Exception:  # pragma: no cover - depends on the torch build
        return False


def _linear_dynamic(q2: torch.Tensor, packed: Any, reduce_range: bool) -> torch.Tensor:
    """fbgemm's product ``(T, D) float32 query x prepacked int8 (rows, D) -> (T, rows) float32``.

    The one call of the quantized operator (the build-time check and the hot path both go
    through it; the tests replace it with emulated kernels).
    """
    return torch.ops.quantized.linear_dynamic(q2, packed, reduce_range)


def _prepack(m: torch.Tensor, scale: float) -> Any:
    """Prepack an ``(rows, D) int8`` matrix with one per-tensor ``scale`` for fbgemm."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # quantized tensor constructors warn about a removal
        wq = torch._make_per_tensor_quantized_tensor(m, scale, 0)
        return torch.ops.quantized.linear_prepack(wq, None)


#: fbgemm's prepack crashes (SIGSEGV, torch 2.13) on an int8 matrix of about 2^29 elements or
#: more (4M tiles of D = 128), so the tiles are packed in blocks of rows of at most this many
#: elements and the blocks' products concatenated: the query is quantised from itself alone, so
#: every block sees the same 8-bit query and the result equals one product.
_PACK_ELEMENTS = 1 << 27


def _prepack_blocks(m: torch.Tensor, scale: float) -> list[Any]:
    """:func:`_prepack` of ``m`` in blocks of rows of at most :data:`_PACK_ELEMENTS`."""
    rows = max(1, _PACK_ELEMENTS // max(1, m.shape[1]))
    return [_prepack(m[i : i + rows], scale) for i in range(0, m.shape[0], rows)]


def _blocked_product(q2: torch.Tensor, packs: list[Any], reduce_range: bool) -> torch.Tensor:
    """``(T, D)`` query x the row blocks of :func:`_prepack_blocks` -> ``(T, rows)`` float32."""
    if len(packs) == 1:
        return _linear_dynamic(q2, packs[0], reduce_range)
    return torch.cat([_linear_dynamic(q2, p, reduce_range) for p in packs], dim=1)


def _query_step(q2: np.ndarray, reduce_range: bool) -> float:
    """Step of the dynamic kernel's query quantisation for one call on the ``(T, D)`` batch.

    The batch's range widened to contain 0, over 255 levels (127 with ``reduce_range``): every
    element is rounded to the nearest level, so it moves by at most half this step.
    """
    lo, hi = min(float(q2.min()), 0.0), max(float(q2.max()), 0.0)
    return (hi - lo) / (127.0 if reduce_range else 255.0)


def _probe(dim: int) -> tuple[np.ndarray, np.ndarray]:
    """Inputs on which a kernel that sums pairs of u8 x s8 products in int16 saturates for sure.

    Returns ``(queries (3, dim) float32, rows (8, dim) int8)``. The all-ones query quantises to
    255 everywhere, ``(1, 1, -0.5, -0.5, ...)`` to pairs of 255 and of 0 (no rounding in
    either), and rows of +127 or -127 make every 255-pair 2 x 255 x 127 = 64,770 > 32,767 in
    magnitude. A 7-bit query cannot overflow: 2 x 127 x 127 = 32,258. The random query and
    rows are seeded.
    """
    rng = np.random.default_rng(_CHECK_SEED)
    pairs = np.where(np.arange(dim) % 4 < 2, 1.0, -0.5)
    queries = np.stack([np.ones(dim), pairs, rng.standard_normal(dim)]).astype(np.float32)
    alt = np.where(np.arange(dim) % 2 == 0, 127, -127)
    rows = np.vstack(
        [np.full(dim, 127), np.full(dim, -127), alt, -alt, rng.integers(-127, 128, (4, dim))]
    )
    return queries, rows.astype(np.int8)


def _check_queries(m: torch.Tensor, scales: torch.Tensor) -> tuple[np.ndarray, np.ndarray]:
    """Seeded check inputs on the stored tiles: ``(queries (8, D) float32, row indices)``.

    Four stored rows used as queries (a query aligned with a row gives the largest products)
    and four random unit vectors; the rows compared are up to ``_CHECK_ROWS`` of the stored ones,
    the query rows included.
    """
    rng = np.random.default_rng(_CHECK_SEED)
    n, dim = m.shape
    own = np.sort(rng.choice(n, size=min(4, n), replace=False))
    w = m[torch.from_numpy(own)].to(torch.float64) * scales[torch.from_numpy(own), None]
    g = rng.standard_normal((4, dim))
    q = np.vstack([w.numpy(), g])
    q = (q / np.linalg.norm(q, axis=1, keepdims=True)).astype(np.float32)
    if n <= _CHECK_ROWS:
        return q, np.arange(n)
    rows = np.union1d(rng.choice(n, size=_CHECK_ROWS, replace=False), own)
    return q, rows


def _max_error(
    run: Any, queries: np.ndarray, m: np.ndarray, scales: np.ndarray, rows: np.ndarray, rr: bool
) -> tuple[float, float]:
    """``run`` against the exact float64 product with the stored rows: ``(max |error|, max
    error / bound)`` over each query alone and all of them in one batch.

    ``run(q2)`` maps a ``(T, D) float32`` tensor to ``(T, rows) float32``; ``m`` is the
    ``(rows, D) int8`` matrix, ``scales`` its ``(rows,)`` float32 scales, ``rows`` the
    indices compared. The bound per query ``t`` and row ``j`` is ``step_t / 2 * sum_i |w_ji|``
    (the query rounding, with ``step`` from :func:`_query_step`; 0 for ``rr=None``, the exact
    dequantising kernel) plus ``2 (D + 8) u (|q_t| + step_t sqrt(D) / 2) |w_j|``, the float32
    rounding of both paths (``u = 2**-24``).
    """
    w = m[rows].astype(np.float64) * scales[rows, None].astype(np.float64)
    l1, l2 = np.abs(w).sum(axis=1), np.linalg.norm(w, axis=1)
    dim = m.shape[1]
    err_max, ratio_max = 0.0, 0.0
    for q in [queries[i : i + 1] for i in range(len(queries))] + [queries]:
        with torch.no_grad():
            got = run(torch.from_numpy(np.ascontiguousarray(q))).numpy()
        got = got[:, rows].astype(np.float64)
        exact = q.astype(np.float64) @ w.T
        step = 0.0 if rr is None else _query_step(q, rr) * (1 + 2**-10)
        qn = np.linalg.norm(q.astype(np.float64), axis=1)[:, None]
        bound = step / 2 * l1[None] + 2 * (dim + 8) * _U32 * (qn + step * dim**0.5 / 2) * l2[None]
        err = np.abs(got - exact)
        err = np.where(np.isfinite(err), err, np.inf)  # NaN counts as a failure
        err_max = max(err_max, float(err.max()))
        ratio_max = max(ratio_max, float((err / bound).max()))
    return err_max, ratio_max


def _check_options(dtype: str, scale: str, kernel: str, layout: str) -> None:
    """A :class:`ValueError` for a storage option :class:`TileEmbeddings` does not know."""
    if dtype not in STORAGE_DTYPES:
        raise ValueError(f"dtype must be one of {STORAGE_DTYPES}; got {dtype!r}")
    if scale not in INT8_SCALES:
        raise ValueError(f"scale must be one of {INT8_SCALES}; got {scale!r}")
    if kernel not in KERNELS:
        raise ValueError(f"kernel must be 'auto', 'fbgemm' or 'dequant'; got {kernel!r}")
    if layout not in LAYOUTS:
        raise ValueError(f"layout must be one of {LAYOUTS}; got {layout!r}")


def _unit_rows(embeddings: np.ndarray | torch.Tensor, normalize: bool) -> torch.Tensor:
    """``embeddings`` as a contiguous ``(n_tiles, D)`` float32 tensor of finite unit rows
    (normalised here with ``normalize``, else checked to be), or a :class:`ValueError`."""
    e = torch.as_tensor(
        np.asarray(embeddings) if not isinstance(embeddings, torch.Tensor) else embeddings
    )
    e = e.detach().to(torch.float32).contiguous()
    if e.ndim != 2 or e.shape[0] == 0 or e.shape[1] == 0:
        raise ValueError(
            f"embeddings must be a non-empty (n_tiles, D) matrix; got shape {tuple(e.shape)}"
        )
    # NaN or inf in a row makes its norm NaN or inf: check the (n_tiles,) norms, then the
    # rows in blocks only if one is not finite (torch.isfinite on a country-sized matrix
    # would take nearly twice its size in temporaries)
    norms = e.norm(dim=1)
    if not bool(torch.isfinite(norms).all()) and any(
        not bool(torch.isfinite(e[i : i + _CHUNK]).all()) for i in range(0, len(e), _CHUNK)
    ):
        raise ValueError("embeddings contain NaN or inf; recompute the tile database")
    if not bool(torch.isfinite(norms).all()):
        raise ValueError(
            "embedding rows too large for float32 (a row's norm overflows); scale them down"
        )
    if normalize:
        e = e / norms.clamp_min(1e-12)[:, None]
    elif float((norms - 1).abs().max()) > 1e-3:
        raise ValueError(
            "embedding rows must be L2-normalised (cosine similarity is their dot product); "
            "normalise them or pass normalize=True"
        )
    return e


class TileEmbeddings:
    """The tile embeddings in a chosen storage dtype, and their similarity with a query.

    Args:
        embeddings: ``(n_tiles, D)`` float array (numpy or torch), rows L2-normalised, in the
            grid's flat tile order.
        dtype: storage dtype, one of :data:`STORAGE_DTYPES`.
        scale: for ``int8``, ``"row"`` (one scale per tile) or ``"global"``.
        normalize: L2-normalise the rows instead of requiring unit rows.
        kernel: for ``int8``: ``"auto"`` (fbgemm in full or reduced range where it passes the
            build-time check, else the dequantising kernel), ``"fbgemm"`` (the same, but raise
            instead of falling back to dequantising) or ``"dequant"``.
        layout: for ``float32``: ``"columns"`` (stored ``(D, n_tiles)``, the fast product on
            every CPU measured), ``"rows"`` (``(n_tiles, D)``, no copy of a contiguous float32
            input) or ``"auto"`` (columns up to :data:`COLUMNS_MAX_BYTES`, rows above). The
            two differ only in float32 rounding (the order of the ``D`` additions).

    Attributes:
        layout: ``"columns"`` or ``"rows"`` (bfloat16 and int8 always keep rows).
        kernel: what computes the product: ``"torch"`` (float32, bfloat16), ``"fbgemm"``,
            ``"fbgemm-reduced"`` (7-bit query) or ``"dequant"``.
        kernel_error: for ``int8``, the kernel's largest ``|similarity - exact|`` on the
            build-time check (exact: float64 with the stored int8 matrix, so the tiles' own
            rounding is not included); ``None`` for the other dtypes.
        kernel_checks: one line per kernel tried at build time, saying why it was kept or not.
    """

    def __init__(
        self,
        embeddings: np.ndarray | torch.Tensor,
        dtype: str = "float32",
        scale: str = "row",
        normalize: bool = False,
        kernel: str = "auto",
        layout: str = "auto",
    ) -> None:
        _check_options(dtype, scale, kernel, layout)
        e = _unit_rows(embeddings, normalize)
        self.dtype = dtype
        self.scale = scale
        self.n_tiles, self.dim = int(e.shape[0]), int(e.shape[1])
        self._packed: Any = None
        self._reduce_range = False
        self.kernel = "torch"
        self.kernel_error: float | None = None
        self.kernel_checks: tuple[str, ...] = ()
        self.layout = "rows"
        if dtype == "float32":
            self._store_float32(e, layout)
        elif dtype == "bfloat16":
            self._m = e.to(torch.bfloat16)
        else:
            self._store_int8(e, scale)
            self._choose_int8_kernel(kernel)

    def _store_float32(self, e: torch.Tensor, layout: str) -> None:
        """Keep ``e`` as it is (``layout="rows"``) or transposed (``"columns"``; ``"auto"``: up to
        :data:`COLUMNS_MAX_BYTES`)."""
        if layout == "auto":
            layout = "columns" if e.numel() * 4 <= COLUMNS_MAX_BYTES else "rows"
        if layout == "columns":
            # transposed in blocks of rows (a few MB of temporaries); _m is its (N, D) view
            mt = torch.empty((self.dim, self.n_tiles), dtype=torch.float32)
            for i in range(0, self.n_tiles, _CHUNK):
                mt[:, i : i + _CHUNK] = e[i : i + _CHUNK].T
            self._mt, self.layout = mt, "columns"
            e = mt.T
        self._m = e

    def _store_int8(self, e: torch.Tensor, scale: str) -> None:
        """Quantise ``e`` symmetrically to int8 with one scale per row (``"row"``) or for all
        (``"global"``): ``_m`` and ``_scales``."""
        # in blocks of rows: a country's tile embeddings (16M x 128) quantise with a few MB of
        # temporaries, not three float32 copies of themselves
        amax = torch.empty(self.n_tiles, dtype=torch.float32)
        for i in range(0, self.n_tiles, _CHUNK):
            amax[i : i + _CHUNK] = e[i : i + _CHUNK].abs().amax(dim=1)
        if scale == "global":
            amax = amax.amax().expand(self.n_tiles)
        self._scales = (amax.clamp_min(1e-12) / 127.0).to(torch.float32).contiguous()
        self._m = torch.empty((self.n_tiles, self.dim), dtype=torch.int8)
        for i in range(0, self.n_tiles, _CHUNK):
            block = e[i : i + _CHUNK] / self._scales[i : i + _CHUNK, None]
            self._m[i : i + _CHUNK] = torch.round(block).clamp_(-127, 127).to(torch.int8)

    # -- the int8 kernel, chosen once -----------------------------------------------------
    def _choose_int8_kernel(self, kernel: str) -> None:
        """Set ``kernel``, ``kernel_error`` and ``kernel_checks`` (see the module docstring)."""
        q, rows = _check_queries(self._m, self._scales)
        m, scales = self._m.numpy(), self._scales.numpy()
        notes: list[str] = []
        if kernel != "dequant":
            notes += self._try_fbgemm(q, rows)
        if self._packed is None:
            if kernel == "fbgemm":
                raise RuntimeError(
                    "kernel='fbgemm': the int8 kernel fails its check on this CPU and torch "
                    f"build ({'; '.join(notes)}); use kernel='auto' or 'dequant'"
                )
            self.kernel = "dequant"
            self.kernel_error = _max_error(self._mm, q, m, scales, rows, None)[0]
            notes.append(f"dequant: max error {self.kernel_error:.2g} (float32 rounding)")
        self.kernel_checks = tuple(notes)

    def _try_fbgemm(self, q: np.ndarray, rows: np.ndarray) -> list[str]:
        """Try fbgemm in full then reduced range; keep the first that passes. Returns notes."""
        notes: list[str] = []
        row_scale = self.scale == "row"
        pq, pm = _probe(self.dim)
        p_scales = np.full(len(pm), 1 / 127, dtype=np.float32)
        try:
            if not _quantized_ops_available():
                raise NotImplementedError("torch.ops.quantized.linear_dynamic is missing")
            # per-row scales are applied to the output afterwards (one multiply per tile): the
            # per-tensor kernel is faster than fbgemm's per-channel one and gives the same values
            packed = _prepack_blocks(self._m, 1.0 if row_scale else float(self._scales[0]))
            p_packed = _prepack(torch.from_numpy(pm), 1.0 if row_scale else 1 / 127)
        except _BACKEND_ERRORS as exc:
            return [f"fbgemm: unavailable ({type(exc).__name__}: {str(exc)[:80]})"]
        p_out = torch.from_numpy(p_scales) if row_scale else None
        m, scales = self._m.numpy(), self._scales.numpy()
        for rr, name in ((False, "fbgemm"), (True, "fbgemm-reduced")):

            def probe_run(q2: torch.Tensor, rr: bool = rr) -> torch.Tensor:
                out = _linear_dynamic(q2, p_packed, rr)
                return out.mul_(p_out) if p_out is not None else out

            def real_run(q2: torch.Tensor, rr: bool = rr) -> torch.Tensor:
                out = _blocked_product(q2, packed, rr)
                return out.mul_(self._scales) if row_scale else out

            try:
                _, p_ratio = _max_error(probe_run, pq, pm, p_scales, np.arange(len(pm)), rr)
                err, ratio = _max_error(real_run, q, m, scales, rows, rr)
            except _BACKEND_ERRORS as exc:
                notes.append(f"{name}: failed to run ({type(exc).__name__}: {str(exc)[:80]})")
                continue
            if p_ratio > 1 or ratio > 1:
                notes.append(
                    f"{name}: rejected, error / bound {p_ratio:.3g} on the saturation probe and "
                    f"{ratio:.3g} on the database (max error {err:.2g})"
                )
                continue
            notes.append(f"{name}: kept, max error {err:.2g} ({ratio:.2f} of its bound)")
            self._packed, self._reduce_range = packed, rr
            self.kernel, self.kernel_error = name, err
            break
        return notes

    # -- facts ---------------------------------------------------------------------------
    @property
    def nbytes(self) -> int:
        """Bytes of the stored matrix (and int8 scales) that one similarity reads."""
        n = self._m.numel() * self._m.element_size()
        return n + (self._scales.numel() * 4 if self.dtype == "int8" and self.scale == "row" else 0)

    def dequantized(self) -> np.ndarray:
        """``(n_tiles, D) float32`` matrix as stored (after rounding to the storage dtype)."""
        if self.dtype == "int8":
            return (self._m.to(torch.float32) * self._scales[:, None]).numpy()
        return np.ascontiguousarray(self._m.to(torch.float32).numpy())

    def __repr__(self) -> str:
        return (
            f"TileEmbeddings(n_tiles={self.n_tiles}, dim={self.dim}, dtype={self.dtype!r}, "
            f"scale={self.scale!r}, kernel={self.kernel!r}, layout={self.layout!r})"
        )

    # -- products ------------------------------------------------------------------------
    def _queries(self, queries: np.ndarray | torch.Tensor, batched: bool) -> torch.Tensor:
        q = torch.as_tensor(
            np.asarray(queries) if not isinstance(queries, torch.Tensor) else queries
        )
        q = q.detach().to(torch.float32).contiguous()
        want = (-1, self.dim) if batched else (self.dim,)
        if q.ndim != len(want) or q.shape[-1] != self.dim:
            raise ValueError(
                f"queries must have shape {'(T, D)' if batched else '(D,)'} with D = {self.dim}; "
                f"got {tuple(q.shape)}"
            )
        n = q.norm(dim=-1)
        if not bool(((n - 1).abs() <= 1e-3).all()):
            raise ValueError(
                "query embeddings must be finite and L2-normalised "
                "(their dot product with the tiles is the cosine similarity)"
            )
        return q

    def _mm(self, q2: torch.Tensor) -> torch.Tensor:
        """``(T, D)`` float32 -> ``(T, n_tiles)`` float32."""
        if self.dtype == "float32":
            if self.layout == "columns":
                return torch.mm(q2, self._mt)
            return q2 @ self._m.T if q2.shape[0] > 1 else torch.mv(self._m, q2[0])[None]
        if self.dtype == "bfloat16":
            qb = q2.to(torch.bfloat16)
            r = torch.mv(self._m, qb[0])[None] if q2.shape[0] == 1 else qb @ self._m.T
            return r.to(torch.float32)
        if self._packed is not None:
            out = _blocked_product(q2, self._packed, self._reduce_range)
            return out.mul_(self._scales) if self.scale == "row" else out
        out = torch.empty((q2.shape[0], self.n_tiles), dtype=torch.float32)
        for i in range(0, self.n_tiles, _CHUNK):
            block = self._m[i : i + _CHUNK].to(torch.float32) * self._scales[i : i + _CHUNK, None]
            out[:, i : i + _CHUNK] = q2 @ block.T
        return out

    def similarity(self, query: np.ndarray | torch.Tensor) -> np.ndarray:
        """Cosine similarity of one ``(D,)`` unit query with every tile: ``(n_tiles,) float32``."""
        if (
            isinstance(query, np.ndarray)
            and query.dtype == np.float32
            and query.shape == (self.dim,)
        ):
            # fast path (the filter's per-step call): no torch-side validation, ~20 us less
            n2 = float(np.dot(query, query))
            if not abs(n2 - 1.0) <= 2e-3:
                raise ValueError(
                    "query embeddings must be finite and L2-normalised (their dot product with "
                    "the tiles is the cosine similarity)"
                )
            q = torch.from_numpy(np.ascontiguousarray(query))
        else:
            q = self._queries(query, batched=False)
        with torch.no_grad():
            return self._mm(q[None])[0].numpy()

    def rows(self, start: int, stop: int) -> torch.Tensor:
        """Rows ``start:stop`` as ``(k, D) float32``, as stored (dequantised for int8)."""
        m = self._m[start:stop].to(torch.float32)
        return m * self._scales[start:stop, None] if self.dtype == "int8" else m

    def similarity_at(self, query: np.ndarray, rows: np.ndarray) -> np.ndarray:
        """Similarity of one ``(D,)`` unit query with the tiles ``rows`` only: ``(k,)``
        float32, from the stored rows (int8 dequantised exactly; the full product's int8 kernel
        quantises the query too, so it differs from this by up to its ``kernel_error``)."""
        q = torch.from_numpy(np.ascontiguousarray(query, dtype=np.float32))
        idx = torch.from_numpy(np.ascontiguousarray(rows, dtype=np.int64))
        with torch.no_grad():
            if self.layout == "columns":
                return (q[None] @ self._mt.index_select(1, idx))[0].numpy()
            m = self._m.index_select(0, idx)
            if self.dtype == "int8":
                out = torch.mv(m.to(torch.float32), q).mul_(self._scales.index_select(0, idx))
            else:
                out = torch.mv(m.to(torch.float32), q)
        return out.numpy()

    def similarities(self, queries: np.ndarray | torch.Tensor) -> np.ndarray:
        """Batched: ``(T, D)`` unit queries -> ``(T, n_tiles) float32``."""
        with torch.no_grad():
            return self._mm(self._queries(queries, batched=True)).numpy()
