"""A page holds no number that no generated table holds.

Every number in the prose of ``docs/results/*.md`` and of ``README.md`` (outside its generated
blocks) must be one of:
- a number of a generated source: ``docs/table_*.md``, ``docs/vigor_protocols.md``,
  ``docs/vigor_protocols_pose*.md``, ``docs/benchmarks.md`` (when present) and README's blocks
  between ``<!-- generated:... -->`` and ``<!-- /generated -->``; as written, or rounded to
  the prose's digits (51.7 -> "52"), or in the unit the prose names (1303 m -> "1.3 km", 0.787 ->
  "79 %");
- a setting read from the code (:func:`code_settings`: the presets' defaults, the grids, the
  sensitivity grids, the paper's values, the worlds the shipped networks were trained on);
- in :data:`ALLOWED`, each with its reason.

Not scanned: code spans and blocks, maths, link targets and image paths, HTML comments, the
snippet lines that include a generated table (``--8<-- "table_x.md"``), list numbering, "Eq. N",
and numbers inside names (``C-1``, ``R@10``, ``float32``, ``top-5``).
"""

from __future__ import annotations

import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
DOCS = ROOT / "docs"

#: Numbers a page may hold that are neither generated nor a setting, with the reason.
ALLOWED: dict[str, str] = {
    "360": "a panorama's field of view (360°)",
}

FIX = (
    "regenerate the table with `wag figures --only GROUP --publish docs` (groups in "
    "wag/cli/figures_groups.py), or quote the table's value, or drop the number"
)

# A number: 1,234.5 | 1234.5 | 1.2e+03, optionally with a k/M suffix (358k, 16.8M). A minus is a
# sign only where it cannot be a range's dash ("9-11") or a name's hyphen ("C-1", "top-5").
_NUMBER = re.compile(
    r"(?P<sign>(?<![\w@.,#)\]*-])-)?"
    r"(?(sign)|(?<![\w@.,#])(?<![A-Za-z_]-))"
    r"(?P<num>\d{1,3}(?:,\d{3})+(?:\.\d+)?|\d+(?:\.\d+)?(?:[eE][+-]?\d+)?)"
    r"(?P<suffix>[kM](?![A-Za-z]))?(?![\w@]|\.\d|,\d{3})"
    r"(?P<unit>\s?(?:%|km|GB|s)(?!\w))?"
)
# Numbers that are a name's part: C-1, R@1, Eq. 4, Fig. 3, top-5.
_NAMES = re.compile(r"\b(?:Eqs?\.|Equations?|Fig\.|Table|Section)\s*\d+(?:\s*[-–,]\s*\d+)*")
_GENERATED_BLOCK = re.compile(r"<!--\s*generated:.*?-->(.*?)<!--\s*/generated\s*-->", re.S)
_FENCE = re.compile(r"^\s*(```|~~~)")
_SNIPPET = re.compile(r'^\s*-{1,2}8<-{1,2}\s+"([^"]+)"\s*$')


# ---------------------------------------------------------------------------------------------
# Extraction
# ---------------------------------------------------------------------------------------------


def _strip_inline(line: str) -> str:
    """The prose of one Markdown line: no code spans, maths, link targets, image paths, HTML
    comments or tags, attribute lists, footnote marks, list numbering or names with numbers."""
    line = re.sub(r"`[^`]*`", " ", line)
    line = re.sub(r"\$\$.*?\$\$|\$[^$]+\$", " ", line)
    line = re.sub(r"<!--.*?-->", " ", line)
    line = re.sub(r"\]\([^)]*\)", "] ", line)  # link and image targets
    line = re.sub(r"^\s*\[[^\]]+\]:\s*\S+", " ", line)  # reference-style link definitions
    line = re.sub(r"<[^>]+>", " ", line)
    line = re.sub(r"\{[:#.][^}]*\}", " ", line)
    line = re.sub(r"\[\^[^\]]+\]", " ", line)
    line = re.sub(r"^\s*\d+\.\s", " ", line)
    return _NAMES.sub(" ", line)


def numbers_and_units(text: str) -> list[tuple[str, str]]:
    """``(number, unit)`` of each number of ``text``: the number as written, without thousands
    separators (``1,234`` -> ``1234``), a k/M suffix kept (``16.8M``); the unit that follows it
    when it is one of %, km, GB, s (else "")."""
    out = []
    for m in _NUMBER.finditer(text):
        digits = m.group("num").replace(",", "")
        number = (m.group("sign") or "") + digits + (m.group("suffix") or "")
        out.append((number, (m.group("unit") or "").strip()))
    return out


def numbers_in(text: str) -> list[str]:
    """The numbers of ``text`` (:func:`numbers_and_units` without the units)."""
    return [number for number, _ in numbers_and_units(text)]


