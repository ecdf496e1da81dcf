"""Losses against brute-force Python loops on small hand-made embeddings."""

from __future__ import annotations

import math

import pytest
import torch

from wag.nn.losses import (
    IGNORE,
    NEG,
    POS,
    SEMI,
    TrinomialParams,
    binomial_loss,
    info_nce,
    pair_labels,
    soft_margin_triplet,
    trinomial_loss,
)

DTYPES = [torch.float32, torch.float64]


def _embeddings(dtype, bg=4, ba=8, d=5, seed=0):
    g = torch.Generator().manual_seed(seed)
    eg = torch.nn.functional.normalize(torch.randn(bg, d, generator=g, dtype=dtype), dim=1)
    ea = torch.nn.functional.normalize(torch.randn(ba, d, generator=g, dtype=dtype), dim=1)
    return eg, ea


def _cos(u, v):
    return sum(a * b for a, b in zip(u, v)) / math.sqrt(
        sum(a * a for a in u) * sum(b * b for b in v)
    )


def _brute_multinomial(eg, ea, labels, p: TrinomialParams, with_semi: bool) -> float:
    sums = {POS: 0.0, SEMI: 0.0, NEG: 0.0}
    counts = {POS: 0, SEMI: 0, NEG: 0}
    for i in range(len(eg)):
        for j in range(len(ea)):
            lab = int(labels[i][j])
            s = _cos(eg[i].tolist(), ea[j].tolist())
            if lab == POS:
                sums[POS] += math.log(1 + math.exp(-p.a_p * (s - p.m_p)))
            elif lab == SEMI:
                sums[SEMI] += math.log(1 + math.exp(-p.a_s * (s - p.m_s)))
            elif lab == NEG:
                sums[NEG] += math.log(1 + math.exp(p.a_n * (s - p.m_n)))
            else:
                continue
            counts[lab] += 1
    out = sums[POS] / (counts[POS] * p.a_p) + sums[NEG] / (counts[NEG] * p.a_n)
    if with_semi and counts[SEMI]:
        out += sums[SEMI] / (counts[SEMI] * p.a_s)
    return out


@pytest.mark.parametrize("dtype", DTYPES)
def test_binomial_and_trinomial_match_brute_force(dtype):
    eg, ea = _embeddings(dtype)
    labels = pair_labels(4, with_semi=True)
    labels[0, 5] = IGNORE
    sim = eg @ ea.T
    p = TrinomialParams()
    tol = 1e-5 if dtype == torch.float32 else 1e-9
    assert binomial_loss(sim, labels).item() == pytest.approx(
        _brute_multinomial(eg, ea, labels, p, False), rel=tol
    )
    assert trinomial_loss(sim, labels).item() == pytest.approx(
        _brute_multinomial(eg, ea, labels, p, True), rel=tol
    )
    q = TrinomialParams(a_p=2.0, m_p=0.1, a_s=3.0, m_s=0.2, a_n=7.0, m_n=0.5)
    assert trinomial_loss(sim, labels, q).item() == pytest.approx(
        _brute_multinomial(eg, ea, labels, q, True), rel=tol
    )


@pytest.mark.parametrize("dtype", DTYPES)
def test_trinomial_equals_binomial_without_semi_pairs(dtype):
    eg, ea = _embeddings(dtype, ba=4)
    labels = pair_labels(4, with_semi=False)
    sim = eg @ ea.T
    t, b = trinomial_loss(sim, labels), binomial_loss(sim, labels)
    assert torch.isfinite(t)
    assert t.item() == b.item()
    assert t.dtype == dtype


def test_pair_labels_layout():
    lab = pair_labels(3, with_semi=True)
    assert lab.shape == (3, 6)
    for i in range(3):
        for j in range(6):
            expect = POS if j == i else SEMI if j == 3 + i else NEG
            assert lab[i, j] == expect


