"""Train / validation / test regions of a world and ground locations sampled on its streets.

The regions are disjoint boxes of whole grid tiles (``splits`` in :mod:`wag.world.config`):
``test`` and ``val`` are single boxes; ``train`` is the rest of the grid minus a guard band of
``guard_tiles`` tiles around both, decomposed into boxes. Chicago: test = tile rows 160-207,
columns 40-87 (48 x 48 = 2,304 tiles, 2.88 km square, residential and industrial districts in
the south-west), val = rows 40-71, columns 40-71 (32 x 32), guard 4 tiles (240 m).
Singapore: test = rows 0-5, columns 10-15; val = rows 10-13, columns 0-3; guard 1 tile.
"""

from __future__ import annotations

import numpy as np

from wag.world.vocab import MARK_W, MARK_Y, ROAD

SPLITS = ("train", "val", "test")


def _tile_boxes(world) -> dict[str, list[tuple[int, int, int, int]]]:
    s = world.config["splits"]
    R, C = world.grid.rows, world.grid.cols
    test, val, g = tuple(s["test"]), tuple(s["val"]), int(s["guard_tiles"])
    for name, b in (("test", test), ("val", val)):
        if not (0 <= b[0] < b[2] <= R and 0 <= b[1] < b[3] <= C):
            raise ValueError(
                f"splits.{name} = {list(b)} is not a tile box inside the {R} x {C} grid"
            )
    excl = [
        (max(0, b[0] - g), max(0, b[1] - g), min(R, b[2] + g), min(C, b[3] + g))
        for b in (test, val)
    ]
    rows = sorted({0, R, *[e[0] for e in excl], *[e[2] for e in excl]})
    cols = sorted({0, C, *[e[1] for e in excl], *[e[3] for e in excl]})
    train = []
    for r0, r1 in zip(rows[:-1], rows[1:]):
        run = None
        for c0, c1 in zip(cols[:-1], cols[1:]):
            blocked = any(e[0] <= r0 and r1 <= e[2] and e[1] <= c0 and c1 <= e[3] for e in excl)
            if not blocked:
                run = (r0, run[1] if run else c0, r1, c1)
            elif run:
                train.append(run)
                run = None
        if run:
            train.append(run)
    return {"train": train, "val": [val], "test": [test]}


def split_regions(world) -> dict[str, list[tuple[float, float, float, float]]]:
    """Split name -> list of disjoint ``(x_min, y_min, x_max, y_max)`` boxes (metres)."""
    x0, _, _, y1 = world.grid.bounds
    W = world.grid.tile_m
    return {
        k: [(x0 + b[1] * W, y1 - b[2] * W, x0 + b[3] * W, y1 - b[0] * W) for b in v]
        for k, v in _tile_boxes(world).items()
    }


def _check(split: str) -> None:
    if split not in SPLITS:
        raise ValueError(f"unknown split {split!r}; valid splits: {list(SPLITS)}")


def in_split(world, xy: np.ndarray, split: str) -> np.ndarray:
    """``(N,)`` bool: points inside the split's boxes."""
    _check(split)
    return _in_boxes(np.asarray(xy, dtype=np.float64).reshape(-1, 2), split_regions(world)[split])


def _in_boxes(xy: np.ndarray, boxes: list[tuple[float, float, float, float]]) -> np.ndarray:
    out = np.zeros(len(xy), bool)
    for a, b, c, d in boxes:
        out |= (xy[:, 0] >= a) & (xy[:, 0] < c) & (xy[:, 1] > b) & (xy[:, 1] <= d)
    return out


def tile_indices_of_split(world, split: str) -> np.ndarray:
    """Sorted flat indices of the grid tiles inside the split's boxes."""
    _check(split)
    out = []
    for r0, c0, r1, c1 in _tile_boxes(world)[split]:
        i, j = np.meshgrid(np.arange(r0, r1), np.arange(c0, c1), indexing="ij")
        out.append((i * world.grid.cols + j).ravel())
    return np.sort(np.concatenate(out)).astype(np.int64)


def _intersect(a: list[tuple], b: list[tuple]) -> list[tuple[float, float, float, float]]:
    out = []
    for p in a:
        for q in b:
            box = (max(p[0], q[0]), max(p[1], q[1]), min(p[2], q[2]), min(p[3], q[3]))
            if box[2] > box[0] and box[3] > box[1]:
                out.append(box)
    return out


