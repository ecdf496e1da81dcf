"""The shipped checkpoints by name (no torch: configuration checks and ``--help`` use it)."""

from __future__ import annotations

from pathlib import Path

#: Where the shipped checkpoints live (committed to the repository).
CHECKPOINT_DIR = Path(__file__).resolve().parents[1] / "checkpoints"
#: Shipped checkpoint names: the networks of the experiments (trained on worlds 1000 and up), the
#: extra losses of the loss ablation, the seen-city reference (trained on the default world), and
#: the multi-style networks.
SHIPPED = (
    "baseline",
    "trinomial",
    "triplet",
    "infonce",
    "seen-city-baseline",
    "seen-city-trinomial",
    # issue 13: trained on the four VIGOR-like styles (Singapore's networks), and VIGOR's
    # cross-area protocol's pair, trained on two styles (manhattan, seattle) only
    "multi-baseline",
    "multi-trinomial",
    # issue 25: Singapore's fine-stage network (the triplet loss on the same four styles)
    "multi-triplet",
    "cross-baseline",
    "cross-trinomial",
    # issue 28: pose-aware networks for a limited field of view (wag.nn.pose, ReWAG)
    "rewag-fov90",
    "rewag-fov60-100-cross",
)


def resolve_checkpoint_path(path_or_name: str | Path) -> Path:
    """A shipped name (:data:`SHIPPED`) -> its file under :data:`CHECKPOINT_DIR`; anything else
    is a path."""
    if str(path_or_name) in SHIPPED:
        return CHECKPOINT_DIR / f"{path_or_name}.pt"
    return Path(path_or_name)
