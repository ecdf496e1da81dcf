"""The import graph of the wag package, read from the source (a support module of the tests, not
a test module): every module's imports, those inside functions and a package's lazy exports
included when asked, so that a cycle or a layer broken by an import hidden in a function is
found as surely as one at the top of a module."""

from __future__ import annotations

import ast
import graphlib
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


def import_graph(inside_functions: bool) -> dict[str, set[str]]:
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


def cycle(graph: dict[str, set[str]]) -> list[str] | None:
    try:
        tuple(graphlib.TopologicalSorter(graph).static_order())
    except graphlib.CycleError as exc:
        return list(exc.args[1])
    return None
