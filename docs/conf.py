"""Sphinx configuration of flexspine's documentation: the API reference built from the
docstrings (autodoc + autosummary, numpydoc convention) and the Markdown pages of docs/
as narrative chapters (myst-parser, equations rendered by MathJax).

Build: ``python3 -m sphinx -W -n -b html docs docs/_build/html`` (tests/test_docs.py runs
this with warnings as errors). It documents the *installed* flexspine package.
"""

from __future__ import annotations

import functools
import importlib
import inspect
import os
import re
import sys
from typing import Any, Optional

import flexspine

sys.path.insert(0, os.path.dirname(__file__))

project = "flexspine"
author = "the flexspine authors"
copyright = "2026, the flexspine authors"
release = flexspine.__version__
version = ".".join(release.split(".")[:2])

extensions = [
    "sphinx.ext.autodoc",
    "sphinx.ext.autosummary",
    "sphinx.ext.mathjax",
    "numpydoc",
    "myst_parser",
]

source_suffix = {".rst": "restructuredtext", ".md": "markdown"}
root_doc = "index"
templates_path = ["_templates"]
exclude_patterns = ["_build"]
html_theme = "alabaster"
html_static_path: list = []
html_title = f"flexspine {release}"

# ------------------------------------------------------------------ warnings are errors
nitpicky = True
# types that live outside flexspine (no network: no intersphinx inventories to resolve them)
nitpick_ignore_regex = [
    (r"py:.*", r"(numpy|np|typing|collections|dataclasses|enum|os|pathlib|argparse|concurrent|xml|"
               r"matplotlib|pandas|pyarrow|dask|distributed|PIL)(\..*)?"),
    (r"py:.*", r"(int|float|str|bool|bytes|dict|list|tuple|set|object|None|callable|sequence|"
               r"iterable|mapping|array_like|array-like|ndarray|optional|Exception|ValueError|"
               r"RuntimeError|TypeError|OSError|MemoryError|KeyError)"),
]

# ------------------------------------------------------------------ markdown chapters
myst_enable_extensions = ["dollarmath", "amsmath", "colon_fence"]
myst_heading_anchors = 3
myst_dmath_double_inline = True

# ------------------------------------------------------------------ API reference
# One page per public module of the installed package, written by _write_api_pages
# below: a new module (or package) of flexspine appears in the reference by itself.
autodoc_typehints = "none"                 # types, shapes and units are in the numpydoc sections
autodoc_member_order = "bysource"
autodoc_default_options = {"members": True, "undoc-members": True, "show-inheritance": False}
autoclass_content = "class"
autosummary_generate = False

numpydoc_show_class_members = False        # autodoc lists the members
numpydoc_class_members_toctree = False
numpydoc_xref_param_type = False
numpydoc_attributes_as_param_list = True
numpydoc_validation_checks: set = set()    # checked by _check_numpydoc (by object kind)

# The convention is checked on every public function, method and class: no docstring, a
# parameter not documented, no Returns section, or (functions and methods) no Examples
# section is a warning, an error with -W. Not required: an extended summary, See Also,
# where the first/last lines start, the summary's verb and period, and names of returns.
NUMPYDOC_IGNORED = {"GL01", "GL02", "ES01", "SA01", "SS03", "SS05", "SS06", "PR09", "RT05", "RT02", "PR06",
                    "YD01", "GL03", "PR08", "RT03",
                    "SS02", "RT04"}   # a summary or description may start with a symbol (phi_s(t), k_s)
#: modules whose docstrings are not yet in the numpydoc convention (shrinks to empty)
NOT_YET_NUMPYDOC = [
]


@functools.lru_cache(maxsize=None)
def _public_modules(package: str = "flexspine") -> list:
    """Every importable public module of ``package`` (no part of the name starting with ``_``)."""
    import pkgutil

    root = importlib.import_module(package)
    names = [package]
    for info in pkgutil.walk_packages(root.__path__, prefix=package + "."):
        if any(part.startswith("_") for part in info.name.split(".")):
            continue
        names.append(info.name)
    return sorted(names)


def _summary(obj: Any) -> str:
    doc = inspect.getdoc(obj) or ""
    return doc.strip().split("\n\n")[0].replace("\n", " ")


