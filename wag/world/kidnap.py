"""A kidnapped drive: the true position jumps kilometres away and the odometry is not told.

The textbook test of a localiser's recovery (Thrun, Burgard, Fox, *Probabilistic Robotics*,
Sec. 8.3.5: "the kidnapped robot problem"): up to step ``step`` the drive is the route's own; at
``step`` the car is carried ``min_m`` to ``max_m`` metres away (straight-line distance between
where it would have been and where it is), to an intersection of the street graph, and drives
on from there (:func:`wag.world.routes.drive`, the same spacing) for the rest of the route's
steps. The odometry sees the drive it believes in: :attr:`Kidnap.reported_xy` is the true path
with the jump taken out, so its step into ``step`` is the route's ordinary step and every later
one the new drive's own.

Where it lands is drawn from the world's seed and the route's name
(:func:`wag.world.plan.seeded_rng`): every system and filter seed of an experiment meets the
same kidnapping, and the route's panoramas are rendered once.
"""

from __future__ import annotations

import zlib
from dataclasses import dataclass

import numpy as np

from wag.world import pmath as pm
from wag.world.plan import seeded_rng
from wag.world.routes import Route, drive

#: the landing point's distance from the map's edge, metres (the drive keeps 100 m itself)
MARGIN_M = 400.0
#: tries at a landing point before giving up (an intersection in range, a drivable street)
TRIES = 200


@dataclass(frozen=True)
class Kidnap:
    """A kidnapped route (module doc).

    Attributes:
        route: the true drive, ``route.xy`` ``(T, 2)``: the original's first ``step`` points,
            then the new drive's; named ``<name>-kidnap<step>``.
        reported_xy: ``(T, 2)`` the positions the odometry integrates: the true ones with the
            jump taken out (``reported_xy[t] = route.xy[t]`` before ``step``).
        step: the first step at the new place.
        jump_m: the distance from where the car would have been at ``step`` to where it is.
    """

    route: Route
    reported_xy: np.ndarray
    step: int
    jump_m: float

    def facts(self) -> dict:
        """What a run's provenance records: the step, the jump, from where to where (metres)."""
        return {
            "step": self.step,
            "jump_m": self.jump_m,
            "from_xy": self.reported_xy[self.step].tolist(),
            "to_xy": np.asarray(self.route.xy[self.step]).tolist(),
        }


def kidnapped(world, route: Route, step: int, min_m: float, max_m: float) -> Kidnap:
    """Kidnap ``route`` at ``step`` (module doc); a ``ValueError`` when the route is too short
    or no landing point in range has a drivable street."""
    n = len(route.xy)
    if not (1 <= step < n):
        raise ValueError(f"kidnap step {step} must lie within the route's {n} points (1 on)")
    if not (0 < min_m <= max_m):
        raise ValueError(f"need 0 < min_m <= max_m; got {min_m}, {max_m}")
    rng = seeded_rng(
        world.seed, 607, zlib.crc32(f"{route.name}/kidnap{step}".encode()) & 0x7FFFFFFF
    )
    x0, y0, x1, y1 = world.grid.bounds
    planned = np.asarray(route.xy[step], dtype=np.float64)
    steps = n - 1 - step
    for _ in range(TRIES):
        d, a = rng.uniform(min_m, max_m), rng.uniform(0.0, 2.0 * np.pi)
        target = planned + d * np.array([pm.sin(a), pm.cos(a)])
        if not (
            x0 + MARGIN_M < target[0] < x1 - MARGIN_M and y0 + MARGIN_M < target[1] < y1 - MARGIN_M
        ):
            continue
        try:
            rest = drive(
                world, target, max(steps, 1) * route.spacing_m, route.spacing_m, rng, "kidnap"
            )
        except (RuntimeError, ValueError):
            continue
        jump = float(pm.norm((rest.xy[0] - planned)[None], axis=1)[0])
        if min_m <= jump <= max_m:
            return _assemble(route, rest, step, jump)
    raise ValueError(
        f"no kidnapping of {min_m:g} to {max_m:g} m from step {step} of route {route.name} "
        f"lands on a drivable street in {TRIES} tries; change kidnap.min_m/max_m"
    )


def _assemble(route: Route, rest: Route, step: int, jump: float) -> Kidnap:
    n = len(route.xy)
    new_xy = np.asarray(rest.xy, dtype=np.float64)[: n - step]
    xy = np.concatenate([np.asarray(route.xy, dtype=np.float64)[:step], new_xy])
    heading = np.concatenate(
        [np.asarray(route.heading_deg)[:step], np.asarray(rest.heading_deg)[: n - step]]
    )
    reported = xy.copy()
    reported[step:] += np.asarray(route.xy[step], dtype=np.float64) - new_xy[0]
    path = np.concatenate([np.asarray(route.path_xy), np.asarray(rest.path_xy)])
    true = Route(f"{route.name}-kidnap{step}", xy, route.spacing_m, route.length_m, path, heading)
    return Kidnap(true, reported, step, jump)
