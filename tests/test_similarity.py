"""TileEmbeddings: every storage dtype against a float64 dot product with explicit loops.

The int8 kernel is checked against a bound derived here from the quantisation steps, on any
CPU. Saturating and wrong kernels are simulated with a numpy emulation of fbgemm's arithmetic
(written from the definition of ``vpmaddubsw``), and the real non-VNNI code path of fbgemm is
run in a subprocess with ``FBGEMM_ENABLE_INSTRUCTIONS=AVX2``.
"""

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import torch

import wag
import wag.tiles.similarity as sim
from wag.tiles.similarity import TileEmbeddings


def _unit(x: np.ndarray) -> np.ndarray:
    return (x / np.linalg.norm(x, axis=-1, keepdims=True)).astype(np.float32)


@pytest.fixture(scope="module")
def data():
    rng = np.random.default_rng(0)
    tiles = _unit(rng.standard_normal((3000, 64)))
    queries = _unit(tiles[:4] + 0.3 * rng.standard_normal((4, 64)))
    return tiles, queries


# bound on |s - s_exact|: float32 rounding; bf16 rounding of the inputs and of the result
# (8 significant bits); int8: see _int8_bound
TOL = {"float32": 1e-6, "bfloat16": 1.2e-2}
LEVELS = {"fbgemm": 255, "fbgemm-reduced": 127, "dequant": None}  # query levels per kernel


def _int8_bound(
    q: np.ndarray, tiles: np.ndarray, scale: str, kernel: str, tile_rounding: bool = True
) -> np.ndarray:
    """Bound on ``|int8 similarity - q . t|`` for the queries ``q`` of one call: ``(T, n)``.

    Tiles are rounded to ``s_j round(t / s_j)`` with ``s_j = max |t_j| / 127`` (per row or for
    the matrix): each element moves by at most ``s_j / 2``, which changes ``q . t`` by at most
    ``s_j / 2 * sum |q|``. The kernel rounds the call's queries to a grid of step
    ``(max(q, 0) - min(q, 0)) / levels``: at most half a step per element, times
    ``sum |w_hat|``. Float32 rounding of a D-term dot product of unit vectors adds less than
    ``4 D 2**-24``.
    """
    t = tiles.astype(np.float64)
    amax = np.abs(t).max(axis=1) if scale == "row" else np.full(len(t), np.abs(t).max())
    s = amax.astype(np.float32).astype(np.float64) / 127
    w_hat = np.clip(np.round(t / s[:, None]), -127, 127) * s[:, None]
    levels = LEVELS[kernel]
    step = 0.0 if levels is None else (max(q.max(), 0.0) - min(q.min(), 0.0)) / levels
    tile = s[None] / 2 * np.abs(q).sum(axis=1)[:, None] if tile_rounding else 0.0
    return tile + step / 2 * np.abs(w_hat).sum(axis=1)[None] + 4 * t.shape[1] * 2.0**-24


@pytest.mark.parametrize(
    "dtype,scale,kernel",
    [
        ("float32", "row", "auto"),
        ("bfloat16", "row", "auto"),
        ("int8", "row", "auto"),
        ("int8", "global", "auto"),
        ("int8", "row", "dequant"),
        ("int8", "global", "dequant"),
    ],
)
def test_similarity_against_loops(data, dtype: str, scale: str, kernel: str) -> None:
    tiles, queries = data
    te = TileEmbeddings(tiles, dtype=dtype, scale=scale, kernel=kernel)
    exact = np.array(
        [[sum(float(a) * float(b) for a, b in zip(q, t)) for t in tiles[:50]] for q in queries]
    )
    batch = te.similarities(queries)
    assert batch.shape == (4, 3000) and batch.dtype == np.float32
    if dtype == "int8":
        assert te.kernel in LEVELS and (kernel == "auto" or te.kernel == "dequant")
        bound = _int8_bound(queries, tiles[:50], scale, te.kernel)
        assert bound.max() < 0.05  # the guarantee is well inside the measurement sigma of 0.1
        assert np.all(np.abs(batch[:, :50] - exact) <= bound)
    else:
        np.testing.assert_allclose(batch[:, :50], exact, atol=TOL[dtype])
        assert te.kernel == "torch" and te.kernel_error is None
    for i, q in enumerate(queries):
        one = te.similarity(q)
        assert one.shape == (3000,) and one.dtype == np.float32
        if dtype == "int8":  # one query alone has its own quantisation step
            both = (
                _int8_bound(q[None], tiles, scale, te.kernel, False)[0]
                + _int8_bound(queries, tiles, scale, te.kernel, False)[0]
            )
            assert np.all(np.abs(one - batch[i]) <= both)
        else:
            np.testing.assert_allclose(
                one, batch[i], atol=TOL[dtype] / 2 if dtype != "float32" else 1e-6
            )
        assert np.argmax(one) == np.argmax(
            tiles.astype(np.float64) @ q
        )  # the best tile survives rounding
    deq = te.dequantized()
    np.testing.assert_allclose(
        deq, tiles, atol={"float32": 0, "bfloat16": 4e-3, "int8": 0.6 / 127}[dtype]
    )
    assert te.nbytes == tiles.size * {"float32": 4, "bfloat16": 2, "int8": 1}[dtype] + (
        4 * 3000 if dtype == "int8" and scale == "row" else 0
    )


