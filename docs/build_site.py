"""Build the documentation site into ``site/``, offline: ``make docs`` runs this script.

It stages the pages in ``build/docs-src/`` (a copy of ``docs/``: the pages, the figures and the
generated tables the pages include), adds the generated pages, and runs ``mkdocs build`` on
``docs/mkdocs.yml`` (``--strict`` unless ``--no-strict``):

* ``reference/cli.md``: every ``wag`` command and sub-command from the real argparse parsers;
* ``reference/config.md``: every configuration key from the schema (``presets.reference()``),
  the training keys, and the experiments, systems and training presets;
* ``reference/api.md``: the public API, from the docstrings (mkdocstrings);
* ``notebooks/*.ipynb``: the notebooks of :data:`wag.figures.notebooks.NOTEBOOKS`, executed.
  ``--notebooks auto`` (the default) takes the full-mode copies ``make figures`` wrote to
  ``reports/notebooks/`` and executes the others in quick mode; an executed copy is reused while
  the notebook and wag's sources are unchanged (``build/docs-notebooks/``).

The site is built in a temporary folder and then moved to ``--out``, so a failed build leaves
the previous site in place. Nothing is fetched from the network while building.
"""

from __future__ import annotations

import argparse
import datetime as dt
import hashlib
import html
import json
import logging
import os
import re
import shutil
import sys
import tempfile
import time
from collections.abc import Iterable, Iterator
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]
DOCS = ROOT / "docs"
CONFIG = DOCS / "mkdocs.yml"
#: Files of docs/ that are the site's machinery, not its pages.
NOT_STAGED = {"mkdocs.yml", "build_site.py"}
STAGED_SUFFIXES = {".md", ".png", ".jpg", ".svg", ".gif"}
NOTEBOOK_SECTION = "Notebooks"
#: Per-cell limit when a notebook is executed for the site (s).
CELL_TIMEOUT_S = 1800

MATHJAX_JS = """window.MathJax = {
  tex: {inlineMath: [["\\\\(", "\\\\)"]], displayMath: [["\\\\[", "\\\\]"]],
        processEscapes: true, processEnvironments: true},
  options: {ignoreHtmlClass: ".*|", processHtmlClass: "arithmatex"}
};
document$.subscribe(() => {
  if (window.MathJax && MathJax.typesetPromise) {
    MathJax.startup.output.clearCache(); MathJax.typesetClear(); MathJax.texReset();
    MathJax.typesetPromise();
  }
});
"""


# --------------------------------------------------------------------------- staging


def stage_docs(docs: Path, staging: Path) -> list[Path]:
    """Copy the pages, figures and tables of ``docs/`` (any depth) into a fresh ``staging``."""
    if staging.resolve() in (docs.resolve(), *docs.resolve().parents):
        raise SystemExit(f"--staging {staging} would delete {docs}: name a folder of its own")
    if staging.exists():
        shutil.rmtree(staging)
    copied = []
    for src in sorted(docs.rglob("*")):
        rel = src.relative_to(docs)
        if not src.is_file() or rel.name in NOT_STAGED or src.suffix not in STAGED_SUFFIXES:
            continue
        dst = staging / rel
        dst.parent.mkdir(parents=True, exist_ok=True)
        shutil.copy2(src, dst)
        copied.append(dst)
    js = staging / "javascripts" / "mathjax.js"
    js.parent.mkdir(parents=True, exist_ok=True)
    js.write_text(MATHJAX_JS)
    return copied


# --------------------------------------------------------------------------- Markdown helpers

_MD_SPECIAL = re.compile(r"([\\*_\[\]|#])")


def md_text(text: str) -> str:
    """Plain text as Markdown: HTML and Markdown's special characters escaped, except inside
    backtick code spans, which stay code."""
    parts = re.split(r"(`[^`]*`)", text or "")
    out = []
    for k, part in enumerate(parts):
        if k % 2:  # a code span: only a table's cell separator needs care
            out.append(part.replace("|", "&#124;"))
        else:
            out.append(_MD_SPECIAL.sub(r"\\\1", html.escape(part, quote=False)))
    return "".join(out)


