"""The package's layers (docs/architecture.md, "Layers"): no import runs upward.

core < numerics < methods < studies < cli. Every module's imports are read with ``ast``
(at module level and inside functions, ``TYPE_CHECKING`` blocks included) and resolved to
the module they load; a name taken from the package itself (``from flexspine import Robot``)
counts as an import of the module that defines it. The methods are peers: one imports
another only through lower layers, with the one edge listed in ``PEER_EDGES``.
"""

from __future__ import annotations

import ast
import pathlib
from typing import Dict, List, Optional, Tuple

import pytest

ROOT = pathlib.Path(__file__).resolve().parents[1] / "python" / "flexspine"

LAYERS = ("core", "numerics", "methods", "studies", "cli")
RANK = {name: k for k, name in enumerate(LAYERS)}

#: Top-level modules and packages of flexspine, by layer; private helpers (``_*``) are core
#: unless listed.
PLACES = {
    "robot": "core", "constraints": "core", "trajectory": "core", "robot_file": "core", "export": "core",
    "models": "core", "limits": "core", "limits_sim": "core", "feasibility": "core", "sensitivities": "core",
    "stance": "core", "ground": "core", "gait": "core", "_core": "core",
    "numerics": "numerics",
    "paper": "methods", "takeoff": "methods", "stride": "methods", "optimize": "methods",
    "studies": "studies", "sweep": "studies", "plots": "studies", "animation": "studies",
    "_figure_worker": "studies",          # the figure pool of plots.py
    "cli": "cli", "__main__": "cli",
}
METHODS = ("paper", "takeoff", "stride", "optimize")
#: Imports between methods that are allowed, with the reason (docs/architecture.md):
#: the stride's stance phases are driven by the consistent take-off's planned ground force;
#: the optimisation's problems are the consistent take-off's plan and the stride map.
PEER_EDGES = {("stride", "takeoff"), ("optimize", "takeoff"), ("optimize", "stride")}


def _module_name(path: pathlib.Path) -> str:
    parts = ("flexspine",) + path.relative_to(ROOT).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def _is_module(name: str) -> bool:
    rel = pathlib.Path(*name.split(".")[1:])
    # the compiled extension is known by its stub (_core.pyi): an installed (not editable)
    # build keeps its .so in site-packages, not beside the sources
    return (ROOT / rel).with_suffix(".py").exists() or (ROOT / rel / "__init__.py").exists() \
        or (ROOT / rel).with_suffix(".pyi").exists() if name != "flexspine" else True


def _imports(source: str, module: str, is_package: bool = False) -> List[Tuple[int, str, Optional[str]]]:
    """(line, module, name or None) of every flexspine import in ``source`` (the text of
    ``module``), made absolute."""
    package = module if is_package else module.rsplit(".", 1)[0]
    out = []
    for node in ast.walk(ast.parse(source)):
        if isinstance(node, ast.Import):
            out += [(node.lineno, a.name, None) for a in node.names if a.name.split(".")[0] == "flexspine"]
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")[: len(package.split(".")) - node.level + 1]
                target = ".".join(base + ([node.module] if node.module else []))
            else:
                target = node.module or ""
            if target.split(".")[0] == "flexspine":
                out += [(node.lineno, target, a.name) for a in node.names]
    return out


def _file_imports(path: pathlib.Path) -> List[Tuple[int, str, Optional[str]]]:
    return _imports(path.read_text(), _module_name(path), path.name == "__init__.py")


def _facade() -> Dict[str, str]:
    """Name -> defining module of what ``flexspine/__init__.py`` imports."""
    names = {}
    for _, target, name in _file_imports(ROOT / "__init__.py"):
        if name is not None:
            names[name] = f"{target}.{name}" if _is_module(f"{target}.{name}") else target
    return names


def resolve(target: str, name: Optional[str], facade: Dict[str, str]) -> str:
    """The module an import loads: ``target.name`` if that is a module, a package name through
    the facade, else ``target``."""
    if name is not None and _is_module(f"{target}.{name}"):
        return f"{target}.{name}"
    if target == "flexspine" and name is not None:
        if name not in facade:
            raise AssertionError(f"flexspine.{name} is neither a submodule nor imported by flexspine/__init__.py")
        return facade[name]
    return target


