"""README.md is a landing page: short, opening with the two commands, free of process words, its
headline table generated from the published tables, and every relative link resolving."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

from wag.figures.headline import (
    FOV_TABLE,
    KIDNAP_TABLE,
    block,
    fov_headline,
    headline_from_docs,
    headline_table,
    kidnap_headline,
    replace_block,
)

ROOT = Path(__file__).resolve().parents[1]
README = ROOT / "README.md"
MAX_LINES = 250
#: Words about how the project is run, not about what it does.
PROCESS_WORDS = re.compile(r"\bissues?\b|\btargets?\s+set\b|\bset\s+for\s+us\b|\bfor us\b", re.I)
_LINK = re.compile(r"!?\[[^\]]*\]\(([^)\s]+)(?:\s+\"[^\"]*\")?\)")


@pytest.fixture(scope="module")
def text() -> str:
    return README.read_text(encoding="utf-8")


def test_at_most_250_lines(text: str) -> None:
    n = len(text.splitlines())
    assert n <= MAX_LINES, f"README.md has {n} lines; move content to docs/ (at most {MAX_LINES})"


def test_opens_with_the_two_commands(text: str) -> None:
    lines = [ln for ln in text.splitlines() if ln.strip()]
    assert lines[0].startswith("# "), "README.md starts with its title"
    assert lines[1].startswith("```"), "the first thing after the title is a code block"
    end = next(i for i in range(2, len(lines)) if lines[i].startswith("```"))
    commands = [ln.split("#")[0].strip() for ln in lines[2:end]]
    assert "make demo" in commands and "make test" in commands, commands


def test_ci_runs_the_readmes_test_command() -> None:
    ci = (ROOT / ".ci" / "run").read_text(encoding="utf-8")
    assert re.search(r"^make test\s*$", ci, re.M), ".ci/run must call `make test`, as README says"


def test_no_process_words(text: str) -> None:
    bad = [
        f"line {i}: {ln.strip()}"
        for i, ln in enumerate(text.splitlines(), 1)
        if PROCESS_WORDS.search(ln)
    ]
    assert not bad, "README.md speaks of how the project is run:\n" + "\n".join(bad)


def test_headline_block_is_the_published_tables(text: str) -> None:
    body = block(text, "headline")
    assert body is not None, "README.md has no <!-- generated: headline --> block"
    assert body == headline_from_docs(ROOT / "docs"), (
        "README.md's headline table differs from docs/table_summary_results.md and "
        "docs/table_sing_acc.md: run `python docs/refresh_readme.py` (or `wag figures "
        "--publish docs`, which refreshes it)"
    )


def test_fov_block_is_table_fov(text: str) -> None:
    body = block(text, "fov")
    assert body is not None, "README.md has no <!-- generated: fov --> block"
    assert body == fov_headline((ROOT / "docs" / FOV_TABLE).read_text(encoding="utf-8")), (
        "README.md's fov table differs from docs/table_fov.md: run `python "
        "docs/refresh_readme.py` (or `wag figures --publish docs`)"
    )


def test_kidnap_block_is_table_kidnap(text: str) -> None:
    body = block(text, "kidnap")
    assert body is not None, "README.md has no <!-- generated: kidnap --> block"
    want = kidnap_headline((ROOT / "docs" / KIDNAP_TABLE).read_text(encoding="utf-8"))
    assert body == want, (
        "README.md's kidnap table differs from docs/table_kidnap.md: run `python "
        "docs/refresh_readme.py` (or `wag figures --publish docs`)"
    )


def test_fov_headline_keeps_the_tables_cells() -> None:
    table = (
        "| path | system | converged | final error (m) | convergence (steps) | "
        "final heading error (deg) | heading error once converged (deg) |\n"
        "| --- | --- | --- | --- | --- | --- | --- |\n"
        "| chicago-c1-fov90 | A | 3/15 | 12.5 [1-2] | 9 | 4.5 | 3.0 |\n"
        "| chicago-c1-fov72 | A | 1/15 | 99 | - | n/a | n/a |\n"
    )
    out = fov_headline(table)
    assert "| chicago-c1-fov90 | A | 3/15 | 12.5 [1-2] | 4.5 |" in out
    assert "fov72" not in out and "convergence" not in out


def test_demo_block_is_a_transcript(text: str) -> None:
    body = block(text, "demo")
    assert body is not None, "README.md has no <!-- generated: demo --> block"
    assert body.startswith("```text\nwag demo:"), "python docs/refresh_readme.py --demo pastes it"


def test_relative_links_resolve(text: str) -> None:
    missing = []
    for target in _LINK.findall(text):
        if re.match(r"[a-z][a-z0-9+.-]*:", target) or target.startswith("#"):
            continue  # a URL or an anchor of this page
        path = target.split("#", 1)[0]
        if not (ROOT / path).exists():
            missing.append(target)
    assert not missing, f"README.md links to files that do not exist: {missing}"


def _table(rows: list[list[str]]) -> str:
    lines = ["| " + " | ".join(rows[0]) + " |", "|" + " --- |" * len(rows[0])]
    return "\n".join(lines + ["| " + " | ".join(r) + " |" for r in rows[1:]]) + "\n\na note\n"


_ROUTES = [f"chicago-c{k} {w}" for k in (1, 2, 3) for w in ("ours", "paper")]
SUMMARY = _table(
    [
        ["metric", "system", *_ROUTES],
        ["average error (m)", "WAG", "1 [0-2]", "10", "2", "20", "3", "30"],
        ["convergence (steps)", "Baseline (a note)", "4 (1/1 conv.)", "-", "5", "-", "6", "-"],
    ]
)
SINGAPORE = _table(
    [
        ["system", "average error (m), ours", "average error (m), paper", "final error (m), ours"],
        ["CVM-Net (Hu et al.)", "n/a", "16.39", "n/a"],
        ["Baseline (binomial)", "7 [6-8]", "n/a", "9"],
    ]
)


def test_headline_copies_cells_verbatim() -> None:
    table = headline_table(SUMMARY, SINGAPORE)
    rows = [r.strip("|").split("|") for r in table.splitlines()[2:]]
    rows = {(r[0].strip(), r[1].strip()): [c.strip() for c in r[2:]] for r in rows}
    # columns: WAG, WAG paper, Baseline, Baseline paper, no-trinomial, dead reckoning
    assert rows[("chicago-c1", "average error (m)")][:2] == ["1 [0-2]", "10"]
    assert rows[("chicago-c3", "average error (m)")][:2] == ["3", "30"]
    assert rows[("chicago-c2", "convergence (steps)")][2:4] == ["5", "-"]
    assert rows[("chicago-c1", "final error (m)")] == ["n/a"] * 6  # not in the table
    assert rows[("singapore", "average error (m)")][2:4] == ["7 [6-8]", "16.39 (CVM-Net)"]
    assert rows[("singapore", "final error (m)")][2] == "9"


def test_replace_block_keeps_the_rest() -> None:
    text = "a\n<!-- generated: x -->\nold\n<!-- /generated -->\nb\n"
    assert (
        replace_block(text, "x", "new") == "a\n<!-- generated: x -->\nnew\n<!-- /generated -->\nb\n"
    )
    assert block(text, "y") is None
    with pytest.raises(ValueError, match="generated: y"):
        replace_block(text, "y", "new")
