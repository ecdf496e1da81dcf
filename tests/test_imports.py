"""Import structure: every wag module imports on its own, and the module graph has no cycle.

A cycle means a module is in the wrong place. Hiding one behind an import inside a function
works until someone imports the modules in another order; these tests fail loudly instead.
"""

from __future__ import annotations

import subprocess
import sys

from importgraph import MODULES, NOT_IMPORTED, ROOT, cycle, import_graph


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
