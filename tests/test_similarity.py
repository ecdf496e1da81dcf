"""TileEmbeddings: every storage dtype against a float64 dot product with explicit loops."""

import numpy as np
import pytest

from wag.similarity import TileEmbeddings


def _unit(x: np.ndarray) -> np.ndarray:
    return (x / np.linalg.norm(x, axis=-1, keepdims=True)).astype(np.float32)


@pytest.fixture(scope="module")
def data():
    rng = np.random.default_rng(0)
    tiles = _unit(rng.standard_normal((3000, 64)))
    queries = _unit(tiles[:4] + 0.3 * rng.standard_normal((4, 64)))
    return tiles, queries


# bound on |s - s_exact|: float32 rounding; bf16 rounding of the inputs and of the result
# (8 significant bits); int8: half a quantisation step per element of tile and query
TOL = {"float32": 1e-6, "bfloat16": 1.2e-2, "int8": 2e-2}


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
    np.testing.assert_allclose(batch[:, :50], exact, atol=TOL[dtype])
    for i, q in enumerate(queries):
        one = te.similarity(q)
        assert one.shape == (3000,) and one.dtype == np.float32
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
