"""The three world classes satisfy :class:`wag.world.WorldLike` by shape alone."""

from __future__ import annotations

import typing

import numpy as np

from wag.world import World, WorldLike, load_world, open_real_world
from wag.world.real import RealWorld
from wag.world.real_vigor import VigorWorld

MEMBERS = [
    "name",
    "preset",
    "seed",
    "version",
    "config",
    "grid",
    "frame",
    "split_regions",
    "render_tile",
    "render_aerial",
    "render_panorama",
    "iter_tiles",
    "render_map",
    "route",
    "sample_street_xy",
    "tile_indices_of_split",
    "test_tile_indices",
    "pair_dataset",
]


def _check(world) -> None:
    assert isinstance(world, WorldLike)
    for name in MEMBERS:  # what isinstance checks, member by member, for a readable failure
        assert hasattr(world, name), f"{type(world).__name__} lacks {name}"
    assert world.grid.n_tiles > 0 and isinstance(world.version, str)


def test_the_protocol_lists_what_the_code_needs() -> None:
    members = set(typing.get_type_hints(WorldLike)) | {
        k for k, v in vars(WorldLike).items() if callable(v) and not k.startswith("_")
    }
    assert members == set(MEMBERS)


def test_the_synthetic_world_is_worldlike() -> None:
    world = load_world("singapore", seed=0)
    assert type(world) is World
    _check(world)


def test_a_fetched_area_is_worldlike(area) -> None:
    world = open_real_world(f"real:{area[0]}")
    assert type(world) is RealWorld
    _check(world)


def test_a_vigor_city_is_worldlike(vigor) -> None:
    world = open_real_world(f"vigor:{vigor[0]}")
    assert type(world) is VigorWorld
    _check(world)


def test_something_else_is_not_worldlike() -> None:
    class NoPanoramas:
        def __init__(self) -> None:
            for name in MEMBERS:
                if name != "render_panorama":
                    setattr(self, name, None)

    assert not isinstance(NoPanoramas(), WorldLike)
    assert not isinstance(np.zeros(3), WorldLike)
    assert not isinstance(load_world("singapore").grid, WorldLike)