def md_code(value: Any) -> str:
    """A value as an inline code span (``None`` as ``null``), safe in a table cell."""
    text = "null" if value is None else json.dumps(value) if not isinstance(value, str) else value
    text = text.replace("|", "&#124;")
    fence = "``" if "`" in text else "`"
    return f"{fence}{text}{fence}"


def md_table(header: Iterable[str], rows: Iterable[Iterable[str]]) -> list[str]:
    header = list(header)
    lines = ["| " + " | ".join(header) + " |", "|" + " --- |" * len(header)]
    lines += ["| " + " | ".join(cells) + " |" for cells in rows]
    return lines


def anchor(*names: str) -> str:
    """A stable heading id: ``wag-data-verify`` for ("wag", "data", "verify")."""
    return re.sub(r"[^a-z0-9]+", "-", "-".join(names).lower()).strip("-")


# --------------------------------------------------------------------------- CLI reference


def walk_parsers(parser: argparse.ArgumentParser, path: tuple[str, ...] = ("wag",)) -> Iterator:
    """``(command path, parser)`` of ``parser`` and of every sub-command below it, depth first,
    in the order the parser lists them."""
    yield path, parser
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            for name, sub in action.choices.items():
                yield from walk_parsers(sub, (*path, name))


def _option_name(action: argparse.Action) -> str:
    if action.option_strings:
        spelled = ", ".join(action.option_strings)
        if action.nargs == 0:
            return spelled
        metavar = action.metavar or action.dest.upper()
        if isinstance(metavar, tuple):
            metavar = " ".join(metavar)
        return f"{spelled} {metavar}"
    return str(action.metavar or action.dest)


def _option_help(parser: argparse.ArgumentParser, action: argparse.Action) -> str:
    if action.help is None or action.help == argparse.SUPPRESS:
        return ""
    return parser._get_formatter()._expand_help(action)


def _option_default(action: argparse.Action) -> str:
    default = action.default
    if action.nargs == 0 or default is None or default == argparse.SUPPRESS or default is False:
        return ""
    return md_code(str(default))


def option_rows(parser: argparse.ArgumentParser) -> list[tuple[str, str, str]]:
    """``(option, default, help)`` of every argument of ``parser`` except ``-h`` and the
    sub-command choice; choices are part of the help."""
    rows = []
    for action in parser._actions:
        if isinstance(action, (argparse._HelpAction, argparse._SubParsersAction)):
            continue
        text = _option_help(parser, action)
        if action.choices and not isinstance(action.choices, dict):
            text += f" (one of: {', '.join(map(str, action.choices))})"
        rows.append((_option_name(action), _option_default(action), text.strip()))
    return rows


def subcommands(parser: argparse.ArgumentParser) -> dict[str, str]:
    """``{name: help line}`` of the parser's sub-commands, in order."""
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            helps = {a.dest: a.help or "" for a in action._choices_actions}
            return {name: helps.get(name, "") for name in action.choices}
    return {}


def command_section(path: tuple[str, ...], parser: argparse.ArgumentParser) -> list[str]:
    """One command's section: heading, usage, description, sub-commands, options."""
    level = "#" * (2 if len(path) <= 2 else 3)  # wag and its commands, then sub-commands
    name = " ".join(path)
    lines = [f"{level} `{name}` {{#{anchor(*path)}}}", ""]
    lines += ["```text", parser.format_usage().strip().removeprefix("usage: "), "```", ""]
    if parser.description:
        lines += [md_text(" ".join(parser.description.split())), ""]
    subs = subcommands(parser)
    if subs:
        rows = [(f"[`{name} {s}`](#{anchor(*path, s)})", md_text(h)) for s, h in subs.items()]
        lines += [*md_table(["command", "what it does"], rows), ""]
    rows = [(md_code(o), d, md_text(h)) for o, d, h in option_rows(parser)]
    if rows:
        lines += [*md_table(["option", "default", "what it sets"], rows), ""]
    if parser.epilog:
        lines += [md_text(" ".join(parser.epilog.split())), ""]
    return lines


def cli_markdown() -> str:
    """The CLI reference page, from :func:`wag.cli.build_parser` with every command loaded."""
    from wag.cli import build_parser

    lines = [
        "# Command line",
        "",
        "Every `wag` command with its options and defaults, generated from the command's own",
        "parsers when this site was built (`wag COMMAND --help` prints the same).",
        "",
    ]
    for path, parser in walk_parsers(build_parser()):
        lines += command_section(path, parser)
    return "\n".join(lines)


