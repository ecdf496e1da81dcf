"""wag.world.pmath: the world generator's transcendentals, the same bits on every CPU.

Three kinds of check: accuracy against the C library (``math``, within a stated number of
ULP), exactness across CPUs (a fixed grid of inputs hashes to a recorded digest; the bits are
a function of IEEE-754 arithmetic alone, so this holds on any CPU and under the emulated older
vector units of ``.ci/run``), and a scan of the generator's source for the numpy, math, BLAS
and skimage calls whose results depend on the instruction set.
"""

from __future__ import annotations

import ast
import hashlib
import math
from pathlib import Path

import numpy as np
import pytest

from wag.world import pmath as pm


def _ulps(got: np.ndarray, ref: np.ndarray) -> float:
    return float(np.max(np.abs(got - ref) / np.spacing(np.abs(ref))))


def _ref(f, *xs):
    return np.array([f(*v) for v in zip(*xs)])


# bounds: the C library is within about 0.5 ULP of the truth, and the Horner sums here add
# about one rounding per step of argument reduction (measured: exp and log 1, sin and cos 2,
# tan 3, atan2 4, hypot 2 ULP on these grids); one ULP of margin each
@pytest.mark.parametrize(
    "name, f, ref, lo, hi, bound",
    [
        ("exp", pm.exp, math.exp, -700.0, 700.0, 2),
        ("sin", pm.sin, math.sin, -2000.0, 2000.0, 3),
        ("cos", pm.cos, math.cos, -2000.0, 2000.0, 3),
        ("tan", pm.tan, math.tan, -1.5, 1.5, 4),
    ],
)
def test_unary_functions_agree_with_the_c_library(name, f, ref, lo, hi, bound):
    x = np.random.default_rng(0).uniform(lo, hi, 20_000)
    assert _ulps(f(x), _ref(ref, x)) <= bound, name


def test_log_agrees_with_the_c_library_across_binades():
    x = np.exp(np.random.default_rng(1).uniform(-700, 700, 20_000))
    assert _ulps(pm.log(x), _ref(math.log, x)) <= 2


def test_arctan2_and_hypot_agree_with_the_c_library_in_every_quadrant():
    rng = np.random.default_rng(2)
    y, x = rng.normal(size=20_000), rng.normal(size=20_000)
    assert _ulps(pm.arctan2(y, x), _ref(math.atan2, y, x)) <= 5
    assert _ulps(pm.hypot(y, x), _ref(math.hypot, y, x)) <= 3
    # C99's signed zeros and axes
    for yy, xx in ((0.0, 1.0), (-0.0, 1.0), (0.0, -1.0), (-0.0, -1.0), (1.0, 0.0), (-1.0, 0.0)):
        got, want = pm.arctan2(yy, xx), math.atan2(yy, xx)
        assert got == want and math.copysign(1, got) == math.copysign(1, want), (yy, xx)


def test_special_values():
    assert pm.exp(0.0) == 1.0 and pm.exp(-800.0) == 0.0 and pm.exp(710.0) == math.inf
    assert pm.log(1.0) == 0.0 and pm.log(0.0) == -math.inf and math.isnan(pm.log(-1.0))
    assert math.isnan(pm.sin(math.inf)) and math.isnan(pm.exp(math.nan))
    assert pm.hypot(3.0, 4.0) == 5.0 and pm.hypot(math.inf, 1.0) == math.inf
    assert pm.hypot(1e300, 1e300) == math.hypot(1e300, 1e300)  # no overflow
    assert pm.power(0.0, 1.3) == 0.0 and pm.power(1.0, 7.7) == 1.0 and pm.power(5.0, 0) == 1.0
    with pytest.raises(ValueError, match="x >= 0"):
        pm.power(np.array([-1.0]), 0.5)


def test_float32_in_float32_out_and_correctly_rounded_power():
    """The camera's gamma table (``wag.world.colour.finish``): numpy's own float32 power is off
    by one ULP on some entries with AVX2 but not with AVX-512 (the pixel behind issue 25);
    computed in float64 and rounded once, every entry is the correctly rounded value."""
    lv = np.arange(256, dtype=np.float32) / 255.0
    for g in (0.85, 0.93, 1.0, 1.15):
        got = pm.power(lv, g)
        assert got.dtype == np.float32
        exact = np.array([np.float32(float(v) ** g) for v in lv])
        assert np.array_equal(got, exact), g
    assert pm.sin(np.zeros(3, np.float32)).dtype == np.float32
    assert isinstance(pm.exp(1.0), float) and isinstance(pm.hypot(3, 4), float)


#: sha256 of the functions' float64 bits on a fixed grid: the same on every IEEE-754 CPU
GOLDEN = "bd1d0cb9d9ac78eae7b951f58b5c53d351183a084de6a0f68522400d98e9fd6d"


def _grid_bytes() -> bytes:
    x = np.linspace(-50.0, 50.0, 4001)
    pos = np.linspace(1e-3, 300.0, 4001)
    parts = [pm.exp(x), pm.log(pos), *pm.sincos(x * 37.0), pm.tan(x / 40.0)]
    parts += [pm.arctan2(x, x[::-1] + 0.5), pm.hypot(x, pos), pm.power(pos, 1.37)]
    parts += [pm.gaussian_filter(np.outer(pm.sin(np.arange(40.0)), np.arange(30.0)), 2.5)]
    return b"".join(np.ascontiguousarray(p, np.float64).tobytes() for p in parts)


def test_bits_are_the_recorded_ones():
    """Any CPU, any numpy SIMD path (``.ci/run`` reruns this with x86-64-v2 vector units and
    glibc's non-FMA code): the same bits."""
    assert hashlib.sha256(_grid_bytes()).hexdigest() == GOLDEN


