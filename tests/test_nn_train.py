"""Validation during training: recall@k of the validation pairs, by brute force, and through the
retrieval module's one rule for ties."""

from __future__ import annotations

import numpy as np
import torch
from nn_toys import toy_pairs

from wag.nn.batches import collate
from wag.nn.train import make_loss, train_config, validate
from wag.retrieval import ranks_of_true

CONF = train_config(
    "tiny",
    {
        "data": {"aerial_px": 32, "pano_hw": [16, 64]},
        "optim": {"batch_size": 16},
        "loss": {"semi_in_batch": True},
        "device": "cpu",
    },
)


class Fixed(torch.nn.Module):
    """A 'network' embedding each image by the colour of its first pixel (the toy colour plus
    noise), or, ``collapsed``, every image by the same unit vector: every similarity ties."""

    def __init__(self, collapsed: bool = False) -> None:
        super().__init__()
        self.collapsed = collapsed

    def embed(self, x: torch.Tensor) -> torch.Tensor:
        e = x[:, :, 0, 0] - 0.5
        if self.collapsed:
            e = torch.ones_like(e)
        return torch.nn.functional.normalize(e, dim=1)

    def forward(self, ground: torch.Tensor, aerial: torch.Tensor):
        return self.embed(ground), self.embed(aerial)


def _sims(model: Fixed, ds) -> tuple[np.ndarray, np.ndarray]:
    b = collate([ds[k] for k in range(len(ds))], True)
    g, a = model(b.ground, b.aerial)
    return (g @ a[: b.size].T).numpy(), (g @ a[b.size :].T).numpy()


def test_validation_recall_matches_a_brute_force_loop() -> None:
    ds = toy_pairs(40, 3)
    model = Fixed()
    out = validate(model, ds, CONF, make_loss(CONF["loss"]), torch.device("cpu"))
    for name, sim in zip(("pos", "semi"), _sims(model, ds)):
        n = len(sim)
        ranks = [sum(sim[i, j] > sim[i, i] for j in range(n)) for i in range(n)]
        off = ~np.eye(n, dtype=bool)
        assert not np.any((sim == np.diag(sim)[:, None]) & off)  # no ties: every rule agrees
        assert out[f"val_{name}_r1"] == sum(r < 1 for r in ranks) / n
        assert out[f"val_{name}_r5"] == sum(r < 5 for r in ranks) / n
        assert abs(out[f"val_{name}_sim"] - float(np.mean(np.diag(sim)))) < 1e-6
    assert 0.0 < out["val_pos_r1"] < 1.0  # the toy colours are informative, not perfect


def test_validation_counts_ties_as_retrieval_does() -> None:
    """A collapsed network ties every similarity: validation must score it with the retrieval
    module's rule (one rule for ties everywhere), not one of its own."""
    ds = toy_pairs(40, 3)
    model = Fixed(collapsed=True)
    out = validate(model, ds, CONF, make_loss(CONF["loss"]), torch.device("cpu"))
    for name, sim in zip(("pos", "semi"), _sims(model, ds)):
        assert np.ptp(sim) == 0.0
        ranks = ranks_of_true(sim, np.arange(len(sim)))
        assert out[f"val_{name}_r1"] == float(np.mean(ranks < 1))
        assert out[f"val_{name}_r5"] == float(np.mean(ranks < 5))
