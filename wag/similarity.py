"""Similarity of a query embedding against the tile embedding database (one GEMV per step).

Embeddings are L2-normalised, so the dot product is the cosine similarity the measurement models
use. :class:`TileEmbeddings` stores the ``(n_tiles, D)`` matrix in one of three dtypes:

* ``float32``: ``torch.mv`` (MKL), exact to float32 rounding;
* ``bfloat16``: half the bytes; ``torch.mv`` in bfloat16 (float32 accumulation, result rounded
  to bfloat16: about 3 significant digits, a step of 0.004 near a similarity of 1);
* ``int8``: a quarter of the bytes, symmetric quantisation with one scale per tile row
  (``scale="row"``) or one for the matrix (``scale="global"``). The product runs in fbgemm's
  dynamically quantised linear kernel (the query is quantised to 8 bits per call, the output is
  float32); where that operator is missing, a chunked dequantise-and-multiply gives the same
  values more slowly.

The benchmark (``benchmarks/bench_filter.py``) measures each dtype against the memory read bound
and its effect on localization accuracy. On the synthetic embedding world (Chicago grid, D = 128,
top-1 retrieval 20 %, 150 steps, 100k particles) all four storages gave the same average and
final error within 0.5 m (similarity errors: bfloat16 <= 0.002, int8 per-row <= 0.006, global
<= 0.008, against a measurement sigma of 0.1), so ``int8`` with per-row scales is the
recommended storage for speed and memory (a quarter of float32's bytes, about 3 times faster);
``float32`` stays the default because it is exact. Threads: the kernels use torch's intra-op pool; set
``torch.set_num_threads`` in the caller (the filter itself is single-threaded numpy).
"""

from __future__ import annotations

import warnings
from typing import Any

import numpy as np
import torch

STORAGE_DTYPES = ("float32", "bfloat16", "int8")
INT8_SCALES = ("row", "global")
_CHUNK = 8192


def _quantized_ops_available() -> bool:
    try:
        return hasattr(torch.ops.quantized, "linear_dynamic") and hasattr(
            torch.ops.quantized, "linear_prepack"
        )
    except Exception:  # pragma: no cover - depends on the torch build
        return False