@pytest.mark.parametrize("scale", ["row", "global"])
def test_int8_kernel_error_within_its_derived_bound(data, scale: str) -> None:
    """Whatever kernel this CPU gets: every similarity, one query or a batch, is within the
    bound of that kernel's query step, and so is the error it recorded when it was built."""
    tiles, queries = data
    te = TileEmbeddings(tiles, "int8", scale)
    w_hat = te.dequantized().astype(np.float64)
    rng = np.random.default_rng(5)
    qs = np.vstack([queries, _unit(rng.standard_normal((4, 64))), tiles[10:12]])
    for q in [qs[i : i + 1] for i in range(len(qs))] + [qs]:
        got = te.similarities(q).astype(np.float64)
        exact_stored = q.astype(np.float64) @ w_hat.T
        err = np.abs(got - exact_stored)
        assert np.all(err <= _int8_bound(q, tiles, scale, te.kernel, tile_rounding=False))
        exact = q.astype(np.float64) @ tiles.T.astype(np.float64)
        assert np.all(np.abs(got - exact) <= _int8_bound(q, tiles, scale, te.kernel))
    assert te.kernel_checks and te.kernel_checks[-1].startswith(te.kernel)
    assert 0 <= te.kernel_error <= _int8_bound(qs, tiles, scale, te.kernel, False).max()
    if te.kernel != "dequant":  # rounding a query to 255 or 127 levels leaves a visible error
        assert te.kernel_error > 1e-4


# -- emulated kernels ----------------------------------------------------------------------
def _emulated(monkeypatch, pair_limit: int | None = 32767, garbage: str | None = None) -> None:
    """Replace fbgemm by a numpy emulation of its arithmetic (any CPU, no fbgemm needed).

    The query is quantised per call to ``u = clip(round(q / step) + zp, 0, levels)`` with
    ``step`` from the call's range and ``zp = round(-min(q, 0) / step)``. Without VNNI, fbgemm
    multiplies u8 by s8 with ``vpmaddubsw``: word ``i`` of the result is
    ``SaturateToSignedWord(a[2i + 1] * b[2i + 1] + a[2i] * b[2i])``; ``vpmaddwd`` by ones then
    adds the words into int32 without saturation. So the result is
    ``step * scale * (sum_k sat16(pair_k) - zp * sum_i b_i)``. ``pair_limit=None`` is the exact
    (VNNI) kernel; a smaller limit saturates even 7-bit queries.
    """

    def prepack(m, scale):
        return m.numpy().astype(np.int64), float(scale)

    def linear(q2, packed, reduce_range):
        b, scale = packed
        q = q2.numpy().astype(np.float64)
        levels = 127 if reduce_range else 255
        lo, hi = min(q.min(), 0.0), max(q.max(), 0.0)
        step = float(np.float32((hi - lo) / levels))
        zp = int(np.clip(np.round(-lo / step), 0, levels))
        a = np.clip(np.round(q / step) + zp, 0, levels).astype(np.int64)
        if a.shape[1] % 2:
            a, b = np.pad(a, ((0, 0), (0, 1))), np.pad(b, ((0, 0), (0, 1)))
        pairs = (a[:, None, :] * b[None]).reshape(len(a), len(b), -1, 2).sum(-1)
        if pair_limit is not None:
            pairs = np.clip(pairs, -pair_limit - 1, pair_limit)
        out = step * scale * (pairs.sum(-1) - zp * b.sum(1)[None])
        if garbage == "noise":  # a kernel that returns nonsense
            out = np.random.default_rng(1).uniform(-1, 1, out.shape)
        elif garbage == "one-tile":  # right everywhere but on one tile
            out[:, 7] += 0.2 * np.abs(out).max(axis=1)
        elif garbage == "nan":
            out[:, 3] = np.nan
        return torch.from_numpy(out.astype(np.float32))

    monkeypatch.setattr(sim, "_quantized_ops_available", lambda: True)
    monkeypatch.setattr(sim, "_prepack", prepack)
    monkeypatch.setattr(sim, "_linear_dynamic", linear)


