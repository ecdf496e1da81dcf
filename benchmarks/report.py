"""The benchmarks' Markdown report: ``docs/benchmarks.md``, one section per benchmark.

Each ``bench_*.py`` builds a :class:`Section` from the numbers it printed and calls
:func:`publish` (through :func:`publish_tables`, which fills in the command line). Run
alone, a benchmark replaces its own section of the page and keeps the others; under
``benchmarks/run_all.py`` (``make benchmark``) it writes its section to the folder named by
``WAG_BENCH_FRAGMENTS`` instead, and run_all assembles the whole page at the end.
``WAG_BENCH_REPORT=0`` publishes nothing (a benchmark's own child processes). The page is
always written to a temporary file first, then renamed over the old one.

A section says the machine it ran on (CPU, cores, memory, numpy and torch), the date, the
state of the caches, and how busy the cores were with other jobs while it ran: the CPU time of
the whole machine (``/proc/stat``) minus this process's and its waited-for children's, over
the wall time.
"""

from __future__ import annotations

import datetime as dt
import math
import numbers
import os
import platform
import re
import resource
import shlex
import sys
import tempfile
import time
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
PAGE = REPO / "docs" / "benchmarks.md"
#: the page's order of sections (run_all runs them in its own order).
ORDER = (
    "commands",
    "filter",
    "pose",
    "localize",
    "experiments",
    "grid",
    "fine",
    "scale",
    "world",
    "nn",
    "rerun",
    "ray",
    "cpupaths",
)
#: each section's title.
TITLES = {
    "commands": "Run times of common commands",
    "filter": "Similarity kernel and particle filter",
    "pose": "Pose filter over heading bins and the K x tiles database",
    "localize": "One Localizer step",
    "experiments": "Whole experiments",
    "grid": "Grid filter beside the particle filter",
    "fine": "The coarse-to-fine stage",
    "scale": "From a city to a country",
    "world": "The synthetic world",
    "nn": "The Siamese network: embedding and training",
    "rerun": "Rerun logging",
    "ray": "Ray on one machine",
    "cpupaths": "Results across CPU paths",
}
TITLE = "# Benchmarks"
HEADER_START, HEADER_END = "<!-- benchmarks:header -->", "<!-- /benchmarks:header -->"
_SECTION = re.compile(r"<!-- section:(\w+) -->\n.*?<!-- /section:\1 -->\n", re.S)


def _busy_jiffies() -> int | None:
    """The machine's busy CPU time so far, in clock ticks (Linux), or None."""
    try:
        with open("/proc/stat") as f:
            v = [int(x) for x in f.readline().split()[1:]]
    except (OSError, ValueError):
        return None
    return sum(v) - v[3] - (v[4] if len(v) > 4 else 0)  # all but idle and iowait


def _own_cpu_s() -> float:
    a = resource.getrusage(resource.RUSAGE_SELF)
    b = resource.getrusage(resource.RUSAGE_CHILDREN)
    return a.ru_utime + a.ru_stime + b.ru_utime + b.ru_stime


#: (wall, machine busy ticks, own CPU s) when this module was imported: a benchmark's start.
_START = (time.perf_counter(), _busy_jiffies(), _own_cpu_s())


def other_jobs_cores() -> float | None:
    """Cores' worth of CPU that other processes used, on average, since this benchmark
    started (0 on a quiet machine); None where ``/proc/stat`` is missing."""
    busy = _busy_jiffies()
    if busy is None or _START[1] is None:
        return None
    wall = time.perf_counter() - _START[0]
    if wall <= 0:
        return None
    machine_s = (busy - _START[1]) / os.sysconf("SC_CLK_TCK")
    return max(0.0, (machine_s - (_own_cpu_s() - _START[2])) / wall)


def elapsed_s() -> float:
    """Wall seconds since this benchmark started (since this module was imported)."""
    return time.perf_counter() - _START[0]


def took(seconds: float) -> str:
    return f"{seconds:.0f} s" if seconds < 90 else f"{seconds / 60:.1f} min"


def cpu_model() -> str:
    """The CPU's model name and its widest vector unit (AVX-512, AVX2 or neither)."""
    model, flags = platform.processor() or platform.machine(), set()
    try:
        with open("/proc/cpuinfo") as f:
            for line in f:
                if line.startswith("model name"):
                    model = line.split(":", 1)[1].strip()
                elif line.startswith("flags"):
                    flags = set(line.split(":", 1)[1].split())
                    break
    except OSError:
        pass
    units = "AVX-512" if "avx512f" in flags else "AVX2, no AVX-512" if "avx2" in flags else ""
    return f"{model} ({units})" if units else model


