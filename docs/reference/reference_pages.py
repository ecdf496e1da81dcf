"""The generated reference pages of the documentation site: the command line from the real
argparse parsers (:func:`cli_markdown`), the configuration from the schema that checks it
(:func:`config_markdown`) and the API from the docstrings (:func:`api_markdown`, mkdocstrings
blocks), and the griffe extension that turns the docstrings' reST roles into links
(:class:`ReSTRoles`, named in docs/mkdocs.yml). docs/build_site.py writes the pages into the
staging folder's ``reference/``.
"""

from __future__ import annotations

import argparse
import html
import json
import os
import re
from collections.abc import Iterable, Iterator
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[2]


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
    if isinstance(default, list | tuple):  # as it is typed: --system wag
        return md_code(" ".join(map(str, default))) if default else ""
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


def usage(parser: argparse.ArgumentParser) -> str:
    """The parser's usage without ``usage: `` and with its continuation lines dedented to match."""
    first, *rest = parser.format_usage().strip().splitlines()
    pad = " " * len("usage: ")
    return "\n".join([first.removeprefix("usage: "), *(r.removeprefix(pad) for r in rest)])


def command_section(path: tuple[str, ...], parser: argparse.ArgumentParser) -> list[str]:
    """One command's section: heading, usage, description, sub-commands, options."""
    level = "#" * (2 if len(path) <= 2 else 3)  # wag and its commands, then sub-commands
    name = " ".join(path)
    lines = [f"{level} `{name}` {{#{anchor(*path)}}}", ""]
    lines += ["```text", usage(parser), "```", ""]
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
    previous = os.environ.get("COLUMNS")
    os.environ["COLUMNS"] = "90"  # argparse wraps the usage to the terminal: the same page anywhere
    try:
        for path, parser in walk_parsers(build_parser()):
            lines += command_section(path, parser)
    finally:
        if previous is None:
            os.environ.pop("COLUMNS")
        else:
            os.environ["COLUMNS"] = previous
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