@pytest.mark.parametrize("scale", ["row", "global"])
def test_saturating_kernel_falls_back_to_reduced_range(data, monkeypatch, scale: str) -> None:
    tiles, queries = data[0][:1000], data[1]  # the numpy emulation is slow
    qs = np.vstack([queries, tiles[20:24]])  # a query equal to a tile has the largest products
    dequant = TileEmbeddings(tiles, "int8", scale, kernel="dequant").similarities(qs)
    _emulated(monkeypatch, pair_limit=None)  # the exact kernel passes in full range
    te = TileEmbeddings(tiles, "int8", scale)
    assert te.kernel == "fbgemm" and te.kernel_checks[0].startswith("fbgemm: kept")
    for i, q in enumerate(qs):
        bound = _int8_bound(q[None], tiles, scale, "fbgemm", False)[0]
        assert np.all(np.abs(te.similarity(q) - dequant[i]) <= bound)

    _emulated(monkeypatch)  # int16 pair saturation, as without VNNI
    over = 0.0
    for i, q in enumerate(qs):  # what the full-range kernel would give on the hot path
        wrong = sim._linear_dynamic(torch.from_numpy(q[None]), sim._prepack(te._m, 1.0), False)
        wrong = wrong.numpy()[0] * (te._scales.numpy() if scale == "row" else float(te._scales[0]))
        bound = _int8_bound(q[None], tiles, scale, "fbgemm", False)[0]
        over = max(over, float((np.abs(wrong - dequant[i]) - bound).max()))
    assert over > 0.005  # the emulation does break the full-range kernel on these data
    for kernel in ("auto", "fbgemm"):
        te = TileEmbeddings(tiles, "int8", scale, kernel=kernel)
        assert te.kernel == "fbgemm-reduced", te.kernel_checks
        assert "rejected" in te.kernel_checks[0] and "kept" in te.kernel_checks[1]
        for i, q in enumerate(qs):
            bound = _int8_bound(q[None], tiles, scale, "fbgemm-reduced", False)[0]
            assert np.all(np.abs(te.similarity(q) - dequant[i]) <= bound)
        bound = _int8_bound(qs, tiles, scale, "fbgemm-reduced", False)
        assert np.all(np.abs(te.similarities(qs) - dequant) <= bound)
        assert te.kernel_error <= bound.max()


def test_kernel_saturating_in_both_ranges_falls_back_to_dequant(data, monkeypatch) -> None:
    tiles, queries = data[0][:1000], data[1]  # the numpy emulation is slow
    dequant = TileEmbeddings(tiles, "int8", kernel="dequant")
    _emulated(monkeypatch, pair_limit=16383)  # saturates 2 x 127 x 127 too
    te = TileEmbeddings(tiles, "int8")
    assert te.kernel == "dequant" and len(te.kernel_checks) == 3, te.kernel_checks
    assert te.kernel_error < 1e-5  # float32 rounding only
    np.testing.assert_array_equal(te.similarities(queries), dequant.similarities(queries))
    with pytest.raises(RuntimeError, match="kernel='auto' or 'dequant'"):
        TileEmbeddings(tiles, "int8", kernel="fbgemm")


