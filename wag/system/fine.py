"""The coarse-to-fine system's parts that touch a world and a network (``wag-fine``).

* :class:`CropLattice`: the aerial crops of one tile's footprint centred on a square lattice
  around a point, cut from ONE window rendered around the lattice (a crop is then a slice), and
  embedded with the fine network's aerial branch. The window and the lattice sit on the world's
  pixel grid (each crop is then exactly ``world.render_aerial`` at its centre); the synthetic
  world renders the window on its own (:meth:`wag.world.World.render_aerial_alone`), a real area
  cuts it from the mosaic of its fetched tiles (:meth:`wag.world.RealWorld.render_aerial`).
  A pose-aware network (:class:`wag.nn.pose.PoseNet`, ``rewag-fine``) embeds each crop at its
  ``K`` heading bins in the same one backbone pass (the crops are ``(side, side, K, D)``, and the
  stage's measurement a :class:`wag.filter.fine.PoseFineMeasurement`).
* :func:`fit_z`: the sample the fine sigma (:mod:`wag.filter.fine`) is fitted on, the way Eq. 4's
  is, on the network's validation worlds, never on an experiment world: for validation street
  queries, a lattice centred a random distance (uniform on a disc of :data:`FIT_OFFSET_M`) from
  the truth, and ``z`` at the truth (:func:`wag.system.fits.fine_fit` fits
  ``sigma = sqrt(mean z^2)`` and caches it per network and lattice;
  :func:`wag.system.fits.make_fine` builds a run's stage). A pose network's queries are views of
  its camera at uniform headings, and ``z`` is taken at the true position and heading.
"""

from __future__ import annotations

from typing import Any

import numpy as np

#: Validation street queries of each kind (positive, semi-positive) the fine sigma is fitted on.
FIT_QUERIES_PER_KIND = 60
#: The lattice of a fit query is centred this far (at most, uniform on the disc) from the truth:
#: the error of a converged coarse estimate (within a tile).
FIT_OFFSET_M = 30.0


