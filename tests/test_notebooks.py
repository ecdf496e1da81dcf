"""The notebooks run headless in quick mode with a real Jupyter kernel, and are committed without
outputs."""

from __future__ import annotations

from pathlib import Path

import nbformat
import pytest
from nbclient.exceptions import CellExecutionError

from wag.figures.notebooks import (
    INJECTED_TAG,
    NOTEBOOKS,
    execute_notebook,
    inject_parameters,
    notebook_paths,
    output_problems,
    parameters_cell_index,
    repo_root,
    runs_dir,
    work_dir,
)

#: Each notebook must finish in quick mode within this many seconds: under 3 minutes ...
QUICK_LIMIT_S = 180
#: ... and the ones that build a method in view within a minute or two: notebook 00 (WAG) and
#: notebook 06 (the limited field of view: the camera, the pose-aware embedding, the pose filter).
OWN_LIMIT_S = {"00_how_wag_works.ipynb": 60, "06_limited_fov.ipynb": 120}


def _notebook(*cells: tuple[str, str, list[str] | None]) -> nbformat.NotebookNode:
    nb = nbformat.v4.new_notebook()
    for kind, src, tags in cells:
        cell = (
            nbformat.v4.new_code_cell(src) if kind == "code" else nbformat.v4.new_markdown_cell(src)
        )
        if tags:
            cell.metadata["tags"] = tags
        nb.cells.append(cell)
    return nb


def test_every_notebook_is_committed_without_outputs_and_has_one_parameters_cell() -> None:
    paths = notebook_paths()
    assert [p.name for p in paths] == list(NOTEBOOKS)
    on_disk = sorted(p.name for p in (repo_root() / "notebooks").glob("*.ipynb"))
    assert on_disk == sorted(NOTEBOOKS), (
        "a notebook is not listed in wag.figures.notebooks.NOTEBOOKS"
    )
    for path in paths:
        nb = nbformat.read(path, as_version=4)
        nbformat.validate(nb)
        assert output_problems(nb) == [], (
            f"{path.name} has outputs: run `wag figures --clear-notebooks`"
        )
        k = parameters_cell_index(nb)
        assert "QUICK = False" in nb.cells[k].source, (
            f"{path.name}: the parameters cell must default to full mode"
        )
        assert nb.cells[0].cell_type == "markdown", (
            f"{path.name} must open with a markdown cell saying the claim"
        )
        code = "\n".join(c.source for c in nb.cells if c.cell_type == "code")
        assert "ROOT, RUNS = setup(QUICK)" in code and "reports/" not in code, (
            f"{path.name} must find its folders with wag.figures.notebooks.setup(QUICK)"
        )


def test_work_folder_is_the_checkout_or_the_notebooks_own_folder(tmp_path) -> None:
    root = repo_root()
    assert work_dir(root) == root and work_dir(root / "notebooks") == root
    copy = tmp_path / "copy"
    copy.mkdir()
    assert work_dir(copy) == copy.resolve()  # not the installed checkout
    # a project of one's own with a notebooks/ folder is not taken for a wag checkout
    (tmp_path / "pyproject.toml").write_text("[project]\nname = 'mine'\n")
    (tmp_path / "notebooks").mkdir()
    assert work_dir(tmp_path / "notebooks") == (tmp_path / "notebooks").resolve()
    assert runs_dir(False, copy, {}) == copy / "runs"
    assert runs_dir(True, copy, {"WAG_RUNS": " "}) == copy / "reports" / "quick" / "runs"
    assert runs_dir(False, copy, {"WAG_RUNS": "/data/wag-runs"}) == Path("/data/wag-runs")
    assert runs_dir(True, copy, {"WAG_RUNS": "/data/wag-runs"}) == Path("/data/wag-runs/quick")


