"""Resampling schemes: unbiased offspring counts, variance ordering, agreement with a search."""

import numpy as np
import pytest

from wag.filter import RESAMPLERS, resample
from wag.filter.resampling import Workspace, indices_from_counts, stratified, systematic


def _weights(n: int, seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    w = rng.gamma(0.5, size=n)
    w[rng.random(n) < 0.2] = 0.0  # some zero weights
    return w / w.sum()


@pytest.mark.parametrize("name", sorted(RESAMPLERS))
def test_unbiased_offspring_counts(name: str) -> None:
    n, draws = 40, 20_000
    w = _weights(n, 1)
    rng = np.random.default_rng(7)
    counts = np.zeros((draws, n))
    for d in range(draws):
        idx = resample(w, rng, name)
        assert idx.shape == (n,) and idx.dtype == np.int64
        counts[d] = np.bincount(idx, minlength=n)
    mean = counts.mean(axis=0)
    # the multinomial variance bounds every scheme's per-particle variance here
    se = np.sqrt(n * w * (1 - w) / draws)
    np.testing.assert_array_less(np.abs(mean - n * w), 5 * se + 1e-12)
    assert np.all(counts[:, w == 0] == 0)  # a zero weight never reproduces


def test_systematic_has_lower_variance_than_multinomial() -> None:
    n, draws = 40, 5_000
    w = _weights(n, 2)
    var = {}
    for name in ("systematic", "multinomial", "stratified", "residual"):
        rng = np.random.default_rng(3)
        c = np.stack([np.bincount(resample(w, rng, name), minlength=n) for _ in range(draws)])
        var[name] = c.var(axis=0).sum()
    assert var["systematic"] < 0.5 * var["multinomial"]
    assert var["stratified"] < var["multinomial"]
    assert var["residual"] < var["multinomial"]


def test_systematic_and_stratified_match_a_binary_search() -> None:
    for seed in range(5):
        w = _weights(1000, 10 + seed)
        cdf = np.cumsum(w)
        u = np.random.default_rng(seed).random()
        ref = np.searchsorted(cdf, (np.arange(1000) + u) / 1000, side="right")
        np.testing.assert_array_equal(
            systematic(w, np.random.default_rng(seed), work=Workspace(1000)), np.minimum(ref, 999)
        )
        uj = np.random.default_rng(seed).random(1000)
        ref = np.searchsorted(cdf, (np.arange(1000) + uj) / 1000, side="right")
        np.testing.assert_array_equal(
            stratified(w, np.random.default_rng(seed)), np.minimum(ref, 999)
        )


def test_indices_from_counts_is_repeat() -> None:
    c = np.array([0, 3, 1, 0, 2, 0])
    np.testing.assert_array_equal(indices_from_counts(c), np.repeat(np.arange(6), c))


def test_single_particle_and_unknown_name() -> None:
    for name in RESAMPLERS:
        np.testing.assert_array_equal(
            resample(np.array([1.0]), np.random.default_rng(0), name), [0]
        )
    with pytest.raises(KeyError, match="valid names"):
        resample(np.array([1.0]), np.random.default_rng(0), "bogus")
