"""A small localisation set-up shared by the drive and bag tests (helpers, not tests): a random
network's checkpoint, its Singapore tile database, and drives exported from the Singapore
route, under a fresh data root."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import pytest
import torch

from wag.cli import main


def random_singapore(
    root: Path, n_steps: int, exports: Sequence[tuple[str, Sequence[str]]]
) -> tuple[Path, Path, pytest.MonkeyPatch]:
    """Under ``root``: ``random.pt`` (a seeded random network), ``tiles.npz`` (its Singapore
    database) and one ``wag world export-drive`` of ``n_steps`` steps per ``(name, extra
    argv)`` of ``exports``, with ``WAG_DATA`` at ``root/data``; returns the checkpoint, the
    database and the monkeypatch that set ``WAG_DATA`` (``undo()`` it after)."""
    from wag.nn import ModelConfig, SiameseNet, save_checkpoint

    torch.manual_seed(0)
    ckpt = save_checkpoint(root / "random.pt", SiameseNet(ModelConfig()), {"preset": "random"})
    mp = pytest.MonkeyPatch()
    mp.setenv("WAG_DATA", str(root / "data"))
    tiles = root / "tiles.npz"
    assert main(["embed", "singapore", str(ckpt), "--out", str(tiles), "--no-progress"]) == 0
    for name, extra in exports:
        argv = ["world", "export-drive", "singapore", str(root / name), "--world", "singapore"]
        argv += ["--steps", str(n_steps), "--checkpoint", str(ckpt), "-q", *extra]
        assert main(argv) == 0
    return ckpt, tiles, mp