# --------------------------------------------------------------------------- configuration


def _default_cell(value: Any) -> str:
    from wag.config import MISSING

    return "" if value is MISSING else md_code(value)


def config_rows_by_group(rows: Iterable[tuple[str, Any, str, str]]) -> dict[str, list]:
    """Reference rows grouped by their top-level key (the top-level scalars under "top level")."""
    groups: dict[str, list] = {"top level": []}
    for row in rows:
        key = row[0]
        groups.setdefault(key.split(".")[0] if "." in key else "top level", []).append(row)
    return groups


def config_table(rows: Iterable[tuple[str, Any, str, str]]) -> list[str]:
    lines = []
    for group, members in config_rows_by_group(rows).items():
        if not members:
            continue
        lines += [f"### `{group}`" if group != "top level" else "### Top level", ""]
        cells = [(md_code(k), _default_cell(d), md_text(a), md_text(h)) for k, d, a, h in members]
        lines += [*md_table(["key", "default", "allowed", "what it sets"], cells), ""]
    return lines


def flat_settings(settings: dict[str, Any], prefix: str = "") -> list[tuple[str, Any]]:
    """``{"a": {"b": 1}}`` as ``[("a.b", 1)]``: the dotted keys ``--set`` takes."""
    out = []
    for key, value in settings.items():
        if isinstance(value, dict) and value:
            out += flat_settings(value, f"{prefix}{key}.")
        else:
            out.append((f"{prefix}{key}", value))
    return out


def preset_table(presets: dict[str, dict[str, Any]], what: str, prefix: str = "") -> list[str]:
    """One row a preset: its name and the settings it changes, as ``key=value`` code spans."""
    rows = []
    for name, settings in presets.items():
        pairs = flat_settings(settings, prefix)
        shown = [(k, v if isinstance(v, str) else json.dumps(v)) for k, v in pairs]
        text = ", ".join(md_code(f"{k}={v}") for k, v in shown) or "the defaults"
        rows.append((f"`{name}`", text))
    return [*md_table([what, "what it changes"], rows), ""]


def config_markdown() -> str:
    """The configuration reference page: the run keys (:func:`wag.system.presets.reference`),
    the experiments and systems, and the training keys and presets."""
    from wag.nn import train
    from wag.system import presets

    lines = [
        "# Configuration",
        "",
        "A run's configuration is the defaults, then the experiment's preset, then the system's,",
        "then `--set key=value` (dotted keys, e.g. `--set n_particles=20000`). An unknown key or a",
        "value outside what is allowed stops the run with a message naming the key. This page is",
        "generated from the schema that checks them, when the site was built.",
        "",
        "## Run settings (`wag run`, `wag demo`, `wag localize`)",
        "",
        *config_table(presets.reference()),
        "## Experiments",
        "",
        "`wag run EXPERIMENT --system SYSTEM` takes one of these; each changes the defaults above.",
        "",
        *preset_table(presets.EXPERIMENTS, "experiment"),
        "## Systems",
        "",
        "A system sets the `system` key: the network, the measurement model, the filter.",
        "",
        *preset_table(presets.SYSTEMS, "system", "system."),
        "## Training settings (`wag train`)",
        "",
        *config_table(train.TRAIN_SCHEMA.reference(train.DEFAULTS)),
        "## Training presets",
        "",
        *preset_table(train.PRESETS, "preset"),
    ]
    return "\n".join(lines)


# --------------------------------------------------------------------------- API reference

try:  # the docs extra: mkdocstrings-python loads this class as a griffe extension
    from griffe import Extension as _GriffeExtension
except ImportError:  # only the page generators are used (no site build)
    _GriffeExtension = object

#: A reST role of the docstrings: ``:func:`name```, ``:class:`~wag.x.Y```.
ROLE = re.compile(r":(?:py:)?(?:func|class|meth|mod|data|attr|exc|obj|const):`(~?)\.?([^`<>]+)`")