def _value(obj: Any) -> str:
    text = " ".join(repr(obj).split())
    return text if len(text) <= 200 else text[:197] + "..."


def _is_private(obj: Any) -> bool:
    return any(part.startswith("_") for part in getattr(obj, "__module__", "").split("."))


def _module_page(name: str) -> str:
    module = importlib.import_module(name)
    lines = [name, "=" * len(name), ""]
    if not hasattr(module, "__path__"):
        lines += [f".. automodule:: {name}", ""]
        # autodoc leaves out data of __all__ without a ``#:`` comment: list them too
        from sphinx.pycode import ModuleAnalyzer

        commented = {attr for (_, attr) in ModuleAnalyzer.for_module(name).find_attr_docs()}
        for n in getattr(module, "__all__", []):
            obj = getattr(module, n)
            if n in commented or inspect.isclass(obj) or inspect.isroutine(obj) or inspect.ismodule(obj):
                continue
            lines += [f".. py:data:: {n}", f"   :value: {_value(obj)}", ""]
        return "\n".join(lines)
    # a package: its docstring, what it re-exports (linked to the defining module), its modules
    lines += [f".. automodule:: {name}", "   :no-members:", ""]
    exported = [n for n in getattr(module, "__all__", []) if not inspect.ismodule(getattr(module, n))]
    objects = [n for n in exported if inspect.isclass(getattr(module, n)) or inspect.isfunction(getattr(module, n))]
    # linked: defined in a public module; the others (the extension's, the package's own) are documented here
    linked = [n for n in objects if not _is_private(getattr(module, n)) and getattr(module, n).__module__ != name]
    if linked:
        lines += [".. rubric:: Exported here (documented in the module that defines them)", "",
                  ".. list-table::", "   :widths: 35 65", ""]
        for n in linked:
            obj = getattr(module, n)
            role = "class" if inspect.isclass(obj) else "func"
            lines += [f"   * - :py:{role}:`~{obj.__module__}.{obj.__qualname__}`", f"     - {_summary(obj) or ' '}"]
        lines.append("")
    for n in objects:
        obj = getattr(module, n)
        if n not in linked:
            kind = ("autoexception" if inspect.isclass(obj) and issubclass(obj, BaseException)
                    else "autoclass" if inspect.isclass(obj) else "autofunction")
            lines += [f".. {kind}:: {name}.{n}", ""]
    for n in exported:
        if n in objects or n == "__version__":
            continue
        lines += [f".. py:data:: {n}", f"   :value: {_value(getattr(module, n))}", ""]
    subs = [m for m in _public_modules(name) if m.count(".") == name.count(".") + 1]
    if subs:
        lines += [".. rubric:: Modules", "", ".. toctree::", "   :maxdepth: 1", ""]
        lines += [f"   {m}" for m in subs]
        lines.append("")
    return "\n".join(lines)


