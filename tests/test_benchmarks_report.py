"""The benchmarks' report (``benchmarks/report.py``, ``benchmarks/run_all.py``): a benchmark run
alone replaces its own section of docs/benchmarks.md and keeps the others; run_all assembles
the page from its fragments, keeps what did not run, and writes placeholders, never numbers,
for what never ran."""

from __future__ import annotations

import importlib
from pathlib import Path

import pytest

BENCH = Path(__file__).resolve().parents[1] / "benchmarks"


@pytest.fixture
def bench(monkeypatch: pytest.MonkeyPatch):
    """``(report, run_all)`` imported from benchmarks/, no fragments folder set."""
    monkeypatch.syspath_prepend(str(BENCH))
    monkeypatch.delenv("WAG_BENCH_FRAGMENTS", raising=False)
    monkeypatch.delenv("WAG_BENCH_REPORT", raising=False)
    return importlib.import_module("report"), importlib.import_module("run_all")


def section(report, key: str, value: float, **kw):
    return report.Section(
        key=key,
        command=f".venv/bin/python benchmarks/bench_{key}.py",
        tables=[report.table(["measure", "ms"], [["step", value]])],
        machine="a test CPU, 2 cores",
        date="2027-01-02",
        other_cores=0.5,
        seconds=42.0,
        **kw,
    )


def test_cells_are_formatted_to_three_figures_with_dashes_for_missing(bench) -> None:
    report, _ = bench
    cells = [65536, 1234.5, 12.345, 0.5, 0.00042, None, float("nan"), "int8", True]
    assert [report.fmt(x) for x in cells] == [
        "65,536", "1,234", "12.3", "0.5", "0.00042", "–", "–", "int8", "True",
    ]  # fmt: skip
    t = report.table(["a", "b"], [["x|y", 1.5]], "Caption:")
    assert t.markdown() == "Caption:\n\n| a | b |\n| --- | --- |\n| x/y | 1.5 |"


def test_a_section_says_its_machine_date_time_and_the_other_jobs(bench) -> None:
    report, _ = bench
    text = section(report, "filter", 3.25, quick=True).markdown()
    assert text.startswith("<!-- section:filter -->\n## Similarity kernel and particle filter")
    assert "## Similarity kernel and particle filter (quick run) { #filter }\n" in text
    assert "Measured on 2027-01-02 on a test CPU, 2 cores, in 42 s; other jobs used 0.5" in text
    assert "| step | 3.25 |" in text
    assert text.endswith("<!-- /section:filter -->\n")


def test_a_bench_run_alone_replaces_its_section_and_keeps_the_others(bench, tmp_path) -> None:
    report, _ = bench
    page = tmp_path / "benchmarks.md"
    report.publish(section(report, "world", 1.0), page)
    report.publish(section(report, "filter", 2.0), page)
    first = page.read_text()
    report.publish(section(report, "filter", 7.5), page)
    text = page.read_text()
    assert text.startswith("# Benchmarks\n\n<!-- benchmarks:header -->")
    assert "| step | 7.5 |" in text and "| step | 2 |" not in text
    assert "| step | 1 |" in text  # world kept
    assert text.count("Refreshed on its own, after the page's last `make benchmark`.") == 2
    assert text.index("section:filter") < text.index("section:world")  # the page's order
    assert first.split("<!-- section:")[0] == text.split("<!-- section:")[0]  # header kept
    assert sorted(p.name for p in tmp_path.iterdir()) == ["benchmarks.md"]  # no temp file left


def test_headings_keep_a_stable_anchor(bench) -> None:
    report, _ = bench
    old = "<!-- section:nn -->\n## The network (quick run)\n\n## later\n<!-- /section:nn -->\n"
    once = report.anchored("nn", old)
    assert once.splitlines()[1] == "## The network (quick run) { #nn }"
    assert "## later\n" in once and report.anchored("nn", once) == once


def test_fragments_folder_and_report_off(bench, tmp_path, monkeypatch) -> None:
    report, _ = bench
    monkeypatch.setenv("WAG_BENCH_FRAGMENTS", str(tmp_path))
    out = report.publish(section(report, "nn", 4.0))
    assert out == tmp_path / "nn.md" and "| step | 4 |" in out.read_text()
    monkeypatch.setenv("WAG_BENCH_REPORT", "0")
    assert report.publish(section(report, "ray", 5.0)) is None
    assert not (tmp_path / "ray.md").exists()


def test_run_all_assembles_fragments_keeps_old_sections_and_marks_the_rest(bench, tmp_path) -> None:
    report, run_all = bench
    page = tmp_path / "benchmarks.md"
    report.publish(section(report, "grid", 9.0), page)  # an earlier build's section
    frag = tmp_path / "frag"
    frag.mkdir()
    (frag / "filter.md").write_text(section(report, "filter", 3.0).markdown())
    missing = run_all.assemble(page, frag, ["filter", "nn"], "HEAD LINE")
    text = page.read_text()
    assert missing == ["nn"]
    assert text.count("HEAD LINE") == 1
    assert "| step | 3 |" in text and "| step | 9 |" in text
    _, sections = report.split_page(text)
    assert set(sections) == set(run_all.BENCHMARKS)  # no fragment, no section for cpupaths
    assert (
        "Not run on this build. Run it with `.venv/bin/python benchmarks/bench_nn.py --full`"
        in (sections["nn"])
    )
    assert not any(c.isdigit() for c in sections["ray"].split("Run it with")[0])


def test_every_benchmark_has_a_title_quick_form_and_script(bench) -> None:
    report, run_all = bench
    assert set(run_all.BENCHMARKS) == set(run_all.QUICK) == set(report.ORDER) - {"cpupaths"}
    assert set(report.TITLES) == set(report.ORDER)
    for args in (*run_all.BENCHMARKS.values(), *run_all.QUICK.values()):
        assert (BENCH / args[0]).is_file()