def role_targets(target: str, obj_path: str, module_path: str) -> tuple[str, ...]:
    """Where a role's target may be documented: as written when it is a ``wag`` path, else
    beside the object (a method of the same class), then in the object's module."""
    if target.split(".")[0] == "wag":
        return (target,)
    parent = obj_path.rsplit(".", 1)[0]
    return tuple(dict.fromkeys((f"{parent}.{target}", f"{module_path}.{target}")))


def rest_roles_to_autorefs(text: str, obj_path: str, module_path: str) -> str:
    """Docstring text with each reST role as a code span linked to its target's API entry when
    the site documents it (an optional cross-reference: plain code otherwise, no warning)."""

    def link(m: re.Match) -> str:
        short, target = m.group(1), m.group(2).strip()
        shown = target.rsplit(".", 1)[-1] if short else target
        first, *rest = role_targets(target, obj_path, module_path)
        slug = f' slug="{rest[0]}"' if rest else ""
        code = f"<code>{html.escape(shown)}</code>"
        return f'<autoref identifier="{first}"{slug} optional>{code}</autoref>'

    return ROLE.sub(link, text)


class ReSTRoles(_GriffeExtension):
    """Griffe extension (docs/mkdocs.yml): the docstrings' reST roles become cross-references."""

    def on_instance(self, *, obj, **kwargs: Any) -> None:
        if obj.docstring is not None:
            module = obj.module.path if not obj.is_module else obj.path
            obj.docstring.value = rest_roles_to_autorefs(obj.docstring.value, obj.path, module)


#: The API page's sections: (title, introduction, packages); each package's face first, then
#: every public module of it (discovered, so a new module appears by itself), in file order.
API_SECTIONS: tuple[tuple[str, str, tuple[str, ...]], ...] = (
    (
        "The online localiser",
        "`wag.Localizer`, `wag.Prior` and `wag.Estimate`: localise a robot one image at a time.",
        ("wag", "wag.localizer"),
    ),
    (
        "Filters and models",
        "The particle and grid filters, the motion and measurement models (Eq. 3-4).",
        ("wag.filter",),
    ),
    (
        "The tile database",
        "Tile embeddings, the similarity kernels, the max search, the database file.",
        ("wag.tiles",),
    ),
    ("Networks", "The Siamese network, its losses (Eq. 1-2), training and embedding.", ("wag.nn",)),
    ("Worlds", "The synthetic cities, their renderers and real areas.", ("wag.world",)),
    (
        "Systems and experiments",
        "What a configuration names, and the runner that tracks the paper's routes.",
        ("wag.system", "wag.experiments"),
    ),
    (
        "Recordings and Ray",
        "Rerun recordings and layouts; the Ray cluster, tile embedding and sweeps.",
        ("wag.rerun_log", "wag.distributed"),
    ),
    (
        "Studies and figures",
        "What runs for a figure or table, and the drawing (`wag figures`).",
        ("wag.studies", "wag.figures"),
    ),
    (
        "Data and metrics",
        "The data manifest, VIGOR, the Google fetchers, training pairs; recall@k.",
        ("wag.data", "wag.retrieval"),
    ),
    (
        "Foundations",
        "Geometry, configuration, errors, files, the data root and memory checks.",
        ("wag.geo", "wag.config", "wag.errors", "wag.io", "wag.paths", "wag.memory"),
    ),
)


def _source(dotted: str) -> Path:
    return ROOT / Path(*dotted.split("."))


def _is_package(dotted: str) -> bool:
    return (_source(dotted) / "__init__.py").is_file()


def api_modules(dotted: str) -> list[str]:
    """``dotted`` and, for a package other than ``wag`` itself, its public modules (no name
    starting with ``_``), sorted."""
    if dotted == "wag" or not _is_package(dotted):
        return [dotted]
    names = sorted(p.stem for p in _source(dotted).glob("*.py") if not p.stem.startswith("_"))
    return [dotted, *(f"{dotted}.{n}" for n in names)]