def memory_gib() -> float | None:
    try:
        return os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES") / 2**30
    except (ValueError, OSError):
        return None


def machine() -> str:
    """One line: CPU, cores, memory, Python, numpy and torch (when importable)."""
    parts = [cpu_model(), f"{os.cpu_count()} cores"]
    mem = memory_gib()
    if mem:
        parts.append(f"{mem:.0f} GiB")
    parts.append(f"Python {platform.python_version()}")
    for name in ("numpy", "torch"):
        try:
            parts.append(f"{name} {__import__(name).__version__}")
        except ImportError:
            pass
    return ", ".join(parts)


def today() -> str:
    return dt.date.today().isoformat()


def fmt(x: object, digits: int = 3) -> str:
    """A cell: numbers to ``digits`` significant figures (thousands separated), the rest as
    text; None as a dash."""
    if x is None or (isinstance(x, numbers.Real) and math.isnan(x)):
        return "–"
    if isinstance(x, bool) or type(x).__name__ == "bool_" or not isinstance(x, numbers.Real):
        return str(x)
    if isinstance(x, numbers.Integral):
        return f"{int(x):,}"
    x = float(x)
    if x == 0 or abs(x) >= 10 ** (digits - 1):
        return f"{x:,.0f}"
    return f"{x:.{digits}g}" if abs(x) >= 1e-3 else f"{x:.2g}"


@dataclass
class Table:
    """A Markdown table: a header row and rows of cells (numbers are formatted by :func:`fmt`)."""

    headers: Sequence[str]
    rows: Sequence[Sequence[object]]
    caption: str = ""

    def markdown(self) -> str:
        head = "| " + " | ".join(self.headers) + " |"
        rule = "| " + " | ".join("---" for _ in self.headers) + " |"
        body = ["| " + " | ".join(fmt(c).replace("|", "/") for c in r) + " |" for r in self.rows]
        text = "\n".join([head, rule, *body])
        return f"{self.caption}\n\n{text}" if self.caption else text


@dataclass
class Section:
    """One benchmark's part of the page.

    ``key``: its name in run_all (``filter``); ``command``: how to rerun it alone; ``state``:
    the caches' state (cold, warm) and what is timed; ``repeats``: what the medians are over;
    ``quick``: a reduced run (the section says so); ``timed``: False when the section holds no
    measurement of this run (then it says no machine or date).
    """

    key: str
    command: str
    tables: list[Table]
    title: str = ""
    state: str = ""
    repeats: str = ""
    notes: list[str] = field(default_factory=list)
    quick: bool = False
    machine: str = field(default_factory=machine)
    date: str = field(default_factory=today)
    other_cores: float | None = field(default_factory=other_jobs_cores)
    seconds: float = field(default_factory=elapsed_s)
    timed: bool = True

    def measured_line(self) -> str:
        if not self.timed:
            return (
                "Measured by hand, not by this build: the numbers are kept in the benchmark "
                "script and copied here."
            )
        busy = ""
        if self.other_cores is not None:
            busy = (
                f"; other jobs used {self.other_cores:.1f} of the {os.cpu_count()} cores "
                "on average meanwhile"
            )
        return f"Measured on {self.date} on {self.machine}, in {took(self.seconds)}{busy}."

    def markdown(self, alone: bool = False) -> str:
        """The section; ``alone``: published by the benchmark on its own, after the last
        ``make benchmark`` (the section says so)."""
        title = (self.title or TITLES[self.key]) + (" (quick run)" if self.quick else "")
        lines = [f"<!-- section:{self.key} -->", f"## {title} {{ #{self.key} }}", ""]
        lines.append(self.measured_line())
        if alone:
            lines[-1] += " Refreshed on its own, after the page's last `make benchmark`."
        facts = [x for x in (self.state, self.repeats) if x]
        if facts:
            lines += ["", " ".join(facts)]
        if self.quick:
            lines += ["", "A quick run: fewer or smaller cases than the full benchmark."]
        lines += ["", f"To refresh it: `{self.command}`"]
        for t in self.tables:
            lines += ["", t.markdown()]
        if self.notes:
            lines += [""] + [f"- {n}" for n in self.notes]
        lines += ["<!-- /section:" + self.key + " -->", ""]
        return "\n".join(lines[:-1]) + "\n"