class TileEmbeddings:
    """The tile embedding database in a chosen storage dtype.

    Args:
        embeddings: ``(n_tiles, D)`` float array (numpy or torch), rows L2-normalised, in the
            grid's flat tile order.
        dtype: storage dtype, one of :data:`STORAGE_DTYPES`.
        scale: for ``int8``, ``"row"`` (one scale per tile) or ``"global"``.
        normalize: L2-normalise the rows instead of requiring unit rows.
        kernel: for ``int8``, ``"auto"`` (fbgemm when available), ``"fbgemm"`` or ``"dequant"``.
    """

    def __init__(
        self,
        embeddings: np.ndarray | torch.Tensor,
        dtype: str = "float32",
        scale: str = "row",
        normalize: bool = False,
        kernel: str = "auto",
    ) -> None:
        if dtype not in STORAGE_DTYPES:
            raise ValueError(f"dtype must be one of {STORAGE_DTYPES}; got {dtype!r}")
        if scale not in INT8_SCALES:
            raise ValueError(f"scale must be one of {INT8_SCALES}; got {scale!r}")
        if kernel not in ("auto", "fbgemm", "dequant"):
            raise ValueError(f"kernel must be 'auto', 'fbgemm' or 'dequant'; got {kernel!r}")
        e = torch.as_tensor(
            np.asarray(embeddings) if not isinstance(embeddings, torch.Tensor) else embeddings
        )
        e = e.detach().to(torch.float32).contiguous()
        if e.ndim != 2 or e.shape[0] == 0 or e.shape[1] == 0:
            raise ValueError(
                f"embeddings must be a non-empty (n_tiles, D) matrix; got shape {tuple(e.shape)}"
            )
        if not bool(torch.isfinite(e).all()):
            raise ValueError("embeddings contain NaN or inf; recompute the tile database")
        norms = e.norm(dim=1)
        if normalize:
            e = e / norms.clamp_min(1e-12)[:, None]
        elif float((norms - 1).abs().max()) > 1e-3:
            raise ValueError(
                "embedding rows must be L2-normalised (cosine similarity is their dot product); "
                "normalise them or pass normalize=True"
            )
        self.dtype = dtype
        self.scale = scale
        self.n_tiles, self.dim = int(e.shape[0]), int(e.shape[1])
        self._packed: Any = None
        if dtype == "float32":
            self._m = e
        elif dtype == "bfloat16":
            self._m = e.to(torch.bfloat16)
        else:
            amax = e.abs().amax(dim=1) if scale == "row" else e.abs().amax().expand(self.n_tiles)
            self._scales = (amax.clamp_min(1e-12) / 127.0).to(torch.float32).contiguous()
            self._m = torch.round(e / self._scales[:, None]).clamp_(-127, 127).to(torch.int8)
            if kernel == "fbgemm":
                self._packed = self._prepack()
            elif kernel == "auto" and _quantized_ops_available():
                try:
                    self._packed = self._prepack()
                except (
                    RuntimeError,
                    AttributeError,
                ):  # quantized tensors gone from this torch build
                    self._packed = None
        self.kernel = (
            "fbgemm" if self._packed is not None else ("dequant" if dtype == "int8" else "torch")
        )

    def _prepack(self) -> Any:
        with warnings.catch_warnings():
            warnings.simplefilter(
                "ignore"
            )  # quantized tensor constructors warn about a future removal
            # per-row scales are applied to the output afterwards (65,536 multiplies): the
            # per-tensor kernel is faster than fbgemm's per-channel one and gives the same values
            scale = 1.0 if self.scale == "row" else float(self._scales[0])
            wq = torch._make_per_tensor_quantized_tensor(self._m, scale, 0)
            return torch.ops.quantized.linear_prepack(wq, None)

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
        return self._m.to(torch.float32).numpy()

    def __repr__(self) -> str:
        return f"TileEmbeddings(n_tiles={self.n_tiles}, dim={self.dim}, dtype={self.dtype!r}, scale={self.scale!r}, kernel={self.kernel!r})"

    # -- products ------------------------------------------------------------------------
    def _queries(self, queries: np.ndarray | torch.Tensor, batched: bool) -> torch.Tensor:
        q = torch.as_tensor(
            np.asarray(queries) if not isinstance(queries, torch.Tensor) else queries
        )
        q = q.detach().to(torch.float32).contiguous()
        want = (-1, self.dim) if batched else (self.dim,)
        if q.ndim != len(want) or q.shape[-1] != self.dim:
            raise ValueError(
                f"queries must have shape {'(T, D)' if batched else '(D,)'} with D = {self.dim}; got {tuple(q.shape)}"
            )
        n = q.norm(dim=-1)
        if not bool(((n - 1).abs() <= 1e-3).all()):
            raise ValueError(
                "query embeddings must be finite and L2-normalised (their dot product with the tiles is the cosine similarity)"
            )
        return q

    def _mm(self, q2: torch.Tensor) -> torch.Tensor:
        """``(T, D)`` float32 -> ``(T, n_tiles)`` float32."""
        if self.dtype == "float32":
            return q2 @ self._m.T if q2.shape[0] > 1 else torch.mv(self._m, q2[0])[None]
        if self.dtype == "bfloat16":
            qb = q2.to(torch.bfloat16)
            r = torch.mv(self._m, qb[0])[None] if q2.shape[0] == 1 else qb @ self._m.T
            return r.to(torch.float32)
        if self._packed is not None:
            out = torch.ops.quantized.linear_dynamic(q2, self._packed, False)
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

    def similarities(self, queries: np.ndarray | torch.Tensor) -> np.ndarray:
        """Batched: ``(T, D)`` unit queries -> ``(T, n_tiles) float32``."""
        with torch.no_grad():
            return self._mm(self._queries(queries, batched=True)).numpy()
