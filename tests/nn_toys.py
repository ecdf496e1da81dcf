"""Toy image pairs for the network tests (helpers, not tests): no world needed."""

from __future__ import annotations

import numpy as np

from wag.nn.batches import ArrayPairs


def toy_pairs(n=96, seed=0, aerial_px=32, pano_hw=(16, 64)) -> ArrayPairs:
    """Each sample: a random colour seen (noisily) in its ground and aerial images."""
    rng = np.random.default_rng(seed)
    col = rng.integers(0, 256, size=(n, 1, 1, 3))
    noise = lambda shape: rng.normal(0, 20, size=shape)  # noqa: E731
    ground = np.clip(col + noise((n, *pano_hw, 3)), 0, 255).astype(np.uint8)
    pos = np.clip(col + noise((n, aerial_px, aerial_px, 3)), 0, 255).astype(np.uint8)
    semi = np.clip(0.7 * col + noise((n, aerial_px, aerial_px, 3)), 0, 255).astype(np.uint8)
    xy = np.stack([np.arange(n) * 500.0, np.zeros(n)], axis=1)
    return ArrayPairs(ground, pos, semi, xy, np.full((n, 2), 20.0), footprint_m=60.0, name="toy")
