"""Metric-learning losses as short pure functions of a similarity matrix and pair labels.

Every loss takes

* ``sim``: ``(Bg, Ba)`` float tensor, cosine similarity between ``Bg`` ground embeddings
  (rows) and ``Ba`` aerial embeddings (columns), in ``[-1, 1]``;
* ``labels``: ``(Bg, Ba)`` int tensor with :data:`POS` (the aerial image centred on the ground
  location), :data:`SEMI` (an aerial image in which the location is off centre, outside the
  central ``W/4`` box), :data:`NEG` (any other aerial image of the batch) or :data:`IGNORE`.

and returns a scalar tensor. All terms use ``softplus`` (``log(1 + exp(x))`` computed
stably), so large margins never overflow. A class with no pair in the batch contributes
exactly zero (never NaN).

The binomial and trinomial losses follow the paper (Eq. 1-2, Table ``loss_params``) and the
binomial loss of Zhu et al. (2021) that it extends::

    L_pos  = sum softplus(-a_p (S_pos  - m_p)) / (N_pos  a_p)
    L_semi = sum softplus(-a_s (S_semi - m_s)) / (N_semi a_s)
    L_neg  = sum softplus( a_n (S_neg  - m_n)) / (N_neg  a_n)
    L_binomial  = L_pos + L_neg
    L_trinomial = L_pos + L_semi + L_neg

:func:`soft_margin_triplet` is VIGOR's weighted soft-margin triplet loss and
:func:`info_nce` a symmetric InfoNCE, the two other baselines of the ablation.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
import torch.nn.functional as F

POS = 1
SEMI = 2
NEG = 0
IGNORE = -1


@dataclass(frozen=True)
class TrinomialParams:
    """Table ``loss_params`` of the paper: weights ``a`` and average similarities ``m``."""

    a_p: float = 5.0
    m_p: float = 0.0
    a_s: float = 6.0
    m_s: float = 0.3
    a_n: float = 20.0
    m_n: float = 0.7


def pair_labels(
    n_ground: int, with_semi: bool, *, device: torch.device | str | None = None
) -> torch.Tensor:
    """Labels of a VIGOR-style batch.

    The aerial columns are the ``n_ground`` positive images in sample order, followed (when
    ``with_semi``) by the ``n_ground`` semi-positive images in sample order. Ground ``i`` is
    :data:`POS` with column ``i``, :data:`SEMI` with column ``n_ground + i`` and :data:`NEG`
    with every other column.

    Returns:
        ``(n_ground, n_ground * (2 if with_semi else 1))`` int64.
    """
    if n_ground < 1:
        raise ValueError(f"n_ground must be at least 1; got {n_ground}")
    eye = torch.eye(n_ground, dtype=torch.int64, device=device)
    pos = eye * POS
    if not with_semi:
        return pos
    return torch.cat([pos, eye * SEMI], dim=1)


def _check(sim: torch.Tensor, labels: torch.Tensor) -> None:
    if sim.ndim != 2 or sim.shape != labels.shape:
        raise ValueError(
            "sim and labels must be 2-D of the same shape; "
            f"got {tuple(sim.shape)} and {tuple(labels.shape)}"
        )


def _term(sim: torch.Tensor, mask: torch.Tensor, sign: float, a: float, m: float) -> torch.Tensor:
    """``sum(softplus(sign * a * (S - m)) over mask) / (N a)``; zero when the mask is empty."""
    values = F.softplus(sign * a * (sim[mask] - m))
    n = values.numel()
    if n == 0:
        return sim.sum() * 0.0  # keeps dtype, device and the graph
    return values.sum() / (n * a)


def binomial_loss(
    sim: torch.Tensor, labels: torch.Tensor, params: TrinomialParams = TrinomialParams()
) -> torch.Tensor:
    """``L_pos + L_neg`` (Zhu et al. 2021). :data:`SEMI` and :data:`IGNORE` pairs are left out."""
    _check(sim, labels)
    return _term(sim, labels == POS, -1.0, params.a_p, params.m_p) + _term(
        sim, labels == NEG, 1.0, params.a_n, params.m_n
    )


def trinomial_loss(
    sim: torch.Tensor, labels: torch.Tensor, params: TrinomialParams = TrinomialParams()
) -> torch.Tensor:
    """``L_binomial + L_semi`` (the paper's Eq. 1-2). Equals :func:`binomial_loss` without SEMI
    pairs."""
    _check(sim, labels)
    return binomial_loss(sim, labels, params) + _term(
        sim, labels == SEMI, -1.0, params.a_s, params.m_s
    )


def soft_margin_triplet(
    sim: torch.Tensor, labels: torch.Tensor, alpha: float = 10.0
) -> torch.Tensor:
    """VIGOR's weighted soft-margin triplet loss on squared Euclidean distance, both directions.

    For L2-normalised embeddings ``d^2 = 2 - 2 S``. Every (positive, negative) combination
    sharing the positive's ground image (row direction: ground anchor) or the positive's aerial
    image (column direction: aerial anchor) contributes ``softplus(alpha (d^2_pos - d^2_neg))``;
    each direction is averaged over its triplets and the two directions are averaged.
    :data:`SEMI` and :data:`IGNORE` pairs take no part.
    """
    _check(sim, labels)
    d2 = 2.0 - 2.0 * sim
    pos = labels == POS
    neg = labels == NEG
    gi, aj = torch.nonzero(pos, as_tuple=True)
    if gi.numel() == 0:
        return sim.sum() * 0.0
    d_pos = d2[gi, aj]  # (P,)
    # ground anchor: negatives in the positive's row
    row = alpha * (d_pos[:, None] - d2[gi, :])  # (P, Ba)
    row_mask = neg[gi, :]
    # aerial anchor: negatives in the positive's column
    col = alpha * (d_pos[:, None] - d2[:, aj].T)  # (P, Bg)
    col_mask = neg[:, aj].T
    terms = []
    for x, m in ((row, row_mask), (col, col_mask)):
        if m.any():
            terms.append(F.softplus(x[m]).mean())
    if not terms:
        return sim.sum() * 0.0
    return sum(terms) / len(terms)


def info_nce(sim: torch.Tensor, labels: torch.Tensor, temperature: float = 0.1) -> torch.Tensor:
    """Symmetric InfoNCE on cosine similarity divided by ``temperature``.

    Row direction: each ground image with a positive column is classified among its
    :data:`POS` and :data:`NEG` columns; column direction: each positive aerial column among its
    :data:`POS` and :data:`NEG` rows. :data:`SEMI` and :data:`IGNORE` pairs are masked out of
    the softmax. The two cross-entropies (means over anchors) are averaged.
    """
    _check(sim, labels)
    pos = labels == POS
    valid = pos | (labels == NEG)
    logits = (sim / temperature).masked_fill(~valid, float("-inf"))
    gi, aj = torch.nonzero(pos, as_tuple=True)
    if gi.numel() == 0:
        return sim.sum() * 0.0
    row = torch.logsumexp(logits[gi, :], dim=1) - logits[gi, aj]
    col = torch.logsumexp(logits[:, aj], dim=0) - logits[gi, aj]
    return 0.5 * (row.mean() + col.mean())


LOSSES = {
    "binomial": binomial_loss,
    "trinomial": trinomial_loss,
    "triplet": soft_margin_triplet,
    "infonce": info_nce,
}


def get_loss(name: str):
    """Look up a loss by name: ``binomial``, ``trinomial``, ``triplet`` or ``infonce``."""
    try:
        return LOSSES[name]
    except KeyError:
        raise ValueError(f"unknown loss {name!r}; valid losses: {sorted(LOSSES)}") from None
