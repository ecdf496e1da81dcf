"""The README's headline results: a compact table whose cells are copied verbatim from the published
tables ``docs/table_summary_results.md`` (Chicago C-1..C-3) and ``docs/table_sing_acc.md``
(Singapore), so the README never retypes a number.

* :func:`headline_table`: the two tables' text in, the headline table's Markdown out (pure);
* :func:`replace_block`: put a body between ``<!-- generated: NAME -->`` and
  ``<!-- /generated -->`` in a text (pure);
* :func:`refresh_readme`: the edge that reads the tables under a docs folder and rewrites the
  README's ``headline`` block (``wag figures --publish docs`` and ``docs/refresh_readme.py`` call
  it).
"""

from __future__ import annotations

import re
from pathlib import Path

SUMMARY_TABLE = "table_summary_results.md"
SINGAPORE_TABLE = "table_sing_acc.md"
#: Table fov (a limited field of view, issue 28) and the README's block of its rows.
FOV_TABLE = "table_fov.md"
#: Table fov's columns the README keeps (its other columns stay on the results page).
FOV_COLUMNS = (
    "path",
    "system",
    "converged",
    "final error (m)",
    "final heading error (deg)",
)
#: Table kidnap (``wag figures --only kidnap``) and the columns the README keeps of it.
KIDNAP_TABLE = "table_kidnap.md"
KIDNAP_COLUMNS = ("path", "system", "back within 25 steps", "recovery steps", "final error (m)")
#: Table kidnap_cost, all of whose columns the README keeps but the converged counts.
KIDNAP_COST_TABLE = "table_kidnap_cost.md"
#: The systems of the headline, by the label the tables give them (before any " (...)").
SYSTEMS = ("WAG", "Baseline", "WAG without trinomial", "Dead reckoning")
#: The Chicago metrics, as the first column of Table summary_results names them.
CHICAGO_METRICS = ("average error (m)", "final error (m)", "convergence (steps)")
#: The Singapore metrics, as the column headers of Table sing_acc start.
SINGAPORE_METRICS = ("average error (m)", "final error (m)")
ROUTES = ("chicago-c1", "chicago-c2", "chicago-c3")
#: Shown where a table holds no such value.
MISSING = "n/a"
END = "<!-- /generated -->"


def begin_marker(name: str) -> str:
    """``<!-- generated: NAME -->``, the line that opens a generated block."""
    return f"<!-- generated: {name} -->"


def read_markdown_table(text: str) -> list[dict[str, str]]:
    """The first pipe table of a Markdown text as rows of ``{header: cell}`` (cells stripped).

    Raises ``ValueError`` when the text holds no table."""
    lines = [ln.strip() for ln in text.splitlines()]
    start = next((i for i, ln in enumerate(lines) if ln.startswith("|")), None)
    if start is None or start + 1 >= len(lines) or not lines[start + 1].startswith("| ---"):
        raise ValueError("no Markdown table (a header line and a '| --- |' line) in the text")
    header = _cells(lines[start])
    rows = []
    for line in lines[start + 2 :]:
        if not line.startswith("|"):
            break
        rows.append(dict(zip(header, _cells(line), strict=True)))
    return rows


def _cells(line: str) -> list[str]:
    return [c.strip() for c in line.strip().strip("|").split("|")]


def _system(label: str) -> str:
    """A table's system label without its note: ``Baseline (binomial ...)`` -> ``Baseline``."""
    return label.split(" (", 1)[0].strip()


def _chicago_rows(summary: list[dict[str, str]]) -> list[list[str]]:
    cell = {(r["metric"], _system(r["system"])): r for r in summary}
    out = []
    for route in ROUTES:
        for metric in CHICAGO_METRICS:
            row = [route, metric]
            for k, system in enumerate(SYSTEMS):
                r = cell.get((metric, system), {})
                row.append(r.get(f"{route} ours", MISSING))
                if k < 2:  # the paper's WAG and baseline
                    row.append(r.get(f"{route} paper", MISSING))
            out.append(row)
    return out


def _singapore_rows(sing: list[dict[str, str]]) -> list[list[str]]:
    by_system = {_system(r["system"]): r for r in sing}
    out = []
    for metric in SINGAPORE_METRICS:
        row = ["singapore", metric]
        for k, system in enumerate(SYSTEMS):
            r = by_system.get(system, {})
            row.append(r.get(f"{metric}, ours", MISSING))
            if k < 2:
                row.append(_paper(by_system, system, metric))
        out.append(row)
    return out


def _paper(by_system: dict[str, dict[str, str]], system: str, metric: str) -> str:
    """The paper's Singapore value; its baseline there is CVM-Net, a row of its own."""
    value = by_system.get(system, {}).get(f"{metric}, paper", MISSING)
    cvm = by_system.get("CVM-Net", {}).get(f"{metric}, paper", MISSING)
    if system == "Baseline" and value == MISSING and cvm != MISSING:
        return f"{cvm} (CVM-Net)"
    return value