def test_stable_at_extreme_similarity():
    sim = torch.tensor([[1.0, -1.0], [1.0, 1.0]], dtype=torch.float32)
    labels = torch.tensor([[POS, NEG], [NEG, POS]])
    big = TrinomialParams(a_p=500.0, a_n=2000.0)
    val = binomial_loss(sim, labels, big)
    assert torch.isfinite(val)
    # negative pair at S = 1: softplus(2000 * 0.3) = 600 (no overflow), / (N_neg a_n) = 600 / 4000
    expect = (
        math.log1p(math.exp(-500)) * 2 / 1000 + (600.0 + math.log1p(math.exp(-2000 * 1.7))) / 4000
    )
    assert val.item() == pytest.approx(expect, rel=1e-5)


def _brute_triplet(eg, ea, labels, alpha):
    d2 = [
        [2 - 2 * _cos(eg[i].tolist(), ea[j].tolist()) for j in range(len(ea))]
        for i in range(len(eg))
    ]
    rows, cols = [], []
    for i in range(len(eg)):
        for j in range(len(ea)):
            if labels[i][j] != POS:
                continue
            for k in range(len(ea)):
                if labels[i][k] == NEG:
                    rows.append(math.log(1 + math.exp(alpha * (d2[i][j] - d2[i][k]))))
            for k in range(len(eg)):
                if labels[k][j] == NEG:
                    cols.append(math.log(1 + math.exp(alpha * (d2[i][j] - d2[k][j]))))
    return 0.5 * (sum(rows) / len(rows) + sum(cols) / len(cols))


def _brute_infonce(eg, ea, labels, tau):
    s = [
        [_cos(eg[i].tolist(), ea[j].tolist()) / tau for j in range(len(ea))] for i in range(len(eg))
    ]
    rows, cols = [], []
    for i in range(len(eg)):
        for j in range(len(ea)):
            if labels[i][j] != POS:
                continue
            den = sum(math.exp(s[i][k]) for k in range(len(ea)) if labels[i][k] in (POS, NEG))
            rows.append(-s[i][j] + math.log(den))
            den = sum(math.exp(s[k][j]) for k in range(len(eg)) if labels[k][j] in (POS, NEG))
            cols.append(-s[i][j] + math.log(den))
    return 0.5 * (sum(rows) / len(rows) + sum(cols) / len(cols))


@pytest.mark.parametrize("dtype", DTYPES)
def test_triplet_and_infonce_match_brute_force(dtype):
    eg, ea = _embeddings(dtype, bg=4, ba=8, seed=3)
    labels = pair_labels(4, with_semi=True)
    sim = eg @ ea.T
    tol = 1e-5 if dtype == torch.float32 else 1e-9
    assert soft_margin_triplet(sim, labels, 10.0).item() == pytest.approx(
        _brute_triplet(eg, ea, labels, 10.0), rel=tol
    )
    assert info_nce(sim, labels, 0.1).item() == pytest.approx(
        _brute_infonce(eg, ea, labels, 0.1), rel=tol
    )


@pytest.mark.parametrize("loss", [binomial_loss, trinomial_loss, soft_margin_triplet, info_nce])
def test_gradients_flow(loss):
    eg, ea = _embeddings(torch.float64)
    eg.requires_grad_(True)
    ea.requires_grad_(True)
    labels = pair_labels(4, with_semi=True)
    val = loss(eg @ ea.T, labels)
    val.backward()
    assert torch.isfinite(eg.grad).all() and eg.grad.abs().sum() > 0
    assert ea.grad.abs().sum() > 0
    # a gradient step lowers the loss
    with torch.no_grad():
        eg2, ea2 = eg - 1e-3 * eg.grad, ea - 1e-3 * ea.grad
    assert loss(eg2 @ ea2.T, labels).item() < val.item()


def test_semi_gradient_only_in_trinomial():
    eg, ea = _embeddings(torch.float64)
    ea.requires_grad_(True)
    labels = pair_labels(4, with_semi=True)
    labels[:, 4:] = torch.where(
        labels[:, 4:] == SEMI, SEMI, IGNORE
    )  # semi columns: only their semi pair
    binomial_loss(eg @ ea.T, labels).backward()
    assert ea.grad[4:].abs().sum() == 0
    ea.grad = None
    trinomial_loss(eg @ ea.T, labels).backward()
    assert ea.grad[4:].abs().sum() > 0


def test_shape_mismatch_is_refused():
    with pytest.raises(ValueError, match="same shape"):
        binomial_loss(torch.zeros(2, 3), torch.zeros(2, 2, dtype=torch.int64))
