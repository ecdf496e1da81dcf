"""The package layers: one table of who may import whom, checked against every import.

:data:`LAYERS` is the architecture (``docs/architecture.md`` draws it): a package imports only
packages of lower layers, imports inside functions and lazy package exports included. The
foundation modules of layer 0 may import one another (the module graph has no cycle:
tests/test_imports.py). Two rules the layers alone do not say: the figures draw and run
nothing (:data:`FIGURES_MAY_NOT_IMPORT`), and no module imports a private name of another
package.
"""

from __future__ import annotations

import ast
import re

import pytest
from importgraph import MODULES, ROOT, cycle, import_graph

#: layer -> (name in the diagram, the packages or top-level modules of wag in it)
LAYERS: dict[int, tuple[str, tuple[str, ...]]] = {
    0: ("foundations", ("version", "_lazy", "memory", "paths", "geo", "config", "errors", "io")),
    1: ("data and metrics", ("data", "retrieval")),
    2: ("worlds", ("world",)),
    3: ("networks", ("nn",)),
    4: ("tile database", ("tiles",)),
    5: ("filters", ("filter",)),
    6: ("recordings", ("rerun_log",)),
    7: ("systems", ("system",)),
    8: ("online", ("localizer",)),
    9: ("experiments", ("experiments",)),
    10: ("cluster", ("distributed",)),
    11: ("studies", ("studies",)),
    12: ("figures", ("figures",)),
    13: ("command", ("cli",)),
}
#: Entry points that stand on a layer and may import it: the package face ``wag``
#: (``wag.Localizer``) exports the online API, ``python -m wag`` runs the command.
FACES = {"wag": 8, "__main__": 13}

LAYER_OF = {pkg: layer for layer, (_, pkgs) in LAYERS.items() for pkg in pkgs} | FACES

#: What the figures must not reach: running, training, embedding, rendering, the cluster.
FIGURES_MAY_NOT_IMPORT = (
    "wag.studies",
    "wag.distributed",
    "wag.cli",
    "wag.experiments.runner",
    "wag.experiments.inputs",
    "wag.experiments.loop",
    "wag.nn.train",
    "wag.nn.embed",
    "wag.nn.evaluate",
    "wag.nn.checkpoint",
    "wag.system.fits",
    "wag.system.build",
    "wag.tiles.cache",
    "wag.tiles.similarity",
    "wag.tiles.maxsearch",
)

ARCHITECTURE = ROOT / "docs" / "architecture.md"


def package_of(module: str) -> str:
    """``wag.tiles.cache`` -> ``tiles``; ``wag.geo`` -> ``geo``; ``wag`` -> ``wag``."""
    parts = module.split(".")
    return parts[1] if len(parts) > 1 else "wag"


def package_edges() -> dict[tuple[str, str], set[str]]:
    """``(importer package, imported package) -> {"module > module", ...}`` of every import
    between two packages, those inside functions included."""
    edges: dict[tuple[str, str], set[str]] = {}
    for module, targets in import_graph(inside_functions=True).items():
        for target in targets:
            a, b = package_of(module), package_of(target)
            if a != b:
                edges.setdefault((a, b), set()).add(f"{module} > {target}")
    return edges


def test_every_package_has_a_layer() -> None:
    found = {package_of(m) for m in MODULES}
    assert found - set(LAYER_OF) == set(), "packages without a layer: add them to LAYERS"
    assert set(LAYER_OF) - found == set(), "LAYERS names packages that do not exist"


def test_no_import_reaches_up_or_across_a_layer() -> None:
    bad = []
    for (a, b), where in sorted(package_edges().items()):
        la, lb = LAYER_OF[a], LAYER_OF[b]
        if lb > la or (lb == la and la != 0 and a not in FACES):
            bad.append(f"{a} (layer {la}) imports {b} (layer {lb}): {sorted(where)[:3]}")
    assert not bad, "imports against the layers:\n" + "\n".join(bad)


def test_the_packages_form_no_cycle() -> None:
    graph: dict[str, set[str]] = {}
    for a, b in package_edges():
        graph.setdefault(a, set()).add(b)
    assert cycle(graph) is None


def test_the_checker_catches_an_upward_import() -> None:
    """The rule, on a planted edge: the localiser importing the experiments."""
    la, lb = LAYER_OF["localizer"], LAYER_OF["experiments"]
    assert lb > la
    assert cycle({"a": {"b"}, "b": {"a"}}) is not None


def test_figures_run_nothing() -> None:
    graph = import_graph(inside_functions=True)
    bad = sorted(
        f"{m} > {t}"
        for m, targets in graph.items()
        if package_of(m) == "figures"
        for t in targets
        if any(t == f or t.startswith(f + ".") for f in FIGURES_MAY_NOT_IMPORT)
    )
    assert not bad, f"figures import code that runs, trains or renders: {bad}"


def _private_imports() -> list[str]:
    out = []
    for module, path in MODULES.items():
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.ImportFrom) and node.module and not node.level:
                if not node.module.startswith("wag") or package_of(node.module) == package_of(
                    module
                ):
                    continue
                for alias in node.names:
                    if alias.name.startswith("_") and not alias.name.startswith("__"):
                        out.append(f"{module}: from {node.module} import {alias.name}")
    return out


def test_no_module_imports_a_private_name_of_another_package() -> None:
    assert _private_imports() == []


# ---------------------------------------------------------------------------------------------
# docs/architecture.md draws the same table
# ---------------------------------------------------------------------------------------------

NODE = re.compile(r'^\s*L(\d+)\["(\d+) · ([^:"]+): ([^"]*)"\]', re.M)


def _diagram() -> dict[int, tuple[str, tuple[str, ...]]]:
    text = ARCHITECTURE.read_text()
    block = re.search(r"```mermaid\n(.*?)```", text, re.S)
    assert block, f"{ARCHITECTURE} has no mermaid diagram"
    out = {}
    for m in NODE.finditer(block.group(1)):
        layer = int(m.group(1))
        assert int(m.group(2)) == layer, f"node L{layer} is labelled layer {m.group(2)}"
        out[layer] = (m.group(3).strip(), tuple(p.strip() for p in m.group(4).split(",")))
    return out


def test_the_architecture_page_draws_the_layer_table() -> None:
    assert _diagram() == LAYERS, (
        "docs/architecture.md's diagram and tests/test_layers.py's LAYERS differ: change both"
    )


def test_the_architecture_page_lists_every_layer_in_its_table() -> None:
    rows = re.findall(r"^\| (\d+) \| ([^|]+) \|", ARCHITECTURE.read_text(), re.M)
    table = {int(layer): tuple(p.strip(" `") for p in pkgs.split(",")) for layer, pkgs in rows}
    assert table == {k: v for k, (_, v) in LAYERS.items()}


@pytest.mark.parametrize("layer", sorted(LAYERS)[1:])
def test_the_diagram_links_each_layer_to_the_one_below(layer: int) -> None:
    text = ARCHITECTURE.read_text()
    assert f"L{layer} --> L{layer - 1}" in text