@pytest.mark.parametrize("garbage", ["noise", "one-tile", "nan"])
def test_wrong_kernel_is_rejected(data, monkeypatch, garbage: str) -> None:
    tiles, queries = data[0][:1000], data[1]  # the numpy emulation is slow
    dequant = TileEmbeddings(tiles, "int8", kernel="dequant")
    _emulated(monkeypatch, pair_limit=None, garbage=garbage)
    te = TileEmbeddings(tiles, "int8")
    assert te.kernel == "dequant", te.kernel_checks
    assert all("rejected" in c for c in te.kernel_checks[:2])
    np.testing.assert_array_equal(te.similarity(queries[0]), dequant.similarity(queries[0]))
    with pytest.raises(RuntimeError, match="fails its check"):
        TileEmbeddings(tiles, "int8", kernel="fbgemm")


def test_missing_quantized_backend_falls_back(data, monkeypatch) -> None:
    tiles, queries = data
    monkeypatch.setattr(sim, "_quantized_ops_available", lambda: False)
    te = TileEmbeddings(tiles, "int8", "global")
    assert te.kernel == "dequant" and "unavailable" in te.kernel_checks[0]
    exact = queries.astype(np.float64) @ te.dequantized().T.astype(np.float64)
    assert np.abs(te.similarities(queries) - exact).max() < 1e-5


# -- the real fbgemm without VNNI ----------------------------------------------------------
_FORCED_ISA_SCRIPT = """
import json, sys
import numpy as np, torch
import wag.tiles.similarity as sim
d = np.load(sys.argv[1])
out = {"available": sim._quantized_ops_available(), "kernels": {}}
try:
    packed = sim._prepack(torch.from_numpy(d["m"]), 0.01)
    out["full"] = sim._linear_dynamic(torch.from_numpy(d["q"]), packed, False).tolist()
except (RuntimeError, AttributeError, NotImplementedError) as exc:
    out["available"], out["error"] = False, str(exc)
for scale in ("row", "global"):
    te = sim.TileEmbeddings(d["tiles"], "int8", scale)
    out["kernels"][scale] = [te.kernel, te.kernel_error, te.similarities(d["queries"]).tolist()]
print(json.dumps(out))
"""


def test_real_fbgemm_without_vnni(data, monkeypatch, tmp_path: Path) -> None:
    """fbgemm's own AVX2 code path (``vpmaddubsw``, as on any CPU without VNNI), forced with
    its documented ``FBGEMM_ENABLE_INSTRUCTIONS``: the emulation above reproduces it, and the
    database picks a kernel within its bound."""
    tiles, queries = data
    rng = np.random.default_rng(3)
    m = rng.integers(-127, 128, (200, 64)).astype(np.int8)
    q = rng.standard_normal((3, 64)).astype(np.float32)
    np.savez(tmp_path / "in.npz", m=m, q=q, tiles=tiles, queries=queries)
    env = dict(os.environ, FBGEMM_ENABLE_INSTRUCTIONS="AVX2")
    env["PYTHONPATH"] = os.pathsep.join(
        [str(Path(wag.__file__).parents[1]), env.get("PYTHONPATH", "")]
    )
    res = subprocess.run(
        [sys.executable, "-c", _FORCED_ISA_SCRIPT, str(tmp_path / "in.npz")],
        capture_output=True,
        text=True,
        env=env,
        timeout=300,
    )
    assert res.returncode == 0, res.stderr[-2000:]
    out = json.loads(res.stdout)
    for scale, (kernel, kernel_error, s) in out["kernels"].items():
        assert kernel in LEVELS
        assert kernel_error <= _int8_bound(queries, tiles, scale, kernel, False).max()
        bound = _int8_bound(queries, tiles, scale, kernel)
        assert np.all(np.abs(np.array(s) - queries.astype(np.float64) @ tiles.T) <= bound)
    if not out["available"]:  # no fbgemm on this CPU (it needs AVX2): dequant, checked above
        assert all(k[0] == "dequant" for k in out["kernels"].values())
        return
    full = np.array(out["full"])
    _emulated(monkeypatch)
    saturating = sim._linear_dynamic(torch.from_numpy(q), (m.astype(np.int64), 0.01), False)
    _emulated(monkeypatch, pair_limit=None)
    exact = sim._linear_dynamic(torch.from_numpy(q), (m.astype(np.int64), 0.01), False)
    d_sat, d_exact = np.abs(full - saturating.numpy()).max(), np.abs(full - exact.numpy()).max()
    assert np.abs(saturating.numpy() - exact.numpy()).max() > 1  # these inputs do saturate
    assert min(d_sat, d_exact) < 1e-4 * np.abs(full).max()  # fbgemm is one of the two models
    if d_sat < d_exact:  # the forced ISA took effect: the full-range kernel must be refused
        assert all(k[0] != "fbgemm" for k in out["kernels"].values())


