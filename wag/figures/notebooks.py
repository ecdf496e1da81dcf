"""Run the project's notebooks headless with a real Jupyter kernel, and keep them output-free.

Every notebook under ``notebooks/`` has one code cell tagged ``parameters`` that sets
``QUICK = False`` (full mode: the published figures). :func:`execute_notebook` injects a cell
right after it that overrides the parameters (``QUICK = True`` for the tests), as papermill
does, runs every cell with nbclient on the ``python3`` kernel of this interpreter, and raises
:class:`nbclient.exceptions.CellExecutionError` on the first failing cell.

Notebooks are committed without outputs; :func:`output_problems` lists what breaks that rule.
"""

from __future__ import annotations

import os
import time
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import nbformat

#: Where the notebooks live, relative to the repository root.
NOTEBOOK_DIR = "notebooks"
#: The notebooks, in reading order.
NOTEBOOKS = (
    "00_how_wag_works.ipynb",
    "01_loss_ablation.ipynb",
    "02_measurement_model.ipynb",
    "03_chicago.ipynb",
    "04_singapore.ipynb",
    "05_compute_and_storage.ipynb",
    "06_limited_fov.ipynb",
)
PARAMETERS_TAG = "parameters"
INJECTED_TAG = "injected-parameters"


def repo_root() -> Path:
    """The repository root (the folder holding ``notebooks/``), from this file's location."""
    return Path(__file__).resolve().parents[2]


#: Environment variable naming the folder where the notebooks keep their runs.
RUNS_ENV = "WAG_RUNS"
#: Runs folders relative to the work folder when :data:`RUNS_ENV` is unset: full, quick mode.
RUNS_DIR, QUICK_RUNS_DIR = Path("runs"), Path("reports/quick/runs")


def is_checkout(folder: str | Path) -> bool:
    """Whether ``folder`` is the root of a wag checkout (``pyproject.toml``, ``wag/`` and
    ``notebooks/`` side by side)."""
    folder = Path(folder)
    return (
        (folder / "pyproject.toml").is_file()
        and (folder / "wag" / "__init__.py").is_file()
        and (folder / NOTEBOOK_DIR).is_dir()
    )


def work_dir(cwd: str | Path | None = None) -> Path:
    """The folder a notebook works in, from the kernel's folder ``cwd`` (default: the current
    one; Jupyter starts a kernel in the notebook's folder).

    A checkout's root, or its ``notebooks/`` folder, gives the checkout's root (where ``runs/``,
    ``reports/`` and ``data/`` live). Any other folder is its own work folder: a notebook copied
    elsewhere writes beside itself, never into the installed checkout.
    """
    cwd = Path.cwd() if cwd is None else Path(cwd)
    cwd = cwd.resolve()
    if is_checkout(cwd):
        return cwd
    if cwd.name == NOTEBOOK_DIR and is_checkout(cwd.parent):
        return cwd.parent
    return cwd


def runs_dir(quick: bool, root: str | Path, environ: Mapping[str, str] | None = None) -> Path:
    """Where a notebook reads and writes its runs: ``$WAG_RUNS`` if set (quick mode: its
    ``quick/`` subfolder, so tiny runs never replace full ones), else ``root/runs`` (full mode)
    or ``root/reports/quick/runs`` (quick mode)."""
    environ = os.environ if environ is None else environ
    value = environ.get(RUNS_ENV, "").strip()
    if value:
        base = Path(value).expanduser()
        return base / "quick" if quick else base
    return Path(root) / (QUICK_RUNS_DIR if quick else RUNS_DIR)


def setup(quick: bool = False) -> tuple[Path, Path]:
    """Notebook preamble: ``(work folder, runs folder)``; the work folder becomes the working
    directory (see :func:`work_dir` and :func:`runs_dir`).

    The project's relative paths (``data/`` as ``$WAG_DATA``'s default, ``runs/``, ``reports/``)
    are then relative to the checkout's root for the project's own notebooks, and to the
    notebook's folder for a copy elsewhere.
    """
    _inline_figures()
    root = work_dir()
    os.chdir(root)
    return root, runs_dir(quick, root)


def _inline_figures() -> None:
    """In IPython, show the :class:`matplotlib.figure.Figure` a cell returns as an inline PNG
    (the ``fig_*`` functions build figures without pyplot, which Jupyter does not display by
    itself)."""
    try:
        from IPython import get_ipython
    except ImportError:
        return
    ip = get_ipython()
    if ip is not None and hasattr(ip, "run_line_magic"):
        ip.run_line_magic("matplotlib", "inline")