def api_markdown(sections=API_SECTIONS) -> str:
    """The API page: one ``:::`` block per module (a package's face: its docstring only; the
    lazy faces re-export names that their modules document), so each class's anchor is its
    defining module's dotted path, e.g. ``#wag.filter.measurement.GaussianModel``."""
    lines = [
        "# API",
        "",
        "The public API from the docstrings. A package's face re-exports the names of its",
        "modules (`from wag.filter import ParticleFilter`); each name is documented under the",
        "module that defines it.",
        "",
    ]
    for title, intro, packages in sections:
        lines += [f"## {title}", "", intro, ""]
        for dotted in (m for p in packages for m in api_modules(p)):
            lines += [f"::: {dotted}", "    options:", "      heading_level: 3"]
            if _is_package(dotted):
                lines += ["      members: false"]
            lines += [""]
    return "\n".join(lines)


def write_reference(staging: Path) -> list[Path]:
    folder = staging / "reference"
    folder.mkdir(parents=True, exist_ok=True)
    pages = {"cli.md": cli_markdown(), "config.md": config_markdown(), "api.md": api_markdown()}
    for name, text in pages.items():
        (folder / name).write_text(text + "\n")
    return [folder / name for name in pages]


# --------------------------------------------------------------------------- notebooks


def sources_digest(package: Path = ROOT / "wag") -> str:
    """sha256 of wag's sources (``.py``, ``.json``) and of the shipped networks' sizes: an
    executed notebook is reused only while this is unchanged."""
    h = hashlib.sha256()
    for p in sorted(package.rglob("*")):
        if p.suffix in {".py", ".json"} and "__pycache__" not in p.parts:
            h.update(str(p.relative_to(package)).encode() + b"\0" + p.read_bytes() + b"\0")
        elif p.suffix == ".pt":
            h.update(f"{p.relative_to(package)}:{p.stat().st_size}".encode())
    return h.hexdigest()