def not_run(key: str, command: str, why: str = "not run on this build") -> str:
    """A placeholder section: the command to run, no numbers."""
    return (
        f"<!-- section:{key} -->\n## {TITLES[key]} {{ #{key} }}\n\n{why[0].upper() + why[1:]}. "
        f"Run it with `{command}`.\n<!-- /section:{key} -->\n"
    )


def header(text: str) -> str:
    return f"{HEADER_START}\n{text}\n{HEADER_END}\n"


DEFAULT_HEADER = (
    "Generated by the benchmarks in `benchmarks/`, one section at a time; `make benchmark` "
    "reruns them all. Each section says its machine and date. Times are medians; ratios are "
    "measured side by side in one process."
)


def split_page(text: str) -> tuple[str, dict[str, str]]:
    """A page's header block (or '') and its sections by key, each with its markers."""
    m = re.search(re.escape(HEADER_START) + r".*?" + re.escape(HEADER_END) + r"\n", text, re.S)
    return (m.group(0) if m else ""), {s.group(1): s.group(0) for s in _SECTION.finditer(text)}


def anchored(key: str, text: str) -> str:
    """A section whose heading carries the stable anchor ``#key`` (attr_list), so that links to
    it survive a title that changes ("(quick run)")."""
    lines = text.split("\n")
    for k, line in enumerate(lines):
        if line.startswith("## "):
            if "{ #" not in line:
                lines[k] = f"{line.rstrip()} {{ #{key} }}"
            break
    return "\n".join(lines)


def assemble(head: str, sections: dict[str, str]) -> str:
    """The page: title, header, then the sections in :data:`ORDER` (unknown keys last)."""
    keys = [k for k in ORDER if k in sections] + sorted(set(sections) - set(ORDER))
    body = "\n".join(anchored(k, sections[k]) for k in keys)
    return f"{TITLE}\n\n{head or header(DEFAULT_HEADER)}\n{body}"


def write_atomic(path: Path, text: str) -> None:
    """Write ``text`` to a temporary file beside ``path``, then rename it over ``path``."""
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", dir=path.parent)
    try:
        with os.fdopen(fd, "w") as f:
            f.write(text)
        os.chmod(tmp, 0o644)
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def merge(path: Path, sections: dict[str, str], head: str | None = None) -> None:
    """Replace (or add) ``sections`` in the page at ``path``, keeping its other sections and,
    unless ``head`` is given, its header."""
    old_head, old = split_page(path.read_text()) if path.exists() else ("", {})
    write_atomic(path, assemble(head if head is not None else old_head, {**old, **sections}))


def publish(section: Section, path: Path | None = None) -> Path | None:
    """Put ``section`` where it belongs: run_all's fragments folder when ``WAG_BENCH_FRAGMENTS``
    is set, nowhere when ``WAG_BENCH_REPORT=0``, else into ``path`` (``docs/benchmarks.md``).
    Returns the file written."""
    if os.environ.get("WAG_BENCH_REPORT", "1") == "0":
        return None
    frag = os.environ.get("WAG_BENCH_FRAGMENTS")
    if frag and path is None:
        out = Path(frag) / f"{section.key}.md"
        write_atomic(out, section.markdown())
    else:
        out = path or PAGE
        merge(out, {section.key: section.markdown(alone=True)})
    print(f"wrote the {section.key!r} section of {out}")
    return out


def publish_tables(key: str, tables: Sequence[Table], **fields: object) -> Path | None:
    """:func:`publish` the section ``key`` of ``tables``, to be refreshed by this benchmark's own
    :func:`command_line`; ``fields``: the :class:`Section`'s others (``state``, ``repeats``...)."""
    return publish(Section(key=key, command=command_line(), tables=list(tables), **fields))


def command_line(argv: Sequence[str] | None = None) -> str:
    """How this benchmark was called, as a user reruns it: ``.venv/bin/python
    benchmarks/bench_x.py ARGS``."""
    argv = sys.argv if argv is None else argv
    return shlex.join([".venv/bin/python", f"benchmarks/{Path(argv[0]).name}", *argv[1:]])


def medians(n: int, noun: str) -> str:
    """``"Medians of 3 runs"``, or ``"One run"`` when ``n`` is 1 (``noun`` plural, in -s)."""
    return f"Medians of {n} {noun}" if n != 1 else f"One {noun[:-1]}"


def table(headers: Iterable[str], rows: Iterable[Sequence[object]], caption: str = "") -> Table:
    return Table(list(headers), [list(r) for r in rows], caption)