def headline_table(summary_text: str, singapore_text: str) -> str:
    """The headline table (Markdown, ending in a newline) from the text of
    ``table_summary_results.md`` and ``table_sing_acc.md``: routes C-1..C-3 and Singapore as
    rows, WAG, the baseline (each with the paper's value), WAG without the trinomial loss and
    dead reckoning as columns; every cell is the tables' own text."""
    header = [
        "route",
        "metric",
        "WAG",
        "WAG, paper",
        "Baseline",
        "Baseline, paper",
        "WAG without trinomial",
        "Dead reckoning",
    ]
    import pandas as pd

    from wag.figures.tables import markdown_table

    rows = _chicago_rows(read_markdown_table(summary_text))
    rows += _singapore_rows(read_markdown_table(singapore_text))
    return markdown_table(pd.DataFrame(rows, columns=header))


def headline_from_docs(docs_dir: str | Path) -> str:
    """:func:`headline_table` of the published tables under ``docs_dir``."""
    docs = Path(docs_dir)
    return headline_table(
        (docs / SUMMARY_TABLE).read_text(encoding="utf-8"),
        (docs / SINGAPORE_TABLE).read_text(encoding="utf-8"),
    )


def fov_headline(
    fov_text: str,
    paths: tuple[str, ...] = ("chicago-c1-fov90", "chicago-c2-fov90", "chicago-c3-fov90"),
) -> str:
    """The README's ``fov`` block: the rows of Table fov (``table_fov.md``'s text) on
    ``paths``, its :data:`FOV_COLUMNS` only, every cell the table's own text."""
    import pandas as pd

    from wag.figures.tables import markdown_table

    rows = [r for r in read_markdown_table(fov_text) if r.get("path") in paths]
    return markdown_table(
        pd.DataFrame([[r[c] for c in FOV_COLUMNS] for r in rows], columns=FOV_COLUMNS)
    )


def kidnap_headline(kidnap_text: str) -> str:
    """The README's ``kidnap`` block: Table kidnap's rows (``table_kidnap.md``'s text), its
    :data:`KIDNAP_COLUMNS` only, every cell the table's own text."""
    import pandas as pd

    from wag.figures.tables import markdown_table

    rows = read_markdown_table(kidnap_text)
    return markdown_table(
        pd.DataFrame([[r[c] for c in KIDNAP_COLUMNS] for r in rows], columns=KIDNAP_COLUMNS)
    )


def replace_block(text: str, name: str, body: str) -> str:
    """``text`` with the lines between ``<!-- generated: NAME -->`` and the next
    ``<!-- /generated -->`` replaced by ``body``. Raises ``ValueError`` when the block is absent."""
    begin = re.escape(begin_marker(name))
    pattern = re.compile(rf"({begin}[ \t]*\n)(.*?)(^{re.escape(END)})", re.S | re.M)
    if not pattern.search(text):
        raise ValueError(f"no block {begin_marker(name)} ... {END} in the text")
    body = body if body.endswith("\n") else body + "\n"
    return pattern.sub(lambda m: m.group(1) + body + m.group(3), text, count=1)


def block(text: str, name: str) -> str | None:
    """The body of the ``NAME`` generated block of ``text``, or ``None`` when it has none."""
    begin = re.escape(begin_marker(name))
    m = re.search(rf"{begin}[ \t]*\n(.*?)^{re.escape(END)}", text, re.S | re.M)
    return None if m is None else m.group(1)


def refresh_readme(readme: str | Path, docs_dir: str | Path) -> bool:
    """Rewrite the ``headline`` block of ``readme`` (and its ``fov`` and ``kidnap`` blocks, when
    it has them and ``docs_dir`` holds Tables fov and kidnap) from the tables under ``docs_dir``;
    return whether the file
    changed (``False`` also when it has no such block)."""
    path = Path(readme)
    text = path.read_text(encoding="utf-8")
    if block(text, "headline") is None:
        return False
    new = replace_block(text, "headline", headline_from_docs(docs_dir))
    fov = Path(docs_dir) / FOV_TABLE
    if block(new, "fov") is not None and fov.exists():
        new = replace_block(new, "fov", fov_headline(fov.read_text(encoding="utf-8")))
    kidnap = Path(docs_dir) / KIDNAP_TABLE
    if block(new, "kidnap") is not None and kidnap.exists():
        new = replace_block(new, "kidnap", kidnap_headline(kidnap.read_text(encoding="utf-8")))
    if new == text:
        return False
    from wag.io import write_text

    write_text(path, new)
    return True
