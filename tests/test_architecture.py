"""The import graph of the package: layers only import downward, siblings not each other, and no
module reaches itself through any chain of imports. Every import counts: at the top of a module,
inside a function, under ``TYPE_CHECKING``."""

import ast
import pathlib

import networkx as nx

import sandshape

ROOT = pathlib.Path(sandshape.__file__).parent

# sim <- goals <- env (protocols, config, the cell's camera geometry) <- perception, robot (the
# kinds that implement them) <- episodes <- planners <- policy (a trained policy, no torch; it
# lifts out with MPC's reserve) <- rl (training) <- evaluate (its Ray backend too) <- reproduce
# <- commands, cli
LAYERS = {
    "errors": 0,
    "atomic": 0,
    "npyfile": 0,
    "__main__": 6,
    "registry": 0,
    "options": 0,
    "text": 0,
    "provenance": 0,
    "gym_registration": 0,
    "__init__": 0,
    "sim": 1,
    "viz": 1.5,
    "animation": 1.5,
    "goals": 2,
    "env": 3,
    "perception": 3.2,
    "robot": 3.2,
    "episodes": 3.5,
    "planners": 4,
    "policy": 4.2,
    "rl": 4.5,
    "evaluate": 5,
    "reproduce": 5.5,
    "commands": 6,
    "cli": 6,
    "docs_tables": 6,
}

#: Packages of one layer that must not import each other (what they share sits below them).
SIBLINGS = [("perception", "robot")]


def _module_name(path: pathlib.Path) -> str:
    parts = path.relative_to(ROOT.parent).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


MODULES = {_module_name(path): path for path in ROOT.rglob("*.py")}


def _imports(path: pathlib.Path) -> set[str]:
    """Every sandshape module ``path`` imports, anywhere in it; ``from package import name``
    counts as importing ``package.name`` when that is a module."""
    found = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            found.add(node.module)
            found.update(f"{node.module}.{alias.name}" for alias in node.names)
        elif isinstance(node, ast.Import):
            found.update(alias.name for alias in node.names)
    return {name for name in found if name in MODULES}


def _layer(module: str) -> float:
    """The layer of the longest entry of ``LAYERS`` that prefixes ``module``."""
    parts = module.split(".")[1:]
    for n in range(len(parts), 0, -1):
        key = ".".join(parts[:n])
        if key in LAYERS:
            return LAYERS[key]
    if parts:
        raise KeyError(parts[0])
    return 0


def _graph() -> nx.DiGraph:
    """Module -> module it imports. A module importing a package it belongs to
    (``from sandshape.env import rewards`` in env/core.py) is how packages work, not an edge."""
    graph = nx.DiGraph()
    for name, path in MODULES.items():
        graph.add_node(name)
        for other in _imports(path):
            if other != name and not name.startswith(other + "."):
                graph.add_edge(name, other)
    return graph


def test_the_graph_sees_imports_inside_functions_and_under_type_checking():
    graph = _graph()
    assert graph.has_edge("sandshape.policy.strategy", "sandshape.planners.mpc.strategy")
    assert graph.has_edge("sandshape.env.embodiment", "sandshape.env.config")  # TYPE_CHECKING
    assert graph.has_edge("sandshape.commands.train", "sandshape.rl.dagger")  # in a function


def test_layers_only_import_downward():
    wrong = [f"{me} imports {other}" for me, other in _graph().edges if _layer(other) > _layer(me)]
    assert wrong == []


def test_siblings_do_not_import_each_other():
    wrong = []
    for a, b in SIBLINGS:
        for me, other in _graph().edges:
            pair = {(me.split(".") + [""])[1], (other.split(".") + [""])[1]}
            if pair == {a, b}:
                wrong.append(f"{me} imports {other}")
    assert wrong == []


def test_no_import_circles_anywhere():
    """Not inside a package, not across packages, lazy imports included: a lazy import is
    still a circle."""
    circles = [sorted(c) for c in nx.strongly_connected_components(_graph()) if len(c) > 1]
    assert circles == []
    assert "__getattr__" not in (ROOT / "goals" / "__init__.py").read_text()