def notebook_paths(root: str | Path | None = None) -> list[Path]:
    """Paths of the project's notebooks in reading order; raises if one is missing."""
    folder = Path(root or repo_root()) / NOTEBOOK_DIR
    paths = [folder / name for name in NOTEBOOKS]
    missing = [str(p) for p in paths if not p.exists()]
    if missing:
        raise FileNotFoundError(
            f"notebooks missing: {missing}; they are part of the repository (git checkout them)"
        )
    return paths


def parameters_cell_index(nb: nbformat.NotebookNode) -> int:
    """Index of the code cell tagged ``parameters``; raises ``ValueError`` if there is not exactly
    one."""
    hits = [
        k
        for k, c in enumerate(nb.cells)
        if c.cell_type == "code" and PARAMETERS_TAG in c.get("metadata", {}).get("tags", [])
    ]
    if len(hits) != 1:
        raise ValueError(
            f"a notebook needs exactly one code cell tagged {PARAMETERS_TAG!r}; found {len(hits)}"
        )
    return hits[0]


def inject_parameters(
    nb: nbformat.NotebookNode, parameters: Mapping[str, Any]
) -> nbformat.NotebookNode:
    """Return a copy of ``nb`` with a cell ``NAME = repr(value)`` per parameter after the
    parameters cell."""
    nb = nbformat.from_dict(nb)  # deep copy
    k = parameters_cell_index(nb)
    source = "# Parameters injected by wag.figures.notebooks\n" + "".join(
        f"{name} = {value!r}\n" for name, value in parameters.items()
    )
    cell = nbformat.v4.new_code_cell(source, metadata={"tags": [INJECTED_TAG]})
    cell["id"] = INJECTED_TAG
    nb.cells.insert(k + 1, cell)
    return nb


def execute_notebook(
    path: str | Path,
    parameters: Mapping[str, Any] | None = None,
    timeout_s: int = 600,
    cwd: str | Path | None = None,
    output_path: str | Path | None = None,
    kernel_name: str = "python3",
) -> tuple[nbformat.NotebookNode, float]:
    """Execute a notebook headless; return ``(executed notebook, wall seconds)``.

    Args:
        path: the ``.ipynb`` file.
        parameters: values that override the parameters cell, e.g. ``{"QUICK": True}``.
        timeout_s: limit per cell (s).
        cwd: working directory of the kernel (default: the notebook's folder, as in Jupyter).
        output_path: where to write the executed notebook (with outputs), or ``None``.
        kernel_name: Jupyter kernel; ``python3`` is ipykernel on this interpreter.

    Raises:
        nbclient.exceptions.CellExecutionError: a cell raised; the message holds the traceback.
    """
    from nbclient import NotebookClient  # imported here: only the notebook tools need Jupyter

    path = Path(path)
    nb = nbformat.read(path, as_version=4)
    if parameters:
        nb = inject_parameters(nb, parameters)
    client = NotebookClient(
        nb,
        timeout=timeout_s,
        kernel_name=kernel_name,
        allow_errors=False,
        resources={"metadata": {"path": str(Path(cwd or path.parent))}},
    )
    t0 = time.perf_counter()
    client.execute()
    elapsed = time.perf_counter() - t0
    if output_path is not None:
        from wag.io import write_text

        write_text(output_path, nbformat.writes(nb))
    return nb, elapsed


def output_problems(nb: nbformat.NotebookNode) -> list[str]:
    """What keeps ``nb`` from being committed: cells with outputs or execution counts (empty list
    if clean)."""
    problems = []
    for k, cell in enumerate(nb.cells):
        if cell.cell_type != "code":
            continue
        if cell.get("outputs"):
            problems.append(f"cell {k} has {len(cell.outputs)} output(s)")
        if cell.get("execution_count") is not None:
            problems.append(f"cell {k} has execution_count {cell.execution_count}")
    return problems


def clear_outputs(path: str | Path) -> bool:
    """Strip outputs and execution counts from a notebook file in place; return whether it
    changed."""
    from wag.io import write_text

    path = Path(path)
    nb = nbformat.read(path, as_version=4)
    if not output_problems(nb):
        return False
    for cell in nb.cells:
        if cell.cell_type == "code":
            cell.outputs = []
            cell.execution_count = None
    write_text(path, nbformat.writes(nb))
    return True
