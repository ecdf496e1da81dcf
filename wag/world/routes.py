"""Routes along the street graph and the odometry of a drive.

The street graph's nodes are the intersections ``(ku, kv)`` of the (warped) grid; an edge
joins neighbouring intersections when its street exists there and is drivable all along
(carriageway, bridges included: no river without a bridge, no lake, no park interior). A drive
starts at the intersection nearest a start point and, at each intersection, goes straight,
left or right (weights 5 : 1 : 1, edges already driven weighted down 20 times, U-turns only at dead
ends, arterials preferred 3 : 1), always staying inside the grid with a 100 m margin. Positions
are then taken every ``spacing_m`` of arc length: ``Route.xy`` has ``steps + 1`` rows (the start
and one position after each step), so a route of ``steps`` steps covers ``steps * spacing_m``
metres. ``Route.heading_deg`` is the direction of travel at each position: the tangent of the
driven polyline, degrees clockwise from north (0 north, 90 east), in ``[0, 360)``; a camera on the
car faces it plus its mounting yaw (:mod:`wag.world.camera`).

Odometry: :func:`odometry` gives the world-frame displacements of the WAG paper (the panorama
is north-aligned, so no heading is needed); :func:`body_odometry` the body-frame ones of a car
with a forward-facing camera (ReWAG, arXiv 2308.07432): forward and left distance in the frame of
the pose before the step, and the change of heading.
"""

from __future__ import annotations

import zlib
from dataclasses import dataclass

import numpy as np

from wag.world import pmath as pm
from wag.world.plan import seeded_rng
from wag.world.vocab import MARK_W, MARK_Y, ROAD

_DRIVABLE = (ROAD, MARK_W, MARK_Y)


@dataclass(frozen=True)
class Route:
    """A drive: ``xy`` ``(T, 2)`` float64 true positions (metres) every ``spacing_m`` along
    the streets; ``path_xy`` ``(M, 2)`` the driven polyline; ``length_m`` its arc length up to
    the last position, ``= (T - 1) * spacing_m``; ``heading_deg`` ``(T,)`` float64 the direction
    of travel at each position (module doc). Left out, it is taken from the positions
    themselves: the direction of the next step (the last position: of the step before it)."""

    name: str
    xy: np.ndarray
    spacing_m: float
    length_m: float
    path_xy: np.ndarray
    heading_deg: np.ndarray | None = None

    def __post_init__(self) -> None:
        xy = np.asarray(self.xy, dtype=np.float64)
        if self.heading_deg is None:
            steps = pm.norm(np.diff(xy, axis=0), axis=1) if len(xy) > 1 else np.zeros(0)
            s = np.concatenate([[0.0], np.cumsum(steps)])
            head = polyline_heading_deg(xy, s) if len(xy) > 1 else np.zeros(len(xy))
        else:
            head = np.asarray(self.heading_deg, dtype=np.float64)
            if head.shape != (len(xy),) or not np.isfinite(head).all():
                raise ValueError(
                    f"heading_deg must be ({len(xy)},) finite degrees, one per position; "
                    f"got shape {head.shape}"
                )
        object.__setattr__(self, "heading_deg", head)

    @property
    def steps(self) -> int:
        return len(self.xy) - 1


def polyline_heading_deg(path_xy: np.ndarray, s: np.ndarray) -> np.ndarray:
    """Direction ``(N,)`` degrees in ``[0, 360)`` (clockwise from north) of the polyline
    ``path_xy`` ``(M >= 2, 2)`` at arc lengths ``s`` ``(N,)`` metres from its start: the
    segment's ``atan2(de, dn)``; at a vertex the segment leaving it, at the very end the last
    one. Zero-length segments are skipped."""
    p = np.asarray(path_xy, dtype=np.float64)
    seg = np.diff(p, axis=0)
    L = pm.norm(seg, axis=1)
    keep = L > 0
    if not keep.any():
        raise ValueError(f"path_xy must have two distinct points to give a heading; got {p}")
    seg, ends = seg[keep], np.cumsum(L)[keep]  # arc length at each kept segment's end
    starts = ends - L[keep]
    i = np.clip(np.searchsorted(starts, np.asarray(s, dtype=np.float64), side="right") - 1, 0, None)
    return np.mod(np.degrees(pm.arctan2(seg[i, 0], seg[i, 1])), 360.0)


def odometry(route_xy: np.ndarray, noise_frac: float, rng: np.random.Generator) -> np.ndarray:
    """Noisy displacements ``(T-1, 2)`` float64: true ``xy[t+1] - xy[t]`` plus zero-mean
    Gaussian noise, independent per axis, of standard deviation ``noise_frac * |displacement|``
    (the paper: 2 % Chicago, 5 % Singapore)."""
    xy = _route_xy(route_xy)
    if noise_frac < 0:
        raise ValueError(f"noise_frac must be >= 0; got {noise_frac}")
    d = np.diff(xy, axis=0)
    L = pm.norm(d, axis=1, keepdims=True)
    return d + rng.normal(0.0, 1.0, d.shape) * (noise_frac * L)


