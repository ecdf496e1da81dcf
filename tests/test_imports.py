"""Import structure: every wag module imports on its own, and the module graph has no cycle.

A cycle means a module is in the wrong place. Hiding one behind an import inside a function
works until someone imports the modules in another order; these tests fail loudly instead.
"""

from __future__ import annotations

import ast
import graphlib
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
NOT_IMPORTED = {"wag.__main__"}  # runs the CLI when imported


def _modules() -> dict[str, Path]:
    """Dotted name -> file of every module of the wag package."""
    out = {}
    for path in sorted((ROOT / "wag").rglob("*.py")):
        parts = list(path.relative_to(ROOT).with_suffix("").parts)
        if parts[-1] == "__init__":
            parts.pop()
        out[".".join(parts)] = path
    return out


MODULES = _modules()


def _is_type_checking(node: ast.If) -> bool:
    t = node.test
    return (isinstance(t, ast.Name) and t.id == "TYPE_CHECKING") or (
        isinstance(t, ast.Attribute) and t.attr == "TYPE_CHECKING"
    )


def _targets(node: ast.Import | ast.ImportFrom, module: str, is_pkg: bool) -> set[str]:
    """The wag modules an import statement in ``module`` needs: the imported module and its
    parent packages (but not the packages that enclose ``module``: they are already being
    imported), and for ``from P import x`` the submodule ``P.x`` if there is one, else ``P``
    itself (its attribute ``x`` must exist, even when ``P`` encloses ``module``)."""
    if isinstance(node, ast.Import):
        names, needed = [a.name for a in node.names], set()
    else:
        base = node.module or ""
        if node.level:  # relative import
            pkg = module if is_pkg else module.rpartition(".")[0]
            for _ in range(node.level - 1):
                pkg = pkg.rpartition(".")[0]
            base = f"{pkg}.{base}" if base else pkg
        subs = [f"{base}.{a.name}" for a in node.names if f"{base}.{a.name}" in MODULES]
        names = [base, *subs]
        needed = {base} if len(subs) < len(node.names) and base in MODULES else set()
    out = {m for m in needed if m != module}
    for name in names:
        parts = name.split(".")
        for k in range(1, len(parts) + 1):
            m = ".".join(parts[:k])
            if m in MODULES and m != module and not module.startswith(m + "."):
                out.add(m)
    return out


def _imports(node: ast.AST, in_function: bool = False):
    """Yield ``(import statement, inside a function?)`` under ``node``, leaving out the
    ``if TYPE_CHECKING:`` blocks (they never run)."""
    if isinstance(node, ast.If) and _is_type_checking(node):
        for child in node.orelse:
            yield from _imports(child, in_function)
        return
    if isinstance(node, ast.Import | ast.ImportFrom):
        yield node, in_function
        return
    inner = in_function or isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef)
    for child in ast.iter_child_nodes(node):
        yield from _imports(child, inner)


def _lazy_exports(tree: ast.Module) -> set[str]:
    """The modules a package exports lazily (``_EXPORTS = {name: module}``, wag._lazy): imported
    on first attribute access, so they count like imports inside a function."""
    for node in tree.body:
        if (
            isinstance(node, ast.Assign)
            and any(isinstance(t, ast.Name) and t.id == "_EXPORTS" for t in node.targets)
            and isinstance(node.value, ast.Dict)
        ):
            return {v.value for v in node.value.values if isinstance(v, ast.Constant)}
    return set()


def _import_graph(inside_functions: bool) -> dict[str, set[str]]:
    """Module -> the wag modules it imports at module level, plus those imported inside
    functions (and a package's lazy exports) when ``inside_functions``."""
    graph: dict[str, set[str]] = {}
    for module, path in MODULES.items():
        tree = ast.parse(path.read_text(), filename=str(path))
        is_pkg = path.name == "__init__.py"
        graph[module] = set()
        for node, in_function in _imports(tree):
            if inside_functions or not in_function:
                graph[module] |= _targets(node, module, is_pkg)
        if inside_functions:
            graph[module] |= {m for m in _lazy_exports(tree) if m in MODULES}
    return graph


def _cycle(graph: dict[str, set[str]]) -> list[str] | None:
    try:
        tuple(graphlib.TopologicalSorter(graph).static_order())
    except graphlib.CycleError as exc:
        return list(exc.args[1])
    return None


def test_the_graph_reader_finds_a_planted_cycle() -> None:
    assert _cycle({"a": {"b"}, "b": {"c"}, "c": {"a"}}) is not None
    assert _cycle({"a": {"b"}, "b": {"c"}, "c": set()}) is None
    graph = _import_graph(inside_functions=True)
    assert "wag.world.world" in graph["wag.world"]  # the package imports its module
    assert "wag.world.vocab" in graph["wag.world.blocks"]
    assert "wag.world" in graph["wag.world.digest"]  # from the package itself


def test_module_level_imports_have_no_cycle() -> None:
    cycle = _cycle(_import_graph(inside_functions=False))
    assert cycle is None, f"import cycle: {' -> '.join(cycle)}; move the shared part to a module"


def test_imports_inside_functions_hide_no_cycle() -> None:
    cycle = _cycle(_import_graph(inside_functions=True))
    assert cycle is None, (
        f"an import inside a function closes the cycle {' -> '.join(cycle)}; move the shared "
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