def file_sha256(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def full_copy(path: Path, reports: Path = ROOT / "reports" / "notebooks") -> Path | None:
    """The full-mode executed copy ``make figures`` wrote for ``path``, if it is newer than the
    notebook and was executed with ``QUICK = False``."""
    import nbformat

    from wag.figures.notebooks import INJECTED_TAG

    copy = reports / path.name
    if not copy.is_file() or copy.stat().st_mtime < path.stat().st_mtime:
        return None
    nb = nbformat.read(copy, as_version=4)
    injected = [c for c in nb.cells if INJECTED_TAG in c.get("metadata", {}).get("tags", [])]
    return copy if injected and "QUICK = False" in injected[0].source else None


def banner(nb, text: str):
    """``nb`` with a first markdown cell saying how it was executed."""
    import nbformat

    cell = nbformat.v4.new_markdown_cell(f"> **How this page was made.** {text}")
    cell["id"] = "site-banner"
    nb.cells.insert(0, cell)
    return nb


def quick_banner(version: str, date: str) -> str:
    return (
        f"Executed in quick mode for this site on {date} with wag {version}: small runs, so its "
        "numbers differ from the full ones; the full numbers are on the "
        "[Results](../results/index.html) pages."  # a notebook page links to the built page
    )


def execute_quick(path: Path, out: Path, runs: Path) -> float:
    """Execute ``path`` in quick mode into ``out``; the runs go under ``runs`` (``$WAG_RUNS``),
    never into the checkout. Returns the seconds it took."""
    import nbformat

    from wag.figures.notebooks import execute_notebook

    previous = os.environ.get("WAG_RUNS")
    os.environ["WAG_RUNS"] = str(runs)
    try:
        nb, took = execute_notebook(path, {"QUICK": True}, timeout_s=CELL_TIMEOUT_S)
    finally:
        if previous is None:
            os.environ.pop("WAG_RUNS", None)
        else:
            os.environ["WAG_RUNS"] = previous
    out.parent.mkdir(parents=True, exist_ok=True)
    nbformat.write(nb, out)
    return took


def quick_copy(path: Path, cache: Path, runs: Path, digest: str) -> tuple[Path, str, str]:
    """The quick-mode executed copy of ``path`` in ``cache``, executed again only when the
    notebook or wag's sources changed; ``(copy, banner, how)``."""
    from wag.version import __version__

    copy, stamp = cache / path.name, cache / (path.name + ".key.json")
    key = {"notebook": file_sha256(path), "wag": digest, "mode": "quick"}
    record = json.loads(stamp.read_text()) if stamp.is_file() else {}
    how = "quick (cached)"
    if record.get("key") != key or not copy.is_file():
        stamp.unlink(missing_ok=True)
        execute_quick(path, copy, runs)
        record = {"key": key, "date": dt.date.today().isoformat(), "version": __version__}
        stamp.write_text(json.dumps(record))
        how = "quick (executed)"
    return copy, quick_banner(record["version"], record["date"]), how


def stage_notebook(path: Path, mode: str, cache: Path, runs: Path, digest: str) -> tuple:
    """Which executed copy of one notebook the site shows: ``(copy, banner, how)``."""
    if mode == "skip":
        return path, "Not executed: a draft of the site (`--notebooks skip`).", "not executed"
    full = full_copy(path) if mode in ("auto", "full") else None
    if mode == "full" and full is None:
        raise SystemExit(f"{path.name}: no full-mode copy in reports/notebooks/; run make figures")
    if full is not None:
        date = dt.date.fromtimestamp(full.stat().st_mtime).isoformat()
        return full, f"Executed in full mode by `make figures` on {date}.", "full (make figures)"
    return quick_copy(path, cache, runs, digest)


def notebook_title(path: Path) -> str:
    """A short title for the navigation: the number and the notebook's first Markdown heading
    up to its first colon or bracket (``03 Chicago``)."""
    import nbformat

    nb = nbformat.read(path, as_version=4)
    headings = [
        line.lstrip("#").strip()
        for cell in nb.cells
        if cell.cell_type == "markdown"
        for line in cell.source.splitlines()
        if line.startswith("#")
    ]
    title = re.split(r":| \(", headings[0])[0].strip() if headings else path.stem
    number = path.name.split("_")[0]
    return f"{number} {title}" if number.isdigit() else title


def stage_notebooks(staging: Path, mode: str, build: Path) -> list[tuple[str, str]]:
    """Executed copies of the notebooks of ``NOTEBOOKS`` in ``staging/notebooks/``; returns the
    navigation entries ``(title, page)``. ``mode`` skip: the notebooks as committed, without
    outputs (a quick draft)."""
    import nbformat

    from wag.figures.notebooks import notebook_paths

    cache, runs = build / "docs-notebooks", build / "docs-notebook-runs"
    cache.mkdir(parents=True, exist_ok=True)
    digest, entries = sources_digest(), []
    (staging / "notebooks").mkdir(parents=True, exist_ok=True)
    for path in notebook_paths(ROOT):
        print(f"  notebook {path.name}: ", end="", flush=True)
        t0 = time.perf_counter()
        copy, text, how = stage_notebook(path, mode, cache, runs, digest)
        nb = banner(nbformat.read(copy, as_version=4), text)
        nbformat.write(nb, staging / "notebooks" / path.name)
        print(f"{how} in {time.perf_counter() - t0:.1f} s", flush=True)
        entries.append((notebook_title(path), f"notebooks/{path.name}"))
    return entries


# --------------------------------------------------------------------------- mkdocs


def nav_pages(nav: Any) -> Iterator[str]:
    """Every page a navigation names (nested sections walked)."""
    if isinstance(nav, str):
        yield nav
    elif isinstance(nav, list):
        for item in nav:
            yield from nav_pages(item)
    elif isinstance(nav, dict):
        for value in nav.values():
            yield from nav_pages(value)


def read_config() -> dict[str, Any]:
    """docs/mkdocs.yml as mkdocs reads it (``!ENV``, ``!relative`` and ``!!python/name`` tags
    resolved), not yet validated."""
    import yaml
    from mkdocs.config.defaults import MkDocsConfig
    from mkdocs.utils.yaml import get_yaml_loader

    loader = get_yaml_loader(config=MkDocsConfig(config_file_path=str(CONFIG)))
    with open(CONFIG, "rb") as f:
        return yaml.load(f, Loader=loader)


def stub_missing(staging: Path) -> list[str]:
    """A one-line page for each page of the navigation missing from ``staging`` (drafts)."""
    pages = [p for p in nav_pages(read_config()["nav"]) if not p.startswith("notebooks/")]
    missing = [p for p in pages if not (staging / p).exists()]
    for page in missing:
        (staging / page).parent.mkdir(parents=True, exist_ok=True)
        (staging / page).write_text(f"# {Path(page).stem}\n\nNot written yet.\n")
    return missing


def load_config(
    staging: Path, site: Path, notebooks: list[tuple[str, str]] | None, strict: bool, **overrides
):
    """docs/mkdocs.yml on the staging folder into ``site``, with the Notebooks section of the
    navigation from ``notebooks`` (none: no section); ``overrides`` replace settings."""
    from mkdocs.config import load_config as mkdocs_config

    nav = []
    for item in read_config()["nav"]:
        if isinstance(item, dict) and NOTEBOOK_SECTION in item:
            if notebooks:
                nav.append({NOTEBOOK_SECTION: [{t: p} for t, p in notebooks]})
            continue
        nav.append(item)
    settings = {"nav": nav, "strict": strict, "docs_dir": str(staging), "site_dir": str(site)}
    return mkdocs_config(str(CONFIG), **{**settings, **overrides})


class _Collect(logging.Handler):
    """Keeps every warning and error mkdocs logs, to print them together at the end."""

    def __init__(self) -> None:
        super().__init__(logging.WARNING)
        self.records: list[str] = []

    def emit(self, record: logging.LogRecord) -> None:
        self.records.append(f"{record.levelname}: {record.getMessage()}")


def mkdocs_build(config) -> list[str]:
    """Build; returns the warnings; raises ``SystemExit`` when the (strict) build fails."""
    from mkdocs.commands.build import build
    from mkdocs.exceptions import Abort, MkDocsException

    collect = _Collect()
    logger = logging.getLogger("mkdocs")
    logger.addHandler(collect)
    try:
        build(config)
    except (Abort, MkDocsException) as exc:
        problems = "\n  ".join(collect.records) or str(exc)
        raise SystemExit(f"mkdocs build failed ({exc}):\n  {problems}") from None
    except Exception:
        print("\n".join(collect.records), file=sys.stderr)
        raise
    finally:
        logger.removeHandler(collect)
    return collect.records


def build_site(staging: Path, out: Path, notebooks, strict: bool) -> list[str]:
    """Build into a temporary folder beside ``out``, then replace ``out`` with it."""
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{out.name}-", dir=out.parent))
    try:
        warnings = mkdocs_build(load_config(staging, tmp, notebooks, strict))
        old = out.with_name(f".{out.name}-old")
        if out.exists():
            out.rename(old)
        tmp.rename(out)
        shutil.rmtree(old, ignore_errors=True)
        return warnings
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


# --------------------------------------------------------------------------- command


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--out", type=Path, default=ROOT / "site", help="the site's folder")
    p.add_argument(
        "--staging", type=Path, default=ROOT / "build" / "docs-src", help="the staged pages"
    )
    p.add_argument(
        "--notebooks",
        choices=["auto", "quick", "full", "skip"],
        default="auto",
        help="auto: make figures' full-mode copies where there are, else quick mode; skip: none",
    )
    p.add_argument("--no-strict", action="store_true", help="warnings do not fail (drafts)")
    p.add_argument(
        "--stub-missing",
        action="store_true",
        help="drafts only: a one-line page, in the staging folder, for each page of the navigation "
        "that docs/ does not have yet",
    )
    return p.parse_args(argv)


def main(argv: list[str] | None = None) -> int:
    args = parse_args(argv)
    t0 = time.perf_counter()
    staging, out = args.staging.resolve(), args.out.resolve()
    os.chdir(ROOT)  # mkdocs-jupyter's cache_dir (docs/mkdocs.yml) is relative to it
    print(f"staging {len(stage_docs(DOCS, staging))} files of docs/ in {staging}", flush=True)
    print(f"generated {', '.join(p.name for p in write_reference(staging))}", flush=True)
    notebooks = stage_notebooks(staging, args.notebooks, staging.parent)
    if args.stub_missing:
        for page in stub_missing(staging):
            print(f"  stub for the missing page {page}")
    try:
        warnings = build_site(staging, out, notebooks, strict=not args.no_strict)
    except SystemExit as exc:
        print(exc, file=sys.stderr)
        return 1
    for w in warnings:
        print(f"  {w}")
    print(f"site built in {time.perf_counter() - t0:.0f} s: {out / 'index.html'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
