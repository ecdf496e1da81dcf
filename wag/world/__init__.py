"""The synthetic world: deterministic procedural cities rendered from above and from the street.

Entry points: :func:`load_world` (a :class:`World`, or real imagery through
:func:`open_real_world`; all three kinds are :class:`WorldLike`), :func:`render_tile`,
:class:`Route` and :func:`odometry`. See ``World`` for the renderers, :mod:`wag.world.config` for the presets and
the capture/difficulty knobs, :mod:`wag.world.panorama` for the panorama conventions.
"""

from wag.world.config import GENERATOR_VERSION, world_config
from wag.world.protocol import WorldLike
from wag.world.routes import Route, odometry
from wag.world.world import World, load_world, open_real_world, render_tile

__all__ = [
    "GENERATOR_VERSION",
    "Route",
    "World",
    "WorldLike",
    "load_world",
    "odometry",
    "open_real_world",
    "render_tile",
    "world_config",
]