#: The layers of the API reference, bottom up: (title, what it holds, module names or
#: prefixes ending in "."). A module goes to the first layer that names it; a module no
#: layer names is listed under "Other modules", so that every public module is in the
#: reference. Private modules (a name part starting with "_") are internals: not listed.
API_LAYERS = [
    ("Core and Robot",
     "The robot's parameters and its 12-DOF dynamics (the Rust core), constraints, trajectories, the ground, "
     "robot files, URDF / MJCF export, the simplified models and the gait laws.",
     ["flexspine", "flexspine.robot", "flexspine.constraints", "flexspine.trajectory", "flexspine.sensitivities", "flexspine.robot_file",
      "flexspine.export", "flexspine.models", "flexspine.limits", "flexspine.limits_sim", "flexspine.feasibility",
      "flexspine.ground", "flexspine.gait", "flexspine.stance"]),
    ("Numerical tools",
     "General tools the methods share: periodic orbits of return maps and their continuation, "
     "quasi-polynomials and Fourier fits, integrals, root finding.",
     ["flexspine.numerics", "flexspine.numerics."]),
    ("Methods: the paper's method",
     "The flight-phase parameterisation of the paper, one module per section (rigid trunk, flexible spine, "
     "the full model driven by its torques).",
     ["flexspine.paper", "flexspine.paper."]),
    ("Methods: the consistent take-off",
     "A take-off the whole robot can perform: whole-robot plan and CoM tracking (docs/model.md section 8).",
     ["flexspine.takeoff", "flexspine.takeoff."]),
    ("Methods: the periodic stride",
     "A stride the robot can repeat: the stride map of a periodic bound, its periodic orbits "
     "(docs/model.md section 9).",
     ["flexspine.stride", "flexspine.stride."]),
    ("Methods: optimisation under equal limits",
     "Each design's best motion under the same limits: the take-off that flies farthest, the stride of least "
     "cost of transport, by IPOPT (docs/model.md section 10).",
     ["flexspine.optimize", "flexspine.optimize."]),
    ("Studies: reproduce, sweeps, claims, reports",
     "What runs the methods over many cases: the section-4 experiment, the claims, the summary, the figures "
     "and animations, the design-space sweeps.",
     ["flexspine.studies", "flexspine.studies.", "flexspine.plots", "flexspine.animation", "flexspine.sweep",
      "flexspine.sweep."]),
    ("Command line", "``flexspine`` and its subcommands.", ["flexspine.cli", "flexspine.cli."]),
]


def _matches(name: str, rules: list) -> bool:
    return any(name == r or (r.endswith(".") and name.startswith(r)) for r in rules)


def api_layers(modules: Optional[list] = None) -> list:
    """[(title, description, [module, ...]), ...]: every public module in its layer (see API_LAYERS)."""
    modules = list(_public_modules() if modules is None else modules)
    placed: dict = {}
    for name in modules:
        exact = [title for title, _, rules in API_LAYERS if name in rules]
        prefixed = [title for title, _, rules in API_LAYERS if _matches(name, rules)]
        title = (exact or prefixed or [None])[0]
        placed.setdefault(title or "Other modules", []).append(name)
    layers = [(t, d, placed[t]) for t, d, _ in API_LAYERS if t in placed]
    if "Other modules" in placed:
        layers.append(("Other modules", "Public modules not yet placed in a layer.", placed["Other modules"]))
    return layers


def _layers_page() -> str:
    lines: list = []
    for title, description, names in api_layers():
        lines += [title, "-" * len(title), "", description, "", ".. toctree::", "   :maxdepth: 1", ""]
        lines += [f"   generated/{m}" for m in names]
        lines.append("")
    return "\n".join(lines)


def _write_api_pages(app) -> None:
    out = os.path.join(app.srcdir, "api", "generated")
    os.makedirs(out, exist_ok=True)
    wanted = {f"{m}.rst": _module_page(m) for m in _public_modules()}
    wanted["layers.rst.inc"] = _layers_page()
    for fname in os.listdir(out):
        if fname not in wanted:
            os.remove(os.path.join(out, fname))
    for fname, text in wanted.items():
        path = os.path.join(out, fname)
        if not os.path.exists(path) or open(path).read() != text:
            with open(path, "w") as fh:
                fh.write(text)


def _check_numpydoc(app, what, name, obj, options, lines) -> None:
    """Warn where a public docstring breaks the numpydoc convention (see NUMPYDOC_IGNORED)."""
    from numpydoc.validate import validate
    from sphinx.util import logging

    if what not in ("function", "method", "class", "exception") or "__" in name.rsplit(".", 1)[-1]:
        return
    if any(name == m or name.startswith(m + ".") for m in NOT_YET_NUMPYDOC):
        return
    if not name.startswith(f"{getattr(obj, '__module__', None)}."):
        return      # imported from elsewhere (autodoc looks at it, and leaves it out)
    ignored = set(NUMPYDOC_IGNORED)
    if what in ("class", "exception"):
        ignored |= {"EX01", "PR01", "PR02"}    # a class's parameters are its fields, documented as Attributes
    errors = [(code, msg) for code, msg in validate(name)["errors"] if code not in ignored]
    log = logging.getLogger("flexspine.docs")
    for code, msg in errors:
        log.warning(f"numpydoc {code} in {name}: {msg}", type="numpydoc", subtype=code)