def patch_boxes(
    world, split: str, n_patches: int, patch_chunks: int, rng: np.random.Generator
) -> list[tuple[float, float, float, float]]:
    """``n_patches`` square windows of ``patch_chunks x patch_chunks`` world chunks, aligned to
    the chunk lattice, each around a street location drawn uniformly over the split's streets
    (so a patch never falls in the lake), intersected with the split (metre boxes, disjoint
    from the other splits).

    Training on many worlds samples each world in a few patches, so a world costs the chunks of
    its patches (seconds) rather than the whole city's (minutes), while the patches of many
    worlds still cover every kind of district in proportion to its area.
    """
    _check(split)
    if n_patches < 1 or patch_chunks < 1:
        raise ValueError(
            f"n_patches and patch_chunks must be >= 1; got {n_patches}, {patch_chunks}"
        )
    boxes = split_regions(world)[split]
    x0, _, _, y1 = world.grid.bounds
    size = patch_chunks * world.chunk_m
    out: list[tuple[float, float, float, float]] = []
    for px, py in sample_street_xy(world, int(n_patches), rng, split):
        # the lattice window of patch_chunks chunks whose centre chunk holds the point
        cj = int(np.floor((px - x0) / world.chunk_m)) - (patch_chunks - 1) // 2
        ci = int(np.floor((y1 - py) / world.chunk_m)) - (patch_chunks - 1) // 2
        win = (x0 + cj * world.chunk_m, y1 - ci * world.chunk_m - size)
        out += _intersect([(win[0], win[1], win[0] + size, win[1] + size)], boxes)
    return out


def sample_street_xy(
    world,
    n: int,
    rng: np.random.Generator,
    split: str | None = None,
    region: list[tuple[float, float, float, float]] | None = None,
) -> np.ndarray:
    """``(n, 2)`` float64 ground locations on the carriageway of streets (uniform over street
    length, lateral offset up to half the carriageway width), inside ``split`` (or the grid),
    and inside ``region`` (metre boxes ``(x0, y0, x1, y1)``, e.g. :func:`patch_boxes`) if given."""
    if n < 0:
        raise ValueError(f"n must be >= 0; got {n}")
    p = world.plan
    if split is None:
        x0, y0, x1, y1 = world.grid.bounds
        boxes = [(x0, y0, x1, y1)]
    else:
        _check(split)
        boxes = split_regions(world)[split]
    if region is not None:
        boxes = _intersect(boxes, [tuple(map(float, r)) for r in region])
        if not boxes:
            raise ValueError(f"region {region} does not overlap split {split!r}")
    area = np.array([(c - a) * (d - b) for a, b, c, d in boxes])
    out: list[np.ndarray] = []
    got = 0
    for _ in range(200):
        if got >= n:
            break
        m = max(64, 2 * (n - got))
        bi = rng.choice(len(boxes), size=m, p=area / area.sum())
        bx = np.array(boxes)[bi]
        px = bx[:, 0] + rng.random(m) * (bx[:, 2] - bx[:, 0])
        py = bx[:, 1] + rng.random(m) * (bx[:, 3] - bx[:, 1])
        u, v = p.unwarp(px, py)
        along_u = rng.random(m) < 0.5  # snap to the nearest N-S street (else E-W street)
        ku, kv = np.rint(u / p.su), np.rint(v / p.sv)
        hr_u, _ = p.half_widths(ku.astype(np.int64), "u")
        hr_v, _ = p.half_widths(kv.astype(np.int64), "v")
        lat = rng.uniform(-0.5, 0.5, m)
        u = np.where(along_u, ku * p.su + lat * hr_u, u)
        v = np.where(along_u, v, kv * p.sv + lat * hr_v)
        x, y = p.warp(u, v)
        xy = np.stack([x, y], 1)
        ok = np.isin(world.surface_class_at(xy), (ROAD, MARK_W, MARK_Y)) & world.grid.contains(xy)
        if split is not None:
            ok &= in_split(world, xy, split)
        if region is not None:
            ok &= _in_boxes(xy, boxes)
        out.append(xy[ok])
        got += int(ok.sum())
    if got < n:
        raise RuntimeError(f"could only place {got} of {n} street locations in split {split!r}")
    return np.concatenate(out)[:n]
