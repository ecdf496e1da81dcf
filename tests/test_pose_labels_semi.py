"""``loss.semi_as_positive`` (issue 28): the off-centre tile at the right heading bin becomes a
positive, and nothing else of the pose labels changes."""

import torch

from wag.nn.losses import POS, SEMI
from wag.nn.pose_data import pose_labels


def test_semi_as_positive_turns_only_the_semi_tiles_right_bin_into_a_positive() -> None:
    bins, k = torch.tensor([0, 5, 15]), 16
    base = pose_labels(bins, k, True, True)
    pos = pose_labels(bins, k, True, True, semi_as_positive=True)
    b = len(bins)
    changed = (base != pos).nonzero().tolist()
    # ground i, column B K + i K + bins[i]: its own semi-positive tile at its own bin
    assert changed == [[i, b * k + i * k + int(bins[i])] for i in range(b)]
    assert all(int(base[i, j]) == SEMI and int(pos[i, j]) == POS for i, j in changed)