def body_odometry(
    route_xy: np.ndarray,
    heading_deg: np.ndarray,
    noise_frac: float,
    yaw_noise_deg: float,
    rng: np.random.Generator,
) -> np.ndarray:
    """Noisy body-frame odometry ``(T-1, 3)`` float64 rows ``(forward_m, left_m, dyaw_deg)``.

    Step ``t`` is the true displacement ``d = xy[t+1] - xy[t]`` in the frame of pose ``t``:
    ``forward = d . (sin th, cos th)``, ``left = d . (-cos th, sin th)`` with ``th =
    heading_deg[t]`` (clockwise from north), and ``dyaw = wrap(heading[t+1] - heading[t])`` in
    ``(-180, 180]``. Noise (ReWAG's motion model, arXiv 2308.07432): forward and left each
    ``N(0, (noise_frac |d|)^2)``, yaw ``N(0, yaw_noise_deg^2)``, independent; one draw
    ``rng.normal(size=(T-1, 3))`` scaled per column. The inverse, as the filter moves:
    ``xy' = xy + forward (sin th, cos th) + left (-cos th, sin th)``, then ``th' = th + dyaw``.
    """
    xy = _route_xy(route_xy)
    th = np.asarray(heading_deg, dtype=np.float64)
    if th.shape != (len(xy),) or not np.isfinite(th).all():
        raise ValueError(
            f"heading_deg must be ({len(xy)},) finite degrees, one per route position; "
            f"got shape {th.shape}"
        )
    if not noise_frac >= 0 or not yaw_noise_deg >= 0:
        raise ValueError(
            f"noise_frac and yaw_noise_deg must be >= 0; got {noise_frac}, {yaw_noise_deg}"
        )
    d = np.diff(xy, axis=0)
    sn, cs = pm.sincos(np.radians(th[:-1]))
    out = np.empty((len(d), 3))
    out[:, 0] = d[:, 0] * sn + d[:, 1] * cs
    out[:, 1] = -d[:, 0] * cs + d[:, 1] * sn
    out[:, 2] = 180.0 - np.mod(180.0 - np.diff(th), 360.0)  # wrap to (-180, 180]
    z = rng.normal(0.0, 1.0, out.shape)
    L = pm.norm(d, axis=1)
    out[:, 0] += z[:, 0] * (noise_frac * L)
    out[:, 1] += z[:, 1] * (noise_frac * L)
    out[:, 2] += z[:, 2] * yaw_noise_deg
    return out


def _route_xy(route_xy: np.ndarray) -> np.ndarray:
    xy = np.asarray(route_xy, dtype=np.float64)
    if xy.ndim != 2 or xy.shape[1] != 2 or len(xy) < 2:
        raise ValueError(f"route_xy must have shape (T >= 2, 2); got {xy.shape}")
    return xy


class StreetGraph:
    """Intersections and drivable edges of a world's street grid (edges evaluated lazily)."""

    def __init__(self, world) -> None:
        self.w = world
        self.p = world.plan
        x0, y0, x1, y1 = world.grid.bounds
        self.box = (x0 + 100, y0 + 100, x1 - 100, y1 - 100)
        self._edges: dict = {}

    def node_xy(self, ku: int, kv: int) -> np.ndarray:
        x, y = self.p.warp(np.array(ku * self.p.su), np.array(kv * self.p.sv))
        return np.array([float(x), float(y)])

    def edge_path(self, a: tuple[int, int], b: tuple[int, int]) -> np.ndarray:
        t = np.linspace(0.0, 1.0, 9)
        u = (a[0] + (b[0] - a[0]) * t) * self.p.su
        v = (a[1] + (b[1] - a[1]) * t) * self.p.sv
        x, y = self.p.warp(u, v)
        return np.stack([x, y], 1)

    def drivable(self, a: tuple[int, int], b: tuple[int, int]) -> bool:
        key = (min(a, b), max(a, b))
        ok = self._edges.get(key)
        if ok is None:
            pts = self.edge_path(a, b)
            x0, y0, x1, y1 = self.box
            inside = bool(
                np.all((pts[:, 0] > x0) & (pts[:, 0] < x1) & (pts[:, 1] > y0) & (pts[:, 1] < y1))
            )
            ok = inside and bool(np.all(np.isin(self.w.surface_class_at(pts), _DRIVABLE)))
            self._edges[key] = ok
        return ok

    def nearest_node(self, xy) -> tuple[int, int]:
        """The drivable intersection nearest ``xy`` (searching outwards)."""
        u, v = self.p.unwarp(np.array(float(xy[0])), np.array(float(xy[1])))
        ku0, kv0 = int(round(float(u) / self.p.su)), int(round(float(v) / self.p.sv))
        for rad in range(0, 40):
            cands = [
                (ku0 + i, kv0 + j)
                for i in range(-rad, rad + 1)
                for j in range(-rad, rad + 1)
                if max(abs(i), abs(j)) == rad
            ]
            cands.sort(key=lambda n: float(pm.hypot(*(self.node_xy(*n) - np.asarray(xy, float)))))
            for n in cands:
                if any(
                    self.drivable(n, (n[0] + du, n[1] + dv))
                    for du, dv in ((1, 0), (-1, 0), (0, 1), (0, -1))
                ):
                    return n
        raise ValueError(f"no drivable intersection near {xy}")


