"""Build the documentation site into ``site/``, offline: ``make docs`` runs this script.

It stages the pages in ``build/docs-src/`` (a copy of ``docs/``: the pages, the figures and the
generated tables the pages include), adds the generated pages, and runs ``mkdocs build`` on
``docs/mkdocs.yml`` (``--strict`` unless ``--no-strict``):

* ``reference/cli.md``, ``config.md`` and ``api.md`` (``docs/reference/reference_pages.py``):
  every ``wag`` command from the real argparse parsers; every configuration key from the
  schema, with the experiments, systems and training presets; the public API from the
  docstrings (mkdocstrings);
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
import importlib.util
import json
import logging
import os
import re
import shutil
import sys
import tempfile
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]
DOCS = ROOT / "docs"
CONFIG = DOCS / "mkdocs.yml"
#: Files of docs/ that are the site's machinery, not its pages.
NOT_STAGED = {"mkdocs.yml", "build_site.py"}
#: The generators of reference/api.md, cli.md and config.md.
REFERENCE_PAGES = DOCS / "reference" / "reference_pages.py"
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


def _reference_pages():
    """docs/reference/reference_pages.py: the generators of the reference pages."""
    spec = importlib.util.spec_from_file_location("reference_pages", REFERENCE_PAGES)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


pages = _reference_pages()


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
    from wag.figures.notebooks import execute_notebook

    previous = os.environ.get("WAG_RUNS")
    os.environ["WAG_RUNS"] = str(runs)
    try:
        _, took = execute_notebook(path, {"QUICK": True}, timeout_s=CELL_TIMEOUT_S, output_path=out)
    finally:
        if previous is None:
            os.environ.pop("WAG_RUNS", None)
        else:
            os.environ["WAG_RUNS"] = previous
    return took


def quick_copy(path: Path, cache: Path, runs: Path, digest: str) -> tuple[Path, str, str]:
    """The quick-mode executed copy of ``path`` in ``cache``, executed again when the notebook
    or wag's sources changed, or the copy is not the one recorded (its sha256 in the stamp);
    ``(copy, banner, how)``."""
    from wag.io import file_sha256, write_json
    from wag.version import __version__

    copy, stamp = cache / path.name, cache / (path.name + ".key.json")
    key = {"notebook": file_sha256(path), "wag": digest, "mode": "quick"}
    record = json.loads(stamp.read_text()) if stamp.is_file() else {}
    how = "quick (cached)"
    if record.get("key") != key or not copy.is_file() or record.get("copy") != file_sha256(copy):
        stamp.unlink(missing_ok=True)
        execute_quick(path, copy, runs)
        record = {"key": key, "date": dt.date.today().isoformat(), "version": __version__}
        write_json(stamp, {**record, "copy": file_sha256(copy)})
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
    written = pages.write_reference(staging)
    print(f"generated {', '.join(p.name for p in written)}", flush=True)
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
