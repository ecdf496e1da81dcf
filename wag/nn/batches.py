"""VIGOR-style batches: non-overlapping samples, joint augmentation, tensors.

A batch holds ``B`` samples; sample ``i`` contributes its ground panorama, its positive aerial
image and (when the loss uses it) its semi-positive aerial image. All other aerial images of the
batch are negatives (:func:`wag.nn.losses.pair_labels`), so no two samples of a batch may
overlap on the ground: :func:`non_overlapping_batches` keeps every pair of locations of a batch
at least ``min_sep_m`` apart (Chebyshev distance). The default separation, two footprints, keeps
all aerial images of one sample (each within one footprint of its location) clear of every other
sample's.

Joint augmentation keeps the views consistent: rotating the aerial images by ``k`` quarter
turns clockwise rolls the north-aligned panorama by ``k W / 4`` columns; mirroring east-west
reverses the azimuth.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import torch

from wag.data.pairs import PairDataset, PairSample
from wag.nn.model import to_input


def non_overlapping_batches(
    locations_xy: np.ndarray,
    batch_size: int,
    min_sep_m: float,
    rng: np.random.Generator,
    *,
    drop_last: bool = True,
) -> list[np.ndarray]:
    """Shuffle sample indices into batches whose locations are pairwise ``>= min_sep_m`` apart.

    Greedy first fit over a random order: each index joins the first open batch it does not
    conflict with (Chebyshev distance ``< min_sep_m`` to a member), else opens a new one.

    Args:
        locations_xy: ``(N, 2)`` float metres.
        batch_size: samples per batch.
        min_sep_m: minimum Chebyshev separation in metres.
        rng: the shuffling generator.
        drop_last: leave out batches that did not fill up.

    Returns:
        list of ``(batch_size,)`` int64 index arrays (full batches first, in fill order).
    """
    xy = np.asarray(locations_xy, dtype=np.float64)
    if xy.ndim != 2 or xy.shape[1] != 2:
        raise ValueError(f"locations_xy must be (N, 2); got {xy.shape}")
    if batch_size < 1:
        raise ValueError(f"batch_size must be at least 1; got {batch_size}")
    order = rng.permutation(len(xy))
    open_batches: list[list[int]] = []
    done: list[np.ndarray] = []
    for k in order:
        for members in open_batches:
            d = np.max(np.abs(xy[members] - xy[k]), axis=1)
            if np.all(d >= min_sep_m):
                members.append(int(k))
                if len(members) == batch_size:
                    done.append(np.array(members, dtype=np.int64))
                    open_batches.remove(members)
                break
        else:
            open_batches.append([int(k)])
            if batch_size == 1:
                done.append(np.array(open_batches.pop(), dtype=np.int64))
    if not drop_last:
        done += [np.array(m, dtype=np.int64) for m in open_batches if m]
    return done


def rotate_views(
    ground: np.ndarray, aerials: Sequence[np.ndarray], k: int, flip: bool
) -> tuple[np.ndarray, list[np.ndarray]]:
    """Apply one rigid motion of the plane to a sample's views, consistently.

    Args:
        ground: ``(H, W, 3)`` north-aligned panorama (column 0 north, azimuth clockwise).
        aerials: ``(S, S, 3)`` north-up aerial images.
        k: quarter turns clockwise (0-3) of the world about the location.
        flip: first mirror the world east-west.

    Returns:
        the transformed panorama and aerial images (new arrays).
    """
    width = ground.shape[1]
    if width % 4:
        raise ValueError(
            f"panorama width {width} must be a multiple of 4 to rotate by quarter turns"
        )
    g = ground
    out = list(aerials)
    if flip:
        g = np.roll(g[:, ::-1], 1, axis=1)  # azimuth a -> -a (column c -> W - c)
        out = [a[:, ::-1] for a in out]
    if k % 4:
        g = np.roll(g, (k % 4) * width // 4, axis=1)  # what was at azimuth a is now at a + 90 k
        out = [np.rot90(a, -(k % 4), axes=(0, 1)) for a in out]
    return np.ascontiguousarray(g), [np.ascontiguousarray(a) for a in out]


@dataclass
class Batch:
    """Tensors of one batch: ``ground (B,3,Hg,Wg)``, ``aerial (B or 2B,3,S,S)`` float in [0, 1]."""

    ground: torch.Tensor
    aerial: torch.Tensor
    with_semi: bool

    @property
    def size(self) -> int:
        return int(self.ground.shape[0])


def collate(
    samples: Sequence[PairSample],
    with_semi: bool,
    augment_rng: np.random.Generator | None = None,
    device: torch.device | str = "cpu",
) -> Batch:
    """Stack samples into a :class:`Batch`: aerial columns = positives, then semi-positives."""
    grounds, pos, semi = [], [], []
    for s in samples:
        views = [s.aerial_pos, s.aerial_semi] if with_semi else [s.aerial_pos]
        g = s.ground
        if augment_rng is not None:
            g, views = rotate_views(
                g, views, int(augment_rng.integers(4)), bool(augment_rng.integers(2))
            )
        grounds.append(g)
        pos.append(views[0])
        if with_semi:
            semi.append(views[1])
    aerial = np.stack(pos + semi)
    return Batch(to_input(np.stack(grounds), device), to_input(aerial, device), with_semi)


class ArrayPairs:
    """An in-memory :class:`~wag.data.pairs.PairDataset` of pre-rendered samples.

    Arrays: ``ground (N,Hg,Wg,3)``, ``aerial_pos`` and ``aerial_semi`` ``(N,S,S,3)`` uint8,
    ``xy`` and ``semi_offset_xy`` ``(N,2)`` float64 metres.
    """

    def __init__(
        self,
        ground: np.ndarray,
        aerial_pos: np.ndarray,
        aerial_semi: np.ndarray,
        xy: np.ndarray,
        semi_offset_xy: np.ndarray,
        footprint_m: float,
        name: str = "pairs",
        world_version: str | None = None,
        world_identity: dict | None = None,
        worlds: list[dict] | None = None,
    ) -> None:
        n = len(ground)
        for label, a in (
            ("aerial_pos", aerial_pos),
            ("aerial_semi", aerial_semi),
            ("xy", xy),
            ("semi_offset_xy", semi_offset_xy),
        ):
            if len(a) != n:
                raise ValueError(f"ArrayPairs {name}: {label} has {len(a)} rows, ground has {n}")
        self.ground, self.aerial_pos, self.aerial_semi = ground, aerial_pos, aerial_semi
        self.locations_xy = np.asarray(xy, dtype=np.float64)
        self.semi_offset_xy = np.asarray(semi_offset_xy, dtype=np.float64)
        self.footprint_m = float(footprint_m)
        self.name = name
        self.world_version = world_version
        self.world_identity = dict(world_identity or {})
        #: the worlds the samples come from: ``[{"preset", "seed", "difficulty"}, ...]``
        self.worlds = list(worlds or [])

    def __len__(self) -> int:
        return len(self.ground)

    def __getitem__(self, k: int) -> PairSample:
        return PairSample(
            self.ground[k],
            self.aerial_pos[k],
            self.aerial_semi[k],
            self.locations_xy[k],
            self.semi_offset_xy[k],
            self.footprint_m,
            f"{self.name}/{k}",
        )

    @classmethod
    def from_dataset(
        cls, ds: PairDataset, name: str = "pairs", progress: bool = False
    ) -> ArrayPairs:
        """Render every sample of ``ds`` once into memory."""
        from tqdm.auto import tqdm

        samples = [ds[k] for k in tqdm(range(len(ds)), desc=f"render {name}", disable=not progress)]
        return cls(*stack_samples(samples), footprint_m=ds.footprint_m, name=name)

    def arrays(self) -> dict[str, np.ndarray]:
        return {
            "ground": self.ground,
            "aerial_pos": self.aerial_pos,
            "aerial_semi": self.aerial_semi,
            "xy": self.locations_xy,
            "semi_offset_xy": self.semi_offset_xy,
        }


def stack_samples(samples: Sequence[PairSample]) -> tuple[np.ndarray, ...]:
    """``(ground, aerial_pos, aerial_semi, xy, semi_offset_xy)`` stacked arrays."""
    return (
        np.stack([s.ground for s in samples]),
        np.stack([s.aerial_pos for s in samples]),
        np.stack([s.aerial_semi for s in samples]),
        np.stack([np.asarray(s.xy, dtype=np.float64) for s in samples]),
        np.stack([np.asarray(s.semi_offset_xy, dtype=np.float64) for s in samples]),
    )


def hard_negatives(
    sim: np.ndarray, locations_xy: np.ndarray, min_sep_m: float, k: int, chunk: int = 1024
) -> np.ndarray:
    """The ``k`` hardest admissible negatives of every sample.

    Args:
        sim: ``(N, N)`` similarity of ground ``i`` (row) to positive aerial image ``j`` (column);
            rows are processed in chunks of ``chunk``.
        locations_xy: ``(N, 2)`` metres; samples closer than ``min_sep_m`` (Chebyshev) to ``i``,
            ``i`` itself included, overlap it and are never its negatives.
        k: neighbours kept per sample.

    Returns:
        ``(N, k)`` int64, hardest first; ``-1`` pads rows with fewer than ``k`` admissible samples.
    """
    sim = np.asarray(sim, dtype=np.float32)
    xy = np.asarray(locations_xy, dtype=np.float64)
    n = len(xy)
    if sim.shape != (n, n):
        raise ValueError(f"sim must be ({n}, {n}) for {n} locations; got {sim.shape}")
    k = int(min(k, max(0, n - 1)))
    out = np.full((n, k), -1, dtype=np.int64)
    if k == 0:
        return out
    for start in range(0, n, chunk):
        rows = slice(start, min(n, start + chunk))
        s = sim[rows].copy()
        d = np.max(np.abs(xy[rows, None, :] - xy[None, :, :]), axis=2)
        s[d < min_sep_m] = -np.inf
        top = np.argpartition(-s, k - 1, axis=1)[:, :k]
        order = np.argsort(-np.take_along_axis(s, top, axis=1), axis=1, kind="stable")
        top = np.take_along_axis(top, order, axis=1)
        top[~np.isfinite(np.take_along_axis(s, top, axis=1))] = -1
        out[rows] = top
    return out


def mined_batches(
    locations_xy: np.ndarray,
    neighbours: np.ndarray,
    batch_size: int,
    min_sep_m: float,
    rng: np.random.Generator,
    hard_frac: float,
) -> list[np.ndarray]:
    """Batches built around hard negatives (VIGOR's mining, within the non-overlap rule).

    Each batch starts from a random unused anchor and grows breadth-first through the
    :func:`hard_negatives` lists of its members until ``round(hard_frac * batch_size)`` samples
    are in; the rest of the batch is filled at random. Every sample is used at most once per
    epoch and every pair of a batch stays ``>= min_sep_m`` apart, as in
    :func:`non_overlapping_batches`; batches that cannot fill up are dropped.

    Args:
        neighbours: ``(N, k)`` hardest negatives per sample, ``-1`` padded.
        hard_frac: share of each batch taken from the hard-negative lists (0: random batches).

    Returns:
        list of ``(batch_size,)`` int64 index arrays.
    """
    xy = np.asarray(locations_xy, dtype=np.float64)
    nb = np.asarray(neighbours, dtype=np.int64)
    n = len(xy)
    if nb.ndim != 2 or len(nb) != n:
        raise ValueError(f"neighbours must be (N, k) with N = {n}; got {nb.shape}")
    if not 0.0 <= hard_frac <= 1.0:
        raise ValueError(f"hard_frac must lie in [0, 1]; got {hard_frac}")
    n_hard = max(1, int(round(hard_frac * batch_size)))
    used = np.zeros(n, bool)
    order = rng.permutation(n)
    pos_in_order = 0
    done: list[np.ndarray] = []
    while True:
        while pos_in_order < n and used[order[pos_in_order]]:
            pos_in_order += 1
        if pos_in_order >= n:
            break
        anchor = int(order[pos_in_order])
        used[anchor] = True
        members = _grow_hard([anchor], nb, used, xy, n_hard, min_sep_m)
        _fill_from(members, order[pos_in_order:], used, xy, batch_size, min_sep_m)
        if len(members) == batch_size:
            done.append(np.array(members, dtype=np.int64))
    return done


def _fits(xy: np.ndarray, members: list[int], j: int, min_sep_m: float) -> bool:
    """Whether sample ``j`` lies ``>= min_sep_m`` (Chebyshev) from every one of ``members``."""
    return bool(np.all(np.max(np.abs(xy[members] - xy[j]), axis=1) >= min_sep_m))


def _grow_hard(
    members: list[int],
    nb: np.ndarray,
    used: np.ndarray,
    xy: np.ndarray,
    n_hard: int,
    min_sep_m: float,
) -> list[int]:
    """``members`` (the anchor) grown breadth-first through the hard-negative lists ``nb`` to at
    most ``n_hard`` unused samples that fit; each one taken is marked in ``used``."""
    queue = list(members)
    while queue and len(members) < n_hard:
        m = queue.pop(0)
        for j in nb[m]:
            if len(members) >= n_hard:
                break
            if j >= 0 and not used[j] and _fits(xy, members, int(j), min_sep_m):
                members.append(int(j))
                used[j] = True
                queue.append(int(j))
    return members


def _fill_from(
    members: list[int],
    candidates: np.ndarray,
    used: np.ndarray,
    xy: np.ndarray,
    batch_size: int,
    min_sep_m: float,
) -> None:
    """Fill ``members`` up to ``batch_size`` with the unused ``candidates`` that fit, in order,
    marking each one taken in ``used``."""
    for j in candidates:
        if len(members) >= batch_size:
            break
        if not used[j] and _fits(xy, members, int(j), min_sep_m):
            members.append(int(j))
            used[j] = True