def drive(
    world,
    start_xy,
    length_m: float,
    spacing_m: float,
    rng: np.random.Generator,
    name: str = "drive",
) -> Route:
    """Drive ``length_m`` metres along the street graph from the intersection nearest
    ``start_xy``, recording a position every ``spacing_m`` (see module doc)."""
    if length_m <= 0 or spacing_m <= 0 or spacing_m > length_m:
        raise ValueError(
            f"need 0 < spacing_m <= length_m; got spacing {spacing_m}, length {length_m}"
        )
    g = StreetGraph(world)
    node = g.nearest_node(start_xy)
    dirs = [(1, 0), (0, 1), (-1, 0), (0, -1)]
    heading = int(rng.integers(4))
    path = [g.node_xy(*node)]
    total = 0.0
    visited: set = set()
    guard = 0
    while total < length_m + spacing_m:
        guard += 1
        if guard > 100000:
            raise RuntimeError("drive did not reach its length (street graph too small?)")
        opts, w = [], []
        for turn, wt in ((0, 5.0), (1, 1.0), (-1, 1.0)):
            h = (heading + turn) % 4
            nxt = (node[0] + dirs[h][0], node[1] + dirs[h][1])
            if g.drivable(node, nxt):
                seen = (min(node, nxt), max(node, nxt)) in visited
                art = (nxt[0] % g.p.au == 0) if h % 2 == 1 else (nxt[1] % g.p.av == 0)
                opts.append(h)
                w.append(wt * (0.05 if seen else 1.0) * (3.0 if art else 1.0))
        if not opts:  # dead end: turn around
            h = (heading + 2) % 4
            nxt = (node[0] + dirs[h][0], node[1] + dirs[h][1])
            if not g.drivable(node, nxt):
                raise RuntimeError(f"drive stuck at intersection {node}")
            opts, w = [h], [1.0]
        w = np.asarray(w) / np.sum(w)
        heading = opts[int(rng.choice(len(opts), p=w))]
        nxt = (node[0] + dirs[heading][0], node[1] + dirs[heading][1])
        seg = g.edge_path(node, nxt)
        visited.add((min(node, nxt), max(node, nxt)))
        total += float(np.sum(pm.norm(np.diff(seg, axis=0), axis=1)))
        path.extend(seg[1:])
        node = nxt
    path_xy = np.array(path)
    s = np.concatenate([[0.0], np.cumsum(pm.norm(np.diff(path_xy, axis=0), axis=1))])
    steps = int(round(length_m / spacing_m))
    q = np.arange(steps + 1) * spacing_m
    xy = np.stack([np.interp(q, s, path_xy[:, 0]), np.interp(q, s, path_xy[:, 1])], 1)
    keep = s < q[-1] - 1e-9
    driven = np.concatenate([path_xy[keep], xy[-1:]])
    heading = polyline_heading_deg(driven, q)  # the end: the segment driven into it
    return Route(name, xy, float(spacing_m), float(q[-1]), driven, heading)


def preset_route(world, name: str) -> Route:
    """Route preset ``name`` of the world's city (deterministic from world seed and name)."""
    presets = world.config["routes"]["presets"]
    if name not in presets:
        raise ValueError(
            f"unknown route {name!r} for world {world.preset!r}; valid: {sorted(presets)}"
        )
    p = presets[name]
    rng = seeded_rng(world.seed, 606, zlib.crc32(name.encode()) & 0x7FFFFFFF)
    x0, y0, x1, y1 = world.grid.bounds
    start = (x0 + rng.uniform(0.2, 0.8) * (x1 - x0), y0 + rng.uniform(0.2, 0.8) * (y1 - y0))
    return drive(
        world, start, float(p["length_m"]), float(p["length_m"]) / int(p["steps"]), rng, name
    )