def prose_lines(text: str) -> list[tuple[int, str]]:
    """``(line number, prose)`` of a Markdown page, outside code blocks, maths blocks, HTML
    comments, generated blocks and snippet lines."""
    text = _GENERATED_BLOCK.sub(lambda m: "\n" * m.group(0).count("\n"), text)
    text = re.sub(r"<!--.*?-->", lambda m: "\n" * m.group(0).count("\n"), text, flags=re.S)
    out, fenced, maths = [], False, False
    for i, line in enumerate(text.splitlines(), start=1):
        if _FENCE.match(line):
            fenced = not fenced
            continue
        if line.strip() == "$$":
            maths = not maths
            continue
        if fenced or maths or _SNIPPET.match(line):
            continue
        out.append((i, _strip_inline(line)))
    return out


def _value(number: str) -> float:
    scale = {"k": 1e3, "M": 1e6}.get(number[-1], 1.0)
    return float(number.rstrip("kM")) * scale


def _decimals(number: str) -> int:
    """Digits the prose number was written to (``16.8M``: 0.1 million -> -5)."""
    body = number.rstrip("kM")
    places = len(body.split(".")[1]) if "." in body and "e" not in body.lower() else 0
    return places - {"k": 3, "M": 6}.get(number[-1], 0)


# ---------------------------------------------------------------------------------------------
# The numbers a page may hold
# ---------------------------------------------------------------------------------------------


def generated_sources(root: Path = ROOT) -> dict[str, str]:
    """Name -> text of every generated source (see the module's docstring)."""
    docs = root / "docs"
    paths = sorted(docs.glob("table_*.md")) + [
        docs / "vigor_protocols.md",
        docs / "vigor_protocols_pose.md",
        docs / "vigor_protocols_pose_cross.md",
        docs / "benchmarks.md",
    ]
    out = {p.name: p.read_text() for p in paths if p.exists()}
    readme = root / "README.md"
    if readme.exists():
        blocks = _GENERATED_BLOCK.findall(readme.read_text())
        out["README.md (generated blocks)"] = "\n".join(blocks)
    return out


def _flat_numbers(obj) -> list[float]:
    if isinstance(obj, bool) or obj is None:
        return []
    if isinstance(obj, (int, float)):
        return [float(obj)]
    if isinstance(obj, dict):
        return [v for x in obj.values() for v in _flat_numbers(x)]
    if isinstance(obj, (list, tuple, range)):
        return [v for x in obj for v in _flat_numbers(x)]
    return []


def _worlds_numbers(meta: dict) -> list[float]:
    """Seed ranges (first, last) and counts of a checkpoint's training and validation worlds."""
    from wag.nn.checkpoint import checkpoint_worlds

    out = [float(meta.get("epoch") or 0), float(meta.get("world", {}).get("n_train") or 0)]
    for worlds in checkpoint_worlds(meta).values():
        presets = {w["preset"] for w in worlds}
        out.append(float(len(presets)))
        for preset in presets:
            seeds = [w["seed"] for w in worlds if w["preset"] == preset]
            out += [float(min(seeds)), float(max(seeds)), float(len(seeds))]
    return out


def code_settings() -> set[float]:
    """Settings read from the code: the presets' defaults, experiments and grids, the paper's
    values, the full runs' worlds and seeds, and the shipped networks' worlds."""
    from wag.geo import GRID_PRESETS
    from wag.nn.checkpoint import read_checkpoint
    from wag.studies.runs import FULL_SEEDS, FULL_WORLDS
    from wag.system import presets as p

    values = _flat_numbers(
        [p.DEFAULTS, p.EXPERIMENTS, p.FINE_DEFAULTS, p.MAX_SEARCH_DEFAULTS, p.SENSITIVITY_GRIDS]
        + [p.PAPER_CHICAGO, p.PAPER_SINGAPORE, p.PAPER_SIMILARITY_S_PER_STEP_CHICAGO]
        + [FULL_SEEDS, FULL_WORLDS]
    )
    for preset in GRID_PRESETS.values():
        g = preset.grid
        values += [g.tile_m, g.rows, g.cols, g.rows * g.cols]
    for name in ("trinomial", "multi-trinomial", "cross-trinomial", "multi-triplet"):
        values += _worlds_numbers(read_checkpoint(name, verify_manifest=False)["meta"])
    return set(values)


class _Accepted:
    """The numbers a page may hold: ``exact`` strings or equal values, or a value written with
    more digits rounded to the prose's (51.7 -> "52", 2.773 -> "2.8"; a setting counts as exact).
    A value may also be quoted in the unit the prose names: a fraction as a percentage ("79 %"
    for 0.787), a thousandth for km, GB or s ("1.3 km" for 1303 m, "2.2 GB" for 2215 MB)."""

    def __init__(self, exact: set[str], values: dict[float, int]):
        """``values``: value -> the most decimal places it is written with (99: a setting)."""
        self.exact = exact
        pct = {v * 100: d - 2 for v, d in values.items() if abs(v) <= 1}
        kilo = {v / 1000: d + 3 for v, d in values.items() if abs(v) >= 100}
        self.values = {"": values, "%": {**pct, **values}, "k": {**kilo, **values}}
        self._rounded: dict[tuple[str, int], set[float]] = {}

    def accepts(self, number: str, unit: str = "") -> bool:
        if number.lstrip("-") in self.exact:
            return True
        kind = "%" if unit == "%" else ("k" if unit else "")
        places = _decimals(number)
        if (kind, places) not in self._rounded:
            self._rounded[kind, places] = {
                round(abs(v), places) for v, d in self.values[kind].items() if d >= places
            }
        return round(abs(_value(number)), places) in self._rounded[kind, places]


