"""The training styles (issue 13): Manhattan-, Seattle- and San Francisco-like cities beside
Chicago. Each is checked against what makes it that style, computed straight from the vector
plan (district mix, building heights, gaps between houses, trees), so a change that blurs the
styles into one another fails here and not only in a gallery."""

from __future__ import annotations

import numpy as np
import pytest

from wag.config import ConfigError
from wag.world import load_world
from wag.world import vocab as V
from wag.world.config import PRESETS, STYLE_PRESETS, TRAINING_STYLES, world_config

STYLES = tuple(STYLE_PRESETS)


def _district_mix(world) -> dict[str, float]:
    """Share of each district type over the grid's districts."""
    p = world.plan
    x0, y0, x1, y1 = world.grid.bounds
    du = np.arange(int(x0 // p.du), int(x1 // p.du) + 1)
    dv = np.arange(int(y0 // p.dv), int(y1 // p.dv) + 1)
    t = p.district_types(du[:, None], dv[None, :]).ravel()
    return {V.DISTRICT_NAMES[k]: float(np.mean(t == k)) for k in np.unique(t)}


def _blocks_of(world, kind: int, n: int = 6):
    """Features of ``n`` blocks of district type ``kind`` (the first found on a coarse scan)."""
    p = world.plan
    x0, y0, x1, y1 = world.grid.bounds
    out = []
    for bu in range(int(x0 // p.su), int(x1 // p.su)):
        for bv in range(int(y0 // p.sv), int(y1 // p.sv), 3):
            if p.district_type(bu // p.au, bv // p.av) == kind:
                out.append(p.block_features(p.anchor(bu, bv)))
                if len(out) == n:
                    return out
    return out


@pytest.fixture(scope="module")
def worlds():
    return {s: load_world(s, seed=0) for s in (*STYLES, "chicago")}


def test_presets_are_registered_with_their_own_grids():
    assert set(TRAINING_STYLES) == {*STYLES, "chicago"} and "singapore" not in TRAINING_STYLES
    for s in STYLES:
        conf = world_config(s)
        assert conf["plan"]["style"] == s and conf["grid"] == s
        assert list(conf["routes"]["presets"]) == [s]  # its own route, not Chicago's C-1..C-3
        assert s in PRESETS


def test_each_style_has_its_own_district_mix(worlds):
    mix = {s: _district_mix(w) for s, w in worlds.items()}
    assert mix["manhattan"]["tower"] + mix["manhattan"]["walkup"] > 0.7
    assert mix["manhattan"]["park"] > 0.04  # the central park alone is 12 of 300 districts
    assert mix["seattle"]["detached"] > 0.4 and mix["seattle"]["forest"] > 0.1
    assert mix["sanfrancisco"]["rowhouse"] > 0.6
    for s in STYLES:  # no style borrows another's residential district
        own = {"manhattan": "walkup", "seattle": "detached", "sanfrancisco": "rowhouse"}[s]
        others = {"walkup", "detached", "rowhouse", "residential-A", "residential-B"} - {own}
        assert not (others & set(mix[s])), (s, mix[s])


def test_the_central_park_spans_its_districts(worlds):
    p = worlds["manhattan"].plan
    a0, b0, a1, b1 = p.big_park
    assert (a1 - a0, b1 - b0) == (3, 4)
    assert all(p.district_type(a, b) == V.PARK for a in range(a0, a1) for b in range(b0, b1))
    # drawn from the world seed: another seed moves it or keeps it, but is deterministic
    assert load_world("manhattan", seed=0).plan.big_park == p.big_park


def test_buildings_and_trees_tell_the_styles_apart(worlds):
    # towers: far taller than anything residential
    towers = np.concatenate(
        [b.rect_h[b.rect_cls == V.BUILDING] for b in _blocks_of(worlds["manhattan"], V.TOWER)]
    )
    assert np.median(towers) > 40
    # row houses: wall to wall, at most 0.1 m between neighbours, two or three floors
    for b in _blocks_of(worlds["sanfrancisco"], V.ROWHOUSE, 3):
        r = b.rects[(b.rect_cls == V.BUILDING)]
        south = r[r[:, 1] < np.median(r[:, 1])]
        south = south[np.argsort(south[:, 0])]
        gaps = south[1:, 0] - south[:-1, 2]
        assert gaps.max() <= 0.11 and (b.rect_h[b.rect_cls == V.BUILDING] < 14).all()

    # Seattle's detached houses: several trees per house, far more than Chicago's homes
    def trees_per_house(blocks):
        return sum(len(b.trees) for b in blocks) / sum(
            int((b.rect_cls == V.BUILDING).sum()) for b in blocks
        )

    seattle = trees_per_house(_blocks_of(worlds["seattle"], V.DETACHED))
    chicago = trees_per_house(_blocks_of(worlds["chicago"], V.RES_A))
    assert seattle > 2 * chicago, (seattle, chicago)


@pytest.mark.parametrize("style", STYLES)
def test_a_style_renders_deterministically(style, worlds):
    w = worlds[style]
    a = w.render_tile(64, 64, 32)
    b = load_world(style, seed=0).render_tile(64, 64, 32)
    assert a.shape == (32, 32, 3) and a.dtype == np.uint8 and (a == b).all()
    assert not (a == load_world(style, seed=1).render_tile(64, 64, 32)).all()
    pano = w.render_panorama(
        tuple(w.sample_street_xy(1, np.random.default_rng(0), None)[0]), (16, 64), 0
    )
    assert pano.shape == (16, 64, 3) and pano.std() > 5


def test_style_worlds_for_training():
    from wag.config import parse_overrides
    from wag.nn.train import style_world_sets, style_worlds, train_config

    d = style_worlds("manhattan, seattle")
    assert [g["name"] for g in d["worlds"]] == ["manhattan", "seattle"]
    assert all(g["seeds"] == "1000-1015" for g in d["worlds"])
    assert d["n_train"] == 2 * 16 * 512
    assert [g["seeds"] for g in d["val_worlds"]] == ["1900", "1900"]
    conf = train_config(
        "baseline",
        parse_overrides(style_world_sets(["sanfrancisco", "chicago"], "1000-1001", "1950")),
    )
    assert conf["data"]["worlds"][0] == {
        "name": "sanfrancisco",
        "seeds": "1000-1001",
        "difficulty": [0.6, 1.4],
    }
    assert conf["data"]["val_worlds"][1] == {"name": "chicago", "seeds": "1950"}
    with pytest.raises(ConfigError, match="singapore is the transfer test"):
        style_worlds("chicago,singapore")
    with pytest.raises(ConfigError, match="unknown style"):
        style_worlds("atlantis")
    with pytest.raises(ConfigError, match="named twice"):
        style_worlds("seattle,seattle")
    with pytest.raises(ConfigError, match="below 1000"):  # experiment worlds stay unseen
        train_config("baseline", parse_overrides(style_world_sets("seattle", "0-3")))
