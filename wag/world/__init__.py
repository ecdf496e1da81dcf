"""The synthetic world: deterministic procedural cities rendered from above and from the street.

Entry points: :func:`load_world` (a :class:`World`, or real imagery through
:func:`open_real_world`; all three kinds are :class:`WorldLike`), :func:`render_tile`,
:class:`Route`, :func:`odometry` and :func:`body_odometry`, and the street cameras
(:class:`Camera`, :func:`render_view`, :func:`pinhole_from_panorama`). See ``World`` for the
renderers, :mod:`wag.world.config` for the presets and the capture/difficulty knobs,
:mod:`wag.world.panorama` for the panorama conventions and :mod:`wag.world.camera` for the
pinhole ones.
"""

from typing import TYPE_CHECKING

from wag._lazy import lazy_exports

#: public name -> the module that defines it (imported on first use: PEP 562)
_EXPORTS = {
    "GENERATOR_VERSION": "wag.world.config",
    "world_config": "wag.world.config",
    "WorldLike": "wag.world.worldlike",
    "Camera": "wag.world.camera",
    "pinhole_from_panorama": "wag.world.camera",
    "render_view": "wag.world.panorama",
    "Route": "wag.world.routes",
    "body_odometry": "wag.world.routes",
    "odometry": "wag.world.routes",
    "World": "wag.world.world",
    "load_world": "wag.world.world",
    "world_for": "wag.world.world",
    "open_real_world": "wag.world.world",
    "render_tile": "wag.world.world",
}
__getattr__, __dir__ = lazy_exports(__name__, _EXPORTS)
__all__ = sorted(_EXPORTS)

if TYPE_CHECKING:  # what static tools see
    from wag.world.camera import Camera, pinhole_from_panorama
    from wag.world.config import GENERATOR_VERSION, world_config
    from wag.world.panorama import render_view
    from wag.world.routes import Route, body_odometry, odometry
    from wag.world.world import World, load_world, open_real_world, render_tile
    from wag.world.worldlike import WorldLike