def _places(number: str) -> int:
    """Decimal places a generated number is written with (``3.83e+03``: -1)."""
    body = number.rstrip("kM")
    if "e" in body.lower():
        mantissa, exponent = body.lower().split("e")
        digits = len(mantissa.split(".")[1]) if "." in mantissa else 0
        return digits - int(exponent)
    return _decimals(number)


def unsourced_numbers(
    page: Path, sources: dict[str, str], settings: set[float], label: str | None = None
) -> list[str]:
    """One line per number of ``page``'s prose that no source, setting or :data:`ALLOWED`
    holds: ``page:line: 'number' in: prose``."""
    generated = [n for text in sources.values() for n in numbers_in(text)]
    exact = {n.lstrip("-") for n in generated} | set(ALLOWED)
    values = dict.fromkeys(settings, 99)
    for n in generated:
        v = abs(_value(n))
        values[v] = max(values.get(v, -99), _places(n))
    accepted = _Accepted(exact, values)
    bad = []
    for line_no, prose in prose_lines(page.read_text()):
        for number, unit in numbers_and_units(prose):
            if not accepted.accepts(number, unit):
                bad.append(f"{label or page.name}:{line_no}: {number!r} in: {prose.strip()[:110]}")
    return bad


def _report(bad: list[str]) -> str:
    return f"{len(bad)} number(s) no generated table holds; {FIX}:\n" + "\n".join(bad)


# ---------------------------------------------------------------------------------------------
# The tests
# ---------------------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def sources() -> dict[str, str]:
    return generated_sources()


@pytest.fixture(scope="module")
def settings() -> set[float]:
    return code_settings()


RESULTS_PAGES = sorted((DOCS / "results").glob("*.md"))


@pytest.mark.parametrize("page", RESULTS_PAGES, ids=[p.name for p in RESULTS_PAGES])
def test_results_page_holds_only_generated_numbers(page, sources, settings):
    bad = unsourced_numbers(page, sources, settings, label=f"docs/results/{page.name}")
    assert not bad, _report(bad)


def test_readme_holds_only_generated_numbers(sources, settings):
    bad = unsourced_numbers(ROOT / "README.md", sources, settings, label="README.md")
    assert not bad, _report(bad)


@pytest.mark.parametrize("page", RESULTS_PAGES, ids=[p.name for p in RESULTS_PAGES])
def test_results_page_snippets_name_existing_files(page):
    missing = [
        f"docs/results/{page.name}:{i}: {m.group(1)}"
        for i, line in enumerate(page.read_text().splitlines(), start=1)
        if (m := _SNIPPET.match(line)) and not (DOCS / m.group(1)).exists()
    ]
    assert not missing, "snippets name files missing from docs/:\n" + "\n".join(missing)


def test_numbers_are_read_as_written():
    text = "From 1,234 to 51.7 m (-0.728), steps 9-11 at 0.59 × and 87 %; 358k, 16.8M, 3.83e+03."
    assert numbers_in(text) == ["1234", "51.7", "-0.728", "9", "11", "0.59", "87"] + [
        "358k",
        "16.8M",
        "3.83e+03",
    ]
    prose = dict(prose_lines("C-1 and R@10 in float32, top-5, Eq. 1-2, `x = 7`, [a](b_9.md)\n"))
    assert numbers_in(prose[1]) == []


def test_checker_catches_a_made_up_number(tmp_path):
    sources = {"table_x.md": "| a | b |\n| --- | --- |\n| 51.7 | 1303 |\n| 0.787 | 16777216 |\n"}
    page = tmp_path / "page.md"
    page.write_text(
        "# A page\n"
        '--8<-- "table_x.md"\n'
        "WAG averages 51.7 m, about 52 m, and ends 1.3 km off; 79 % within 10 m.\n"
        "It has 16.8M tiles, 100,000 particles and reaches `123.456` in code.\n"
        "```\nprint(987.65)\n```\n"
        "But a made-up 43.21 m fails, and so does 77.\n"
        "So do a retyped 51.70, 1.3 m without its unit, and 79 runs.\n"
    )
    bad = unsourced_numbers(page, sources, settings={100000.0, 10.0})
    found = [(b.split(":")[1], b.split(": ")[1]) for b in bad]
    assert found == [
        ("8", "'43.21' in"),
        ("8", "'77' in"),
        ("9", "'51.70' in"),
        ("9", "'1.3' in"),
        ("9", "'79' in"),
    ], bad
    assert "regenerate the table" in _report(bad)
