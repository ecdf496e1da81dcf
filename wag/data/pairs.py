"""The one sample type every pair dataset yields (synthetic world, VIGOR, fetched imagery).

A training/evaluation sample is a ground panorama with its positive aerial image (centred on
the ground location) and a semi-positive aerial image (a crop in which the location is off
centre, outside the central W/4 box: the paper's Fig. pos_semi). All other aerial images in a
batch act as negatives, so a sampler must keep the samples of one batch apart on the ground.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol, runtime_checkable

import numpy as np


@dataclass(frozen=True)
class PairSample:
    """One ground/aerial sample.

    Attributes:
        ground: ``(Hg, Wg, 3)`` uint8 360-degree equirectangular panorama, north-aligned
            (column 0 faces north, azimuth increases clockwise: east at ``Wg / 4``).
        aerial_pos: ``(S, S, 3)`` uint8 aerial image centred on the ground location, north up.
        aerial_semi: ``(S, S, 3)`` uint8 aerial image of the same footprint in which the ground
            location is off centre (outside the central box ``|dx|, |dy| < W/4``).
        xy: ``(2,)`` float64 ground location, east/north metres in the dataset's local frame.
        semi_offset_xy: ``(2,)`` float64 metres: ground location minus the centre of
            ``aerial_semi`` (east, north).
        footprint_m: ground width in metres covered by one aerial image.
        key: a stable identifier of the sample (for logs and error messages).
    """

    ground: np.ndarray
    aerial_pos: np.ndarray
    aerial_semi: np.ndarray
    xy: np.ndarray
    semi_offset_xy: np.ndarray
    footprint_m: float
    key: str


@runtime_checkable
class PairDataset(Protocol):
    """What training and retrieval evaluation need from a dataset."""

    #: ``(N, 2)`` float64 metres: sample locations, so a sampler can keep a batch apart.
    locations_xy: np.ndarray
    #: ground width of one aerial image in metres (the overlap radius for batching).
    footprint_m: float

    def __len__(self) -> int: ...

    def __getitem__(self, k: int) -> PairSample: ...