class CropLattice:
    """Aerial crops on a square lattice, embedded (the fine stage's crop source).

    Args:
        world: any world with ``grid`` and ``render_aerial`` (``render_aerial_alone`` used when
            it has one).
        model: the fine network (its ``aerial_px`` and aerial branch).
        half_m: the lattice reaches ``+-half_m`` from its centre on each axis (rounded to whole
            steps).
        step_m: the lattice spacing, rounded to whole pixels of the crop resolution
            (``tile_m / aerial_px``: 0.9375 m in Chicago, so 15 m is exactly 16 pixels).

    Calling it with a centre returns ``(origin_xy, step_m, embeddings (side, side, D))``, node
    ``(0, 0)`` (the north-west) at ``origin_xy`` (a pose network's ``(side, side, K, D)``: each
    crop at its ``K`` heading bins, :meth:`wag.nn.pose.PoseNet.embed_aerial_headings`);
    ``calls`` counts the lattices made.
    """

    def __init__(self, world: Any, model: Any, half_m: float, step_m: float) -> None:
        if not (step_m > 0 and half_m > 0):
            raise ValueError(f"the lattice needs half_m > 0 and step_m > 0; got {half_m}, {step_m}")
        self.world, self.model = world, model
        self.px = int(model.config.aerial_px)
        self.tile_m = float(world.grid.tile_m)
        self.res = self.tile_m / self.px
        self.step_px = max(1, int(round(step_m / self.res)))
        self.step_m = self.step_px * self.res
        self.n = max(1, int(round(half_m / self.step_m)))
        self.side = 2 * self.n + 1
        self.size_px = 2 * self.n * self.step_px + self.px
        self.footprint_m = self.size_px * self.res
        self._render = getattr(world, "render_aerial_alone", None) or world.render_aerial
        #: ``K`` heading bins of a pose network's crops, ``None`` for a panorama network
        self.n_bins = getattr(model.config, "headings", None)
        self.calls = 0

    @property
    def half_m(self) -> float:
        return self.n * self.step_m

    def snap(self, centre_xy: np.ndarray) -> np.ndarray:
        """The lattice centre nearest ``centre_xy`` that puts the window's corner on the world's
        pixel grid (within half a pixel: 0.47 m in Chicago)."""
        x_min, _, _, y_max = self.world.grid.bounds
        half = self.footprint_m / 2
        c = np.asarray(centre_xy, dtype=np.float64).reshape(2)
        x = x_min + round((c[0] - half - x_min) / self.res) * self.res + half
        y = y_max - round((y_max - (c[1] + half)) / self.res) * self.res - half
        return np.array([x, y])

    def window(self, centre_xy: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``(snapped centre (2,), (S, S, 3) uint8 window)`` covering every crop of the lattice."""
        c = self.snap(centre_xy)
        return c, self._render(c, self.footprint_m, self.size_px)

    def crops(self, window: np.ndarray) -> np.ndarray:
        """``(side * side, px, px, 3)`` crops of ``window``, row-major from the north-west."""
        v = np.lib.stride_tricks.sliding_window_view(window, (self.px, self.px, 3))
        v = v[:: self.step_px, :: self.step_px, 0]
        return np.ascontiguousarray(v.reshape(self.side * self.side, self.px, self.px, 3))

    def __call__(self, centre_xy: np.ndarray) -> tuple[np.ndarray, float, np.ndarray]:
        from wag.nn.embed import embed_aerial_images

        c, window = self.window(centre_xy)
        emb = embed_aerial_images(self.model, self.crops(window))  # a pose network's (B, K D)
        self.calls += 1
        origin = c + np.array([-self.half_m, self.half_m])
        bins = () if self.n_bins is None else (int(self.n_bins),)
        return origin, self.step_m, emb.reshape(self.side, self.side, *bins, -1)


def fit_z(
    world: Any,
    model: Any,
    xy: np.ndarray,
    panos: np.ndarray,
    half_m: float,
    step_m: float,
    rng: np.random.Generator,
    offset_m: float = FIT_OFFSET_M,
    heading_deg: np.ndarray | None = None,
) -> dict[str, np.ndarray]:
    """For each query (true position ``xy[q]``, ground image ``panos[q]``): the lattice centred
    at ``xy[q]`` plus an offset uniform on the disc of ``offset_m``, and ``z`` at the truth
    (:func:`wag.filter.fine.fine_z`, sigma irrelevant). Returns ``z`` ``(Q,)``, the distance of
    the best node to the truth ``best_m`` ``(Q,)`` and the ``offset`` ``(Q, 2)``. A pose
    network's queries are camera views at the true headings ``heading_deg`` ``(Q,)`` (degrees),
    ``z`` is taken at the true (position, heading) and the result adds ``best_heading_err_deg``
    ``(Q,)``, the best cell's bin centre against the true heading."""
    from wag.filter.fine import fine_measurement, fine_z
    from wag.filter.heading import heading_difference_deg
    from wag.nn.embed import embed_panoramas

    lattice = CropLattice(world, model, half_m, step_m)
    if offset_m >= lattice.half_m:
        raise ValueError(f"offset_m {offset_m} must be inside the lattice (+-{lattice.half_m} m)")
    if (lattice.n_bins is None) != (heading_deg is None):
        raise ValueError("fit_z: heading_deg is needed for a pose network, and only for one")
    xy = np.asarray(xy, dtype=np.float64).reshape(-1, 2)
    g = embed_panoramas(model, np.asarray(panos))  # the ground branch (a pose net's pinhole)
    r = offset_m * np.sqrt(rng.uniform(size=len(xy)))
    a = rng.uniform(0, 2 * np.pi, size=len(xy))
    offsets = np.stack([r * np.cos(a), r * np.sin(a)], axis=1)
    z, best, best_h = np.empty(len(xy)), np.empty(len(xy)), np.full(len(xy), np.nan)
    for q in range(len(xy)):
        origin, step, emb = lattice(xy[q] + offsets[q])
        m = fine_measurement(origin, step, emb @ g[q], 1.0)
        h = None if heading_deg is None else np.asarray(heading_deg, np.float64)[q : q + 1]
        z[q] = fine_z(m, xy[q], h)[0]
        best[q] = float(np.hypot(*(m.best_xy() - xy[q])))
        if h is not None:
            best_h[q] = abs(float(heading_difference_deg(m.best_heading_deg(), float(h[0]))))
    out = {"z": z, "best_m": best, "offset": offsets}
    return out if heading_deg is None else {**out, "best_heading_err_deg": best_h}