def test_rejects_unnormalised_or_misshaped_input(data) -> None:
    tiles, queries = data
    with pytest.raises(ValueError, match="L2-normalised"):
        TileEmbeddings(tiles * 2)
    te = TileEmbeddings(tiles * 2, normalize=True)
    np.testing.assert_allclose(te.similarity(queries[0]), tiles @ queries[0], atol=1e-6)
    with pytest.raises(ValueError, match="D = 64"):
        te.similarity(queries[0][:10])
    with pytest.raises(ValueError, match="L2-normalised"):
        te.similarity(queries[0] * 3)
    with pytest.raises(ValueError, match="dtype"):
        TileEmbeddings(tiles, dtype="float16")
    with pytest.raises(ValueError, match="kernel"):
        TileEmbeddings(tiles, dtype="int8", kernel="vnni")


@pytest.mark.parametrize("scale", ["row", "global"])
def test_int8_packed_in_row_blocks_equals_one_pack(data, monkeypatch, scale: str) -> None:
    """fbgemm's prepack crashes on matrices of about 2^29 elements, so large databases are
    packed in row blocks: the same similarities as one pack, whatever the kernel chosen."""
    tiles, queries = data
    one = TileEmbeddings(tiles, "int8", scale)
    monkeypatch.setattr(sim, "_PACK_ELEMENTS", 64 * 700)  # blocks of 700 rows: 5 blocks
    blocked = TileEmbeddings(tiles, "int8", scale)
    assert blocked.kernel == one.kernel
    if blocked.kernel.startswith("fbgemm"):
        assert len(blocked._packed) == 5
    np.testing.assert_array_equal(blocked.similarities(queries), one.similarities(queries))
    np.testing.assert_array_equal(blocked.similarity(queries[0]), one.similarity(queries[0]))


@pytest.mark.parametrize("layout", ["columns", "rows"])
def test_float32_layouts_against_loops(data, layout: str) -> None:
    """Both float32 layouts (the transposed ``(D, n)`` one is the default: MKL's fast product on
    CPUs without AVX-512 too) against explicit float64 loops, for the full product, the batched
    one, the occupied-tiles product and the stored rows. Bound: a D-term float32 sum of
    products of unit vectors is off by at most ``D u sum |q_i t_i| <= D u`` (``u = 2**-24``)."""
    tiles, queries = data
    te = TileEmbeddings(tiles, "float32", layout=layout)
    assert te.layout == layout and repr(te).endswith(f"layout={layout!r})")
    bound = tiles.shape[1] * 2.0**-24
    cols = [0, 17, 1234, 2999]
    exact = np.array(
        [[sum(float(a) * float(b) for a, b in zip(q, tiles[j])) for j in cols] for q in queries]
    )
    assert np.abs(te.similarities(queries)[:, cols] - exact).max() <= bound
    for i, q in enumerate(queries):
        assert np.abs(te.similarity(q)[cols] - exact[i]).max() <= bound
        at = te.similarity_at(q, np.array(cols))
        assert at.dtype == np.float32 and np.abs(at - exact[i]).max() <= bound
    assert np.array_equal(te.rows(10, 20).numpy(), tiles[10:20])
    deq = te.dequantized()
    assert deq.flags.c_contiguous and np.array_equal(deq, tiles)


def test_layout_auto_keeps_rows_above_the_limit(data, monkeypatch) -> None:
    tiles, _ = data
    assert TileEmbeddings(tiles).layout == "columns"
    monkeypatch.setattr(sim, "COLUMNS_MAX_BYTES", tiles.nbytes - 1)
    assert TileEmbeddings(tiles).layout == "rows"
    assert TileEmbeddings(tiles, "bfloat16").layout == "rows"
    with pytest.raises(ValueError, match="layout must be one of"):
        TileEmbeddings(tiles, layout="diagonal")
