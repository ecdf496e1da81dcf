"""Fixtures shared by the test modules (pytest finds them here; no test module imports another).

- ``area``: a fake Singapore area of 3 x 4 tiles fetched into ``tmp_path / "singapore"`` through
  :class:`fakes.FakeApi`; ``(path, plan, api)``.
- ``vigor``: a tiny VIGOR folder written by :func:`fakes.build_vigor` into
  ``tmp_path / "VIGOR"``; ``(root, truth)``.
- ``chicago``, ``singapore``: the synthetic worlds ``load_world(preset, seed=0)``, one of each
  for the whole session. No test may change them or count their renders; a module that needs
  to keeps its own world.
- ``wag_data``: ``WAG_DATA`` set to ``tmp_path / "data"`` for the test; that path.

Helpers and constants the modules share live in modules that are not tests: ``fakes``,
``synthetic_runs``, ``nn_toys`` and ``rerun_runs``.
"""

from __future__ import annotations

from pathlib import Path

import pytest

# the fixtures import what they need when first used: every test run loads this file


@pytest.fixture()
def area(tmp_path):
    from fakes import WINDOW, FakeApi

    from wag.data.fetch_tiles import fetch_tiles, plan_area

    plan = plan_area("singapore", window=WINDOW, image_px=128, target_m_per_px=0.5)
    api = FakeApi(plan.frame)
    fetch_tiles(plan, tmp_path / "singapore", api, progress=False)
    return tmp_path / "singapore", plan, api


@pytest.fixture()
def vigor(tmp_path: Path) -> tuple[Path, dict]:
    from fakes import build_vigor

    root = tmp_path / "VIGOR"
    return root, build_vigor(root)


@pytest.fixture(scope="session")
def chicago():
    from wag.world import load_world

    return load_world("chicago", seed=0)


@pytest.fixture(scope="session")
def singapore():
    from wag.world import load_world

    return load_world("singapore", seed=0)


@pytest.fixture()
def wag_data(tmp_path, monkeypatch) -> Path:
    data = tmp_path / "data"
    monkeypatch.setenv("WAG_DATA", str(data))
    return data