def test_filters_match_scipy_and_skimage_but_for_the_kernel():
    from scipy import ndimage as ndi
    from skimage.transform import resize as sk_resize

    img = np.random.default_rng(3).uniform(0, 255, (96, 80, 3))
    for mode in ("wrap", "mirror", "nearest"):
        a = pm.gaussian_filter(img, (1.5, 2.0, 0.0), mode=mode)
        b = ndi.gaussian_filter(img, (1.5, 2.0, 0.0), mode=mode)
        assert np.abs(a - b).max() < 1e-10, mode
    a = pm.resize(img, (32, 20))
    b = sk_resize(img, (32, 20), order=1, anti_aliasing=True, preserve_range=True)
    assert a.shape == b.shape == (32, 20, 3) and np.abs(a - b).max() < 1e-10
    up = pm.resize(img[:10, :10], (25, 25))  # upsampling: no anti-aliasing, as skimage
    ref = sk_resize(img[:10, :10], (25, 25), order=1, anti_aliasing=False, preserve_range=True)
    assert np.array_equal(up, ref)


# ---------------------------------------------------------------------------------------------
# The generator uses none of the CPU-dependent functions
# ---------------------------------------------------------------------------------------------

#: numpy functions whose kernels are chosen by instruction set (SVML and AVX512F code on
#: AVX-512 CPUs, the C library or numpy's AVX2 code elsewhere), and BLAS-backed products
_NP = {
    "sin", "cos", "tan", "exp", "exp2", "expm1", "log", "log2", "log10", "log1p", "power",
    "float_power", "arctan2", "arctan", "arcsin", "arccos", "tanh", "sinh", "cosh", "arcsinh",
    "arccosh", "arctanh", "hypot", "cbrt", "dot", "vdot", "inner", "matmul", "einsum",
    "tensordot", "linalg",
}  # fmt: skip
_MATH = {
    "sin", "cos", "tan", "exp", "expm1", "log", "log2", "log10", "log1p", "pow", "atan2",
    "atan", "asin", "acos", "hypot", "tanh", "sinh", "cosh", "cbrt", "dist",
}  # fmt: skip
#: the generator's modules; real.py and real_vigor.py read real imagery, pmath is the cure
_SKIP = {"pmath.py", "real.py", "real_vigor.py", "__init__.py"}


def _cpu_dependent_calls(path: Path) -> list[str]:
    out = []
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Attribute) and isinstance(node.value, ast.Name):
            if (node.value.id == "np" and node.attr in _NP) or (
                node.value.id == "math" and node.attr in _MATH
            ):
                out.append(f"{path.name}:{node.lineno} {node.value.id}.{node.attr}")
        elif isinstance(node, ast.BinOp) and isinstance(node.op, ast.MatMult):
            out.append(f"{path.name}:{node.lineno} @")
        elif isinstance(node, ast.BinOp) and isinstance(node.op, ast.Pow):
            if not (isinstance(node.right, ast.Constant) and isinstance(node.right.value, int)):
                out.append(f"{path.name}:{node.lineno} ** {ast.unparse(node.right)}")
        elif isinstance(node, ast.ImportFrom) and (node.module or "").startswith(
            ("skimage.filters", "skimage.transform", "scipy.ndimage")
        ):
            names = {a.name for a in node.names} - {"downscale_local_mean"}
            out += [f"{path.name}:{node.lineno} {node.module}.{n}" for n in sorted(names)]
    return out


def test_the_generator_calls_no_cpu_dependent_function():
    import wag.world

    root = Path(wag.world.__file__).parent
    found = [
        c for p in sorted(root.glob("*.py")) if p.name not in _SKIP for c in _cpu_dependent_calls(p)
    ]
    assert not found, f"use wag.world.pmath instead: {found}"


def test_the_scalar_path_gives_the_array_paths_bits():
    """Python numbers take a pure-Python path (the generator calls these on scalars thousands of
    times); it must give the same bits as the array path, special values included."""
    rng = np.random.default_rng(4)
    xs = np.concatenate(
        [
            rng.uniform(-50, 50, 3000),
            rng.uniform(-3000, 3000, 1000),
            np.exp(rng.uniform(-700, 700, 1000)),
            [0.0, -0.0, 1.0, -1.0, 709.78, 710.0, -745.0, -746.0, math.pi / 2, math.inf],
            [-math.inf, math.nan, 1e-310, 5e-324],
        ]
    )
    ys = rng.permutation(xs)

    def same(a, b) -> bool:
        return (math.isnan(a) and math.isnan(b)) or (
            a == b and math.copysign(1, a) == math.copysign(1, b)
        )

    with np.errstate(all="ignore"):
        arrays = {
            "exp": pm.exp(xs),
            "sin": pm.sin(xs),
            "cos": pm.cos(xs),
            "tan": pm.tan(xs),
            "log": pm.log(np.abs(xs)),
            "power": pm.power(np.abs(xs), 1.37),
            "arctan2": pm.arctan2(ys, xs),
            "hypot": pm.hypot(xs, ys),
        }
    for k, (x, y) in enumerate(zip(xs.tolist(), ys.tolist())):
        got = {
            "exp": pm.exp(x),
            "sin": pm.sin(x),
            "cos": pm.cos(x),
            "tan": pm.tan(x),
            "log": pm.log(abs(x)),
            "power": pm.power(abs(x), 1.37),
            "arctan2": pm.arctan2(y, x),
            "hypot": pm.hypot(x, y),
        }
        for name, v in got.items():
            assert isinstance(v, float), name
            assert same(v, float(arrays[name][k])), (name, x, y, v, arrays[name][k])
    assert pm.exp(np.float64(1.5)) == float(pm.exp(np.array([1.5]))[0])  # numpy float64 too
