"""Import structure: every wag module imports on its own, the module graph has no cycle, and no
test module imports another.

A cycle means a module is in the wrong place. Hiding one behind an import inside a function
works until someone imports the modules in another order; these tests fail loudly instead. The
same holds for the tests: what several test modules share lives in ``conftest.py`` (fixtures) or
in a module that is not a test (``fakes``, ``synthetic_runs``, ``nn_toys``, ``rerun_runs``).
"""

from __future__ import annotations

import ast
import re
import subprocess
import sys
from pathlib import Path

from importgraph import MODULES, NOT_IMPORTED, ROOT, cycle, import_graph

TESTS = Path(__file__).parent
#: An import statement in a script held in a string (a subprocess's ``python -c`` code).
IN_SCRIPT = re.compile(r"(?:^|;)[ \t]*(?:from|import)[ \t]+(test_\w+)", re.MULTILINE)


def test_the_graph_reader_finds_a_planted_cycle() -> None:
    assert cycle({"a": {"b"}, "b": {"c"}, "c": {"a"}}) is not None
    assert cycle({"a": {"b"}, "b": {"c"}, "c": set()}) is None
    graph = import_graph(inside_functions=True)
    assert "wag.world.world" in graph["wag.world"]  # the package imports its module
    assert "wag.world.vocab" in graph["wag.world.blocks"]
    assert "wag.world" in graph["wag.world.digest"]  # from the package itself


def test_module_level_imports_have_nocycle() -> None:
    found = cycle(import_graph(inside_functions=False))
    assert found is None, f"import cycle: {' -> '.join(found)}; move the shared part to a module"


def test_imports_inside_functions_hide_nocycle() -> None:
    found = cycle(import_graph(inside_functions=True))
    assert found is None, (
        f"an import inside a function closes the cycle {' -> '.join(found)}; move the shared "
        "part to a module both can import at the top"
    )


def test_every_module_imports_on_its_own() -> None:
    """Each module imported first, with every wag module forgotten before it (third-party
    modules stay loaded: they cannot make a wag cycle), in one fresh interpreter."""
    names = sorted(set(MODULES) - NOT_IMPORTED)
    script = (
        "import importlib, sys, traceback\n"
        "failed = []\n"
        f"for name in {names!r}:\n"
        "    for m in [m for m in sys.modules if m == 'wag' or m.startswith('wag.')]:\n"
        "        del sys.modules[m]\n"
        "    try:\n"
        "        importlib.import_module(name)\n"
        "    except Exception:\n"
        "        failed.append(name + ': ' + traceback.format_exc(limit=-3))\n"
        "print('\\n'.join(failed))\n"
        "sys.exit(1 if failed else 0)\n"
    )
    res = subprocess.run(
        [sys.executable, "-c", script], cwd=ROOT, capture_output=True, text=True, timeout=600
    )
    assert res.returncode == 0, f"modules that fail to import first:\n{res.stdout}{res.stderr}"


def imported_test_modules(source: str) -> set[str]:
    """The ``test_*`` modules ``source`` imports: in its code, at any depth, or in a script held
    in one of its string constants."""
    found: set[str] = set()
    for node in ast.walk(ast.parse(source)):
        if isinstance(node, ast.Import):
            names = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            names = [node.module]
        elif isinstance(node, ast.Constant) and isinstance(node.value, str):
            names = IN_SCRIPT.findall(node.value)
        else:
            continue
        found.update(n for n in names if n.split(".")[0].startswith("test_"))
    return found


def test_the_scan_finds_planted_imports_of_test_modules() -> None:
    planted = (  # spelt with T_ so that this file's own strings import nothing
        "import os\n"
        "from T_top import run\n"
        "import T_pkg.sub\n"
        "def f():\n"
        "    from T_inner import x\n"
        "SCRIPT = 'import sys\\nsys.path.insert(0, p); from T_script import y'\n"
        "from synthetic_runs import conf_for\n"
        "from .T_relative import z\n"
        "text = 'no test_words import here'\n"
    ).replace("T_", "test_")
    assert imported_test_modules(planted) == {
        "test_top",
        "test_pkg.sub",
        "test_inner",
        "test_script",
    }


def test_no_test_module_imports_another() -> None:
    """Neither in its code nor in the scripts it runs in subprocesses: shared fixtures go in
    ``conftest.py``, shared helpers and constants in a module whose name is not ``test_*``."""
    found = {
        p.name: sorted(names)
        for p in sorted(TESTS.glob("*.py"))
        if (names := imported_test_modules(p.read_text(encoding="utf-8")))
    }
    assert found == {}, f"test modules imported by other modules of tests/: {found}"