def test_a_copied_notebook_writes_beside_itself_or_under_wag_runs(tmp_path, monkeypatch) -> None:
    monkeypatch.delenv("WAG_RUNS", raising=False)
    before = sorted(p.name for p in repo_root().iterdir())
    setup_cell = (
        "from wag.figures.notebooks import setup\n"
        "ROOT, RUNS = setup(QUICK)\n"
        "RUNS.mkdir(parents=True, exist_ok=True)\n"
        "(RUNS / 'marker.txt').write_text('ran')\n"
        "import os\n"
        "print(os.getcwd())"
    )
    env_cell = f"os.environ['WAG_RUNS'] = {str(tmp_path / 'elsewhere')!r}\nprint(setup(QUICK)[1])"
    nb = _notebook(
        ("code", "QUICK = False", ["parameters"]),
        ("code", setup_cell, None),
        ("code", env_cell, None),
    )
    copy = tmp_path / "copy"
    copy.mkdir()
    nbformat.write(nb, copy / "03_chicago.ipynb")
    executed, _ = execute_notebook(copy / "03_chicago.ipynb", {"QUICK": True}, timeout_s=60)
    assert executed.cells[2].outputs[0]["text"] == f"{copy.resolve()}\n"
    assert (copy / "reports" / "quick" / "runs" / "marker.txt").read_text() == "ran"
    assert executed.cells[3].outputs[0]["text"] == f"{tmp_path / 'elsewhere' / 'quick'}\n"
    assert sorted(p.name for p in repo_root().iterdir()) == before, "wrote into the checkout"


def test_output_check_flags_outputs_and_execution_counts() -> None:
    nb = _notebook(("code", "1 + 1", None))
    assert output_problems(nb) == []
    nb.cells[0].execution_count = 3
    nb.cells[0].outputs = [
        nbformat.v4.new_output("execute_result", data={"text/plain": "2"}, execution_count=3)
    ]
    assert output_problems(nb) == ["cell 0 has 1 output(s)", "cell 0 has execution_count 3"]


def test_injection_overrides_the_parameters_cell_and_needs_exactly_one() -> None:
    nb = _notebook(
        ("markdown", "# t", None),
        ("code", "QUICK = False", ["parameters"]),
        ("code", "x = QUICK", None),
    )
    out = inject_parameters(nb, {"QUICK": True, "SEEDS": [0, 1]})
    assert [c.source for c in nb.cells] == [
        "# t",
        "QUICK = False",
        "x = QUICK",
    ]  # the input is untouched
    assert out.cells[2].metadata["tags"] == [INJECTED_TAG]
    assert "QUICK = True\n" in out.cells[2].source and "SEEDS = [0, 1]\n" in out.cells[2].source
    with pytest.raises(ValueError, match="exactly one"):
        parameters_cell_index(_notebook(("code", "QUICK = False", None)))


def test_executor_runs_a_real_kernel_and_fails_on_an_error(tmp_path) -> None:
    ok = _notebook(
        ("code", "QUICK = False", ["parameters"]),
        ("code", "assert QUICK is True\nprint('ran')", None),
    )
    nbformat.write(ok, tmp_path / "ok.ipynb")
    executed, _ = execute_notebook(
        tmp_path / "ok.ipynb", {"QUICK": True}, timeout_s=60, output_path=tmp_path / "ok.out.ipynb"
    )
    assert executed.cells[-1].outputs[0]["text"] == "ran\n"
    assert (tmp_path / "ok.out.ipynb").exists()
    bad = _notebook(
        ("code", "QUICK = False", ["parameters"]), ("code", "raise RuntimeError('boom')", None)
    )
    nbformat.write(bad, tmp_path / "bad.ipynb")
    with pytest.raises(CellExecutionError, match="boom"):
        execute_notebook(tmp_path / "bad.ipynb", {"QUICK": True}, timeout_s=60)


@pytest.mark.slow
@pytest.mark.parametrize("name", NOTEBOOKS)
def test_notebook_runs_headless_in_quick_mode(name: str, tmp_path, monkeypatch) -> None:
    monkeypatch.setenv(
        "WAG_RUNS", str(tmp_path / "runs")
    )  # the quick runs stay out of the checkout
    path = repo_root() / "notebooks" / name
    limit = OWN_LIMIT_S.get(name, QUICK_LIMIT_S)
    _, elapsed = execute_notebook(
        path, {"QUICK": True}, timeout_s=limit, output_path=tmp_path / name
    )
    assert elapsed < limit, f"{name} took {elapsed:.0f} s in quick mode; the limit is {limit} s"
