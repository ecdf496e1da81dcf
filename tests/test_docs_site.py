"""The documentation site (docs/build_site.py, docs/reference/reference_pages.py,
docs/mkdocs.yml): the generated reference pages name every command, option and setting; the
navigation names pages that exist and every page that exists; a strict build fails on a broken
link and names it; an executed notebook is reused while nothing changed."""

from __future__ import annotations

import argparse
import importlib.util
import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
DOCS = ROOT / "docs"
#: Pages the build script writes into the staging folder (not in docs/).
GENERATED = {"reference/api.md", "reference/cli.md", "reference/config.md"}
#: Generated tables the pages include (snippets): never pages of the navigation.
TABLES = re.compile(r"^(table_.*|vigor_protocols.*)\.md$")


def _site():
    spec = importlib.util.spec_from_file_location("build_site", DOCS / "build_site.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


site = _site()
pages = site.pages  # docs/reference/reference_pages.py


def _parsers(parser: argparse.ArgumentParser, path: tuple[str, ...] = ("wag",)):
    """Every (command path, parser), walked here independently of the script's walker."""
    out = [(path, parser)]
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            for name, sub in action.choices.items():
                out += _parsers(sub, (*path, name))
    return out


def test_cli_page_names_every_command_and_every_option() -> None:
    from wag.cli import COMMANDS, build_parser

    page = pages.cli_markdown()
    headings = re.findall(r"^#+ `([^`]+)` \{#([a-z0-9-]+)\}$", page, flags=re.M)
    names = [name for name, _ in headings]
    assert {f"wag {c}" for c in COMMANDS} <= set(names)
    assert len(set(a for _, a in headings)) == len(headings), "anchors must be unique"
    sections = dict(zip(names, re.split(r"^#+ `[^`]+` \{#[a-z0-9-]+\}$", page, flags=re.M)[1:]))
    walked = _parsers(build_parser())
    assert len(walked) == len(headings), "one section per command and sub-command"
    for path, parser in walked:
        section = sections[" ".join(path)]
        for action in parser._actions:
            if isinstance(action, argparse._HelpAction | argparse._SubParsersAction):
                continue
            spelled = action.option_strings or [str(action.metavar or action.dest)]
            for option in spelled:
                assert f"`{option}" in section or f", {option}" in section, (path, option)


def test_cli_page_gives_defaults_and_escapes_markdown() -> None:
    page = pages.cli_markdown()
    run = page[page.index("{#wag-run}") :]
    run = run[: run.index("{#wag-table}")]
    assert re.search(r"\| `--seeds SEEDS` \| `0` \|", run)
    assert "&lt;system&gt;" in run  # a help's <placeholder> is text, not an HTML tag
    assert pages.md_text("a_b *c* `x_y|z`") == r"a\_b \*c\* `x_y&#124;z`"


def test_config_page_has_a_row_for_every_key_with_its_default() -> None:
    from wag.config import MISSING
    from wag.nn import train
    from wag.system import presets

    page = pages.config_markdown()
    rows = {m.group(1): m.group(2) for m in re.finditer(r"^\| `([^`]+)` \| ([^|]*) \|", page, re.M)}
    for key, default, _, _ in presets.reference():
        assert key in rows, key
        if default is not MISSING:
            assert rows[key].strip() == pages.md_code(default), key
    for key, _, _, _ in train.TRAIN_SCHEMA.reference(train.DEFAULTS):
        assert f"`{key}`" in page, key
    for name in [*presets.EXPERIMENTS, *presets.SYSTEMS, *train.PRESETS]:
        assert f"| `{name}` |" in page, name
    assert "`system.measurement.kind=gaussian`" in page


def test_nav_names_existing_pages_and_every_page() -> None:
    pytest.importorskip("mkdocs")
    from wag.figures.notebooks import NOTEBOOKS

    config = site.read_config()
    pages = [p for p in site.nav_pages(config["nav"]) if not p.startswith("notebooks/")]
    assert len(pages) == len(set(pages))
    written = {
        p.relative_to(DOCS).as_posix()
        for p in DOCS.rglob("*.md")
        if not TABLES.match(p.name) and "reference" not in p.relative_to(DOCS).parts[:1]
    }
    assert written <= set(pages), f"pages not in the navigation: {sorted(written - set(pages))}"
    assert not [p for p in pages if TABLES.match(Path(p).name)]
    notebooks = [p for p in site.nav_pages(config["nav"]) if p.startswith("notebooks/")]
    assert {Path(p).name for p in notebooks} == set(NOTEBOOKS)
    missing = [p for p in pages if p not in GENERATED and not (DOCS / p).is_file()]
    assert not missing, f"pages named in docs/mkdocs.yml but not in docs/: {missing}"


def test_api_page_documents_each_module_where_its_classes_live() -> None:
    page = pages.api_markdown()
    blocks = re.findall(r"^::: (\S+)$", page, flags=re.M)
    for dotted in (
        "wag.filter.measurement",
        "wag.filter.particle_filter",
        "wag.localizer.localizer",
        "wag.tiles.database",
        "wag.distributed.sweep",
        "wag.geo",
    ):
        assert dotted in blocks, dotted
    assert len(blocks) == len(set(blocks))
    assert not [b for b in blocks if b.startswith("wag.cli") or "._" in b]


def test_rest_roles_become_optional_cross_references() -> None:
    text = pages.rest_roles_to_autorefs(
        "see :func:`make_config` and :class:`~wag.geo.TileGrid`",
        "wag.system.presets.reference",
        "wag.system.presets",
    )
    assert '<autoref identifier="wag.system.presets.make_config" optional>' in text
    assert '<autoref identifier="wag.geo.TileGrid" optional><code>TileGrid</code>' in text
    assert ":func:" not in text


def test_strict_build_fails_on_a_broken_link_and_names_it(tmp_path) -> None:
    """A tiny site with the project's mkdocs.yml settings (theme, extensions, validation) and a
    navigation of two pages, one linking to a page that is not there."""
    pytest.importorskip("mkdocs")
    staging = tmp_path / "docs-src"
    staging.mkdir()
    (staging / "index.md").write_text("# Home\n\nSee [the other page](other.md).\n")
    (staging / "other.md").write_text("# Other\n\nA [broken link](missing.md).\n")
    small = {"nav": [{"Home": "index.md"}, {"Other": "other.md"}], "plugins": ["search"]}
    config = site.load_config(staging, tmp_path / "site", None, strict=True, **small)
    with pytest.raises(SystemExit) as failed:
        site.mkdocs_build(config)
    assert "missing.md" in str(failed.value) and "other.md" in str(failed.value)
    (staging / "other.md").write_text("# Other\n\nBack [home](index.md).\n")
    config = site.load_config(staging, tmp_path / "site2", None, strict=True, **small)
    assert site.mkdocs_build(config) == []
    assert (tmp_path / "site2" / "other.html").is_file()


def test_an_executed_notebook_is_reused_until_the_notebook_or_wag_changes(
    tmp_path, monkeypatch
) -> None:
    import nbformat

    notebook = tmp_path / "07_a_look.ipynb"
    cell = nbformat.v4.new_markdown_cell("# A look: at something (quick)\n\ntext")
    nbformat.write(nbformat.v4.new_notebook(cells=[cell]), notebook)
    ran = []

    def execute(path, out, runs):
        ran.append(path.name)
        out.write_text(path.read_text())
        return 0.0

    monkeypatch.setattr(site, "execute_quick", execute)
    cache = tmp_path / "cache"
    cache.mkdir()
    first = site.quick_copy(notebook, cache, tmp_path / "runs", "digest-1")
    again = site.quick_copy(notebook, cache, tmp_path / "runs", "digest-1")
    assert (first[2], again[2]) == ("quick (executed)", "quick (cached)") and len(ran) == 1
    assert "Executed in quick mode" in again[1] and "../results/index.html" in again[1]
    site.quick_copy(notebook, cache, tmp_path / "runs", "digest-2")  # wag changed
    notebook.write_text(notebook.read_text().replace("text", "other text"))
    site.quick_copy(notebook, cache, tmp_path / "runs", "digest-2")  # the notebook changed
    assert len(ran) == 3
    assert site.notebook_title(notebook) == "07 A look"
    assert site.stage_notebook(notebook, "skip", cache, tmp_path, "d")[2] == "not executed"


def test_make_figures_full_copies_are_taken_only_when_full_and_newer(tmp_path) -> None:
    import os

    import nbformat

    from wag.figures.notebooks import inject_parameters

    notebook, reports = tmp_path / "03_x.ipynb", tmp_path / "reports"
    reports.mkdir()
    params = nbformat.v4.new_code_cell("QUICK = False", metadata={"tags": ["parameters"]})
    nb = nbformat.v4.new_notebook(cells=[params])
    nbformat.write(nb, notebook)
    assert site.full_copy(notebook, reports) is None  # make figures has not run
    nbformat.write(inject_parameters(nb, {"QUICK": True}), reports / notebook.name)
    assert site.full_copy(notebook, reports) is None  # a quick-mode copy
    nbformat.write(inject_parameters(nb, {"QUICK": False}), reports / notebook.name)
    assert site.full_copy(notebook, reports) == reports / notebook.name
    later = notebook.stat().st_mtime + 10
    os.utime(notebook, (later, later))  # the notebook changed after make figures
    assert site.full_copy(notebook, reports) is None