# ------------------------------------------------------------------ public names
def _canonical(target: str) -> Optional[str]:
    """``flexspine.Robot.simulate`` -> ``flexspine.robot.Robot.simulate`` (where autodoc documents it)."""
    parts = target.split(".")
    for i in range(len(parts), 0, -1):
        try:
            module = importlib.import_module(".".join(parts[:i]))
        except ImportError:
            continue
        break
    else:
        return None
    rest = parts[i:]
    if not rest:
        return None
    obj: Any = getattr(module, rest[0], None)
    if obj is None:
        return None
    if not (inspect.isclass(obj) or inspect.isfunction(obj)):
        if inspect.ismodule(obj) or len(rest) > 1:
            return None
        # data: the deepest public module that holds the same object under this name
        holders = [m for m in _public_modules() if getattr(importlib.import_module(m), rest[0], None) is obj]
        defining = [m for m in holders if _assigns(m, rest[0])]
        return (defining or holders)[0] + "." + rest[0] if holders else None
    member = obj
    for name in rest[1:]:
        if not hasattr(member, name):
            return None
        member = getattr(member, name)
    if any(part.startswith("_") for part in obj.__module__.split(".")):
        # defined in a private module (the extension): documented where it is exported
        return None
    return ".".join([f"{obj.__module__}.{obj.__qualname__}", *rest[1:]])


def _assigns(modname: str, name: str) -> bool:
    """Whether the source of ``modname`` assigns ``name`` at module level."""
    try:
        source = inspect.getsource(importlib.import_module(modname))
    except (OSError, TypeError):
        return False
    return re.search(rf"^{re.escape(name)}\s*(:[^=]*)?=", source, flags=re.M) is not None


def _resolve_reexport(app, env, node, contnode):
    """Resolve references to re-exported names (``flexspine.Robot``) to their canonical page."""
    if node.get("refdomain") != "py":
        return None
    target = node.get("reftarget", "").lstrip("~.")
    candidates = [target] if target.startswith("flexspine.") else []
    for context in (node.get("py:class"), node.get("py:module")):
        if node.get("py:module") and context:
            prefix = context if context == node.get("py:module") else f"{node.get('py:module')}.{context}"
            candidates.append(f"{prefix}.{target}")
    for candidate in candidates:
        canonical = _canonical(candidate)
        if canonical is not None and canonical != target:
            break
    else:
        return None
    domain = env.get_domain("py")
    for role in ("class", "func", "meth", "attr", "obj", "data", "exc", "mod"):
        node_copy = node.deepcopy()
        node_copy["reftarget"] = canonical
        res = domain.resolve_xref(env, node["refdoc"], app.builder, role, canonical, node_copy, contnode)
        if res is not None:
            return res
    return None


_LITERAL = re.compile(r"(``.*?``|`[^`]*`_?)")


def _escape_bars(app, what, name, obj, options, lines) -> None:
    """Docstrings write absolute values in the paper's plain notation (``|phi_s0|``), and
    reStructuredText substitutions are never used in them: escape ``|`` outside literals,
    literal blocks, doctests and tables so that it shows as written."""
    literal_indent = None
    in_doctest = False
    for i, line in enumerate(lines):
        stripped = line.lstrip()
        indent = len(line) - len(stripped)
        if literal_indent is not None:
            if stripped and indent <= literal_indent:
                literal_indent = None
            else:
                continue
        if stripped.startswith((">>>", "...")):
            in_doctest = True
        elif not stripped:
            in_doctest = False
        if in_doctest or re.match(r"(\+[-=]|\| )", stripped) or "|" not in line:   # grid tables, line blocks
            pass
        else:
            parts = _LITERAL.split(line)
            lines[i] = "".join(p if k % 2 else p.replace("|", "\\|") for k, p in enumerate(parts))
        if line.rstrip().endswith("::") and not in_doctest:
            literal_indent = indent


def setup(app):
    app.connect("autodoc-process-docstring", _escape_bars, priority=900)
    app.connect("builder-inited", _write_api_pages)
    app.connect("autodoc-process-docstring", _check_numpydoc)
    app.connect("missing-reference", _resolve_reexport)