def place(module: str) -> Tuple[str, str]:
    """(layer, top-level part) of a flexspine module."""
    parts = module.split(".")
    if len(parts) == 1:
        return "facade", ""
    top = parts[1]
    if top in PLACES:
        return PLACES[top], top
    if top.startswith("_"):
        return "core", top
    raise AssertionError(f"{module} is in no layer: add it to PLACES (and docs/architecture.md)")


def violations(module: str, imports, facade: Dict[str, str]) -> List[str]:
    """What is wrong with the imports of ``module`` (each a line of text; empty if nothing)."""
    src_layer, src_top = place(module)
    if src_layer == "facade":
        return []                         # the flat public API re-exports every layer
    bad = []
    for line, target, name in imports:
        dst = resolve(target, name, facade)
        dst_layer, dst_top = place(dst)
        where = f"{module}:{line} imports {dst}"
        if dst_layer == "facade":
            bad.append(f"{where}: import the defining module, not the package")
        elif RANK[dst_layer] > RANK[src_layer]:
            bad.append(f"{where}: {dst_layer} above {src_layer}")
        elif (src_layer == dst_layer == "methods" and src_top != dst_top
              and (src_top, dst_top) not in PEER_EDGES):
            bad.append(f"{where}: methods are peers")
    return bad


def _files():
    return sorted(p for p in ROOT.rglob("*.py"))


def test_every_module_has_a_layer():
    for path in _files():
        place(_module_name(path))


def test_no_import_runs_upward():
    facade = _facade()
    bad = [v for path in _files() for v in violations(_module_name(path), _file_imports(path), facade)]
    assert not bad, "\n".join(bad)


def test_the_peer_edge_is_used():
    """The allowed edge between methods exists (else it should leave PEER_EDGES and the docs)."""
    facade = _facade()
    edges = {(place(_module_name(p))[1], place(resolve(t, n, facade))[1])
             for p in _files() if place(_module_name(p))[0] == "methods" for _, t, n in _file_imports(p)}
    assert PEER_EDGES <= edges


@pytest.mark.parametrize("module, source, expected", [
    ("flexspine.robot", "def f():\n    from .paper import table5\n", "methods above core"),
    ("flexspine.numerics.periodic", "from ..takeoff.plan import plan_takeoff\n", "methods above numerics"),
    ("flexspine.paper.rigid", "from ..studies.reproduce import experiment\n", "studies above methods"),
    ("flexspine.paper.rigid", "def f():\n    from flexspine.takeoff import plan_takeoff\n", "methods are peers"),
    ("flexspine.takeoff.plan", "import flexspine.stride.map\n", "methods are peers"),
    ("flexspine.studies.claims", "from flexspine import cli\n", "cli above studies"),
    ("flexspine.trajectory", "from flexspine import plan_takeoff_for_case\n", "studies above core"),
    ("flexspine.trajectory", "from flexspine import Robot\n", None),
    ("flexspine.stride.map", "from ..takeoff.forces import planned_force\n", None),
    ("flexspine.sweep.methods", "from flexspine.takeoff import plan_takeoff\nfrom ..paper import table5\n", None),
])
def test_the_check_finds_an_upward_import(module, source, expected):
    """The check flags each kind of upward import, inside functions too, and passes the allowed ones."""
    found = violations(module, _imports(source, module), _facade())
    if expected is None:
        assert found == []
    else:
        assert len(found) == 1 and found[0].endswith(expected), found


def test_the_api_reference_groups_modules_by_these_layers():
    """docs/conf.py's API_LAYERS puts every public module in the layer this test gives it."""
    import sys

    sys.path.insert(0, str(ROOT.parents[1] / "docs"))
    try:
        import conf  # docs/conf.py
    finally:
        sys.path.pop(0)
    kinds = {"Core and Robot": "core", "Numerical tools": "numerics", "Command line": "cli"}
    wrong = []
    for title, _, names in conf.api_layers():
        kind = kinds.get(title) or ("methods" if title.startswith("Methods") else
                                    "studies" if title.startswith("Studies") else title)
        for name in names:
            layer = place(name)[0]
            if layer != kind and not (layer == "facade" and kind == "core"):
                wrong.append(f"{name}: {layer}, documented under {title!r}")
    assert not wrong, wrong
