"""The package's one dependency rule (docs/ARCHITECTURE.md), checked on the source.

The layers are subpackages, each importing only the layers below it::

    cli -> report -> studies -> io -> sim -> model

Every import of every module of ``clutchjax/`` is parsed (``ast``; nothing is imported) and
resolved to the module it names. The rules:

- a module imports only modules of its own layer or of a layer below;
- nothing inside the package imports the facade ``clutchjax/__init__.py``;
- no private name (``_x``, a private module included) is imported across subpackages;
- the package's own imports sit at module top level (a lazy import hides a cycle), but
  for the command line's imports of the layers below it (so that ``--help`` loads no JAX), and the modules of the package import one another without a cycle;
- no test, benchmark, study (``optimize/``) or notebook imports a private name of the
  package.

Each rule is also shown to fail: the checker runs on a small source with the violation
added, and must report it.
"""

from __future__ import annotations

import ast
import json
import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGE = ROOT / "clutchjax"
LAYERS = ("model", "sim", "io", "studies", "report", "cli")  # bottom to top
RANK = {name: i for i, name in enumerate(LAYERS)}


def module_name(path: Path) -> str:
    rel = path.relative_to(ROOT).with_suffix("")
    parts = list(rel.parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def layer_of(module: str) -> str | None:
    """The layer of ``clutchjax.<layer>....`` (``__main__`` counts as the command line); None
    for the facade."""
    parts = module.split(".")
    if parts[0] != "clutchjax" or len(parts) == 1:
        return None
    if parts[1] == "__main__":
        return "cli"
    return parts[1] if parts[1] in RANK else "?"


def imports(module: str, source: str, is_package: bool):
    """``(target module, imported names, top level?, line)`` for every import of the package
    in ``source`` (the module ``module``); relative imports resolved."""
    tree = ast.parse(source)
    top = {id(node) for node in tree.body}
    for node in tree.body:  # an `if TYPE_CHECKING:` block at top level is top level too
        if isinstance(node, ast.If):
            top |= {id(n) for n in ast.walk(node)}
    base = module.split(".") if is_package else module.split(".")[:-1]
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            for alias in node.names:
                if alias.name.split(".")[0] == "clutchjax":
                    yield alias.name, (), id(node) in top, node.lineno
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                anchor = base[: len(base) - (node.level - 1)]
                target = ".".join(anchor + ([node.module] if node.module else []))
            else:
                target = node.module or ""
            if target.split(".")[0] != "clutchjax":
                continue
            names = tuple(a.name for a in node.names)
            if node.module is None or target == "clutchjax" or _is_package(target):
                # `from . import x` / `from ..io import files`: the names may be modules
                for n in names:
                    sub = f"{target}.{n}"
                    if _is_module(sub):
                        yield sub, (), id(node) in top, node.lineno
                    else:
                        yield target, (n,), id(node) in top, node.lineno
            else:
                yield target, names, id(node) in top, node.lineno


def _is_package(module: str) -> bool:
    return (ROOT / Path(*module.split(".")) / "__init__.py").is_file()


def _is_module(module: str) -> bool:
    return _is_package(module) or (ROOT / Path(*module.split("."))).with_suffix(".py").is_file()


def violations(module: str, source: str, is_package: bool = False) -> list[str]:
    """Every breach of the rules (but the cycle rule) by ``module`` with ``source``."""
    found = []
    own = layer_of(module)
    for target, names, top, line in imports(module, source, is_package):
        where = f"{module}:{line}"
        if target == "clutchjax":
            found.append(f"{where} imports the facade clutchjax/__init__.py ({', '.join(names) or 'clutchjax'})")
            continue
        theirs = layer_of(target)
        if own is None:
            continue
        if theirs == "?" or own == "?":
            found.append(f"{where}: {target} is in no layer")
            continue
        if RANK[theirs] > RANK[own]:
            found.append(f"{where}: {own} imports {target} of the {theirs} layer above it")
        if theirs != own:
            private = [n for n in names if n.startswith("_")] + [p for p in target.split(".") if p.startswith("_")]
            if private:
                found.append(f"{where}: imports the private {', '.join(private)} of {target} across layers")
        if not top and (own != "cli" or theirs == "cli"):
            found.append(f"{where}: imports {target} inside a function (only the command line imports lazily, and only the layers below it)")
    return found


def package_modules():
    for path in sorted(PACKAGE.rglob("*.py")):
        yield module_name(path), path


def import_graph() -> dict[str, set[str]]:
    graph = {}
    for module, path in package_modules():
        deps = set()
        for target, _names, top, _line in imports(module, path.read_text(encoding="utf-8"), path.name == "__init__.py"):
            if top and target != "clutchjax" and target != module:
                deps.add(target)
        graph[module] = deps
    return graph


def find_cycle(graph: dict[str, set[str]]) -> list[str] | None:
    state, stack = {}, []

    def visit(m):
        state[m] = 1
        stack.append(m)
        for d in sorted(graph.get(m, ())):
            if state.get(d) == 1:
                return stack[stack.index(d) :] + [d]
            if d not in state:
                cyc = visit(d)
                if cyc:
                    return cyc
        state[m] = 2
        stack.pop()
        return None

    for m in sorted(graph):
        if m not in state:
            cyc = visit(m)
            if cyc:
                return cyc
    return None


# ---------------------------------------------------------------------------------------


def test_every_module_is_in_a_layer():
    loose = [m for m, p in package_modules() if layer_of(m) == "?" and p.parent == PACKAGE and p.name not in ("__init__.py",)]
    assert not loose, f"modules outside the layers {LAYERS}: {loose}"
    for layer in LAYERS:
        assert (PACKAGE / layer / "__init__.py").is_file(), layer


def test_the_package_keeps_the_dependency_rule():
    found = []
    for module, path in package_modules():
        found += violations(module, path.read_text(encoding="utf-8"), path.name == "__init__.py")
    assert not found, "\n".join(found)


def test_the_package_has_no_import_cycle():
    cycle = find_cycle(import_graph())
    assert cycle is None, " -> ".join(cycle)


@pytest.mark.parametrize(
    "module, source, expected",
    [
        ("clutchjax.model.friction", "from ..sim.simulate import rollout\n", "model imports clutchjax.sim.simulate of the sim layer above it"),
        ("clutchjax.sim.simulate", "from ..cli import main\n", "sim imports clutchjax.cli.main of the cli layer above it"),
        ("clutchjax.io.files", "import clutchjax.report.plots\n", "io imports clutchjax.report.plots of the report layer above it"),
        ("clutchjax.studies.cycle", "from .. import SimConfig\n", "imports the facade"),
        ("clutchjax.studies.cycle", "from clutchjax import rollout\n", "imports the facade"),
        ("clutchjax.report.plots", "from ..model.params import _show\n", "private _show"),
        ("clutchjax.report.plots", "from ..model import pytree\nfrom ..model._pytree import x\n", "private _pytree"),
        ("clutchjax.studies.robust", "def f():\n    from ..sim.simulate import Simulation\n", "inside a function"),
    ],
)
def test_the_checker_catches_a_deliberate_breach(module, source, expected):
    """The rule test can fail: each breach, added to a module's source, is reported."""
    found = violations(module, source)
    assert any(expected in v for v in found), found


def test_the_checker_allows_what_the_rule_allows():
    ok = "from ..model.params import Params\nfrom .results import Result\nfrom . import limits\nimport jax\n"
    assert violations("clutchjax.sim.simulate", ok) == []
    assert violations("clutchjax.cli.main", "def f():\n    from ..studies import robust\n") == []
    assert any("inside a function" in v for v in violations("clutchjax.cli.parser", "def f():\n    from .commands import COMMANDS\n"))
    assert violations("clutchjax.studies.calibration", "from .adam_fit import _private_but_same_layer\n") == []


def test_the_cycle_finder_finds_a_cycle():
    assert find_cycle({"a": {"b"}, "b": {"c"}, "c": {"a"}}) == ["a", "b", "c", "a"]
    assert find_cycle({"a": {"b"}, "b": set()}) is None


_PRIVATE_IMPORT = re.compile(r"from clutchjax(?:\.\w+)* import [^\n]*\b_\w+|\bclutchjax(?:\.\w+)*\._[a-z]\w*")


def _outside_sources():
    for folder in ("tests", "benchmarks", "optimize", "notebooks"):
        for path in sorted((ROOT / folder).rglob("*")):
            if path.suffix == ".py" and path.name != "test_architecture.py":
                yield path, path.read_text(encoding="utf-8")
            elif path.suffix == ".ipynb":
                cells = json.loads(path.read_text(encoding="utf-8"))["cells"]
                yield path, "\n".join("".join(c["source"]) for c in cells if c["cell_type"] == "code")


def test_nothing_outside_the_package_imports_a_private_name():
    found = []
    for path, text in _outside_sources():
        tree_imports = []
        if path.suffix == ".py":
            for node in ast.walk(ast.parse(text)):
                if isinstance(node, ast.ImportFrom) and (node.module or "").startswith("clutchjax"):
                    tree_imports += [f"{node.module}.{a.name}" for a in node.names if a.name.startswith("_") or any(p.startswith("_") for p in node.module.split("."))]
        tree_imports += [m.group(0) for m in _PRIVATE_IMPORT.finditer(text) if path.suffix == ".ipynb"]
        found += [f"{path.relative_to(ROOT)}: {name}" for name in tree_imports]
    assert not found, "\n".join(found)


def test_numbers_in_files_are_checked_by_the_one_checker():
    """Every file reader checks a number through clutchjax.model.params.check_number (or its
    scalar form check_scalar): no module keeps a number checker of its own."""
    own = []
    for module, path in package_modules():
        if module == "clutchjax.model.params":
            continue
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            if isinstance(node, ast.FunctionDef) and re.fullmatch(r"_(check_)?(number|float)", node.name):
                own.append(f"{module}.{node.name}")
    assert not own, own


def test_an_old_flat_path_still_imports_the_same_module_and_warns():
    import importlib
    import sys

    import clutchjax

    sys.modules.pop("clutchjax.batch", None)
    vars(clutchjax).pop("batch", None)
    with pytest.warns(DeprecationWarning, match=r"clutchjax\.batch moved to clutchjax\.io\.batch"):
        old = importlib.import_module("clutchjax.batch")
    assert old is importlib.import_module("clutchjax.io.batch")
    with pytest.warns(DeprecationWarning, match=r"clutchjax\.params moved to clutchjax\.model\.params"):
        sys.modules.pop("clutchjax.params", None)
        vars(clutchjax).pop("params", None)
        assert clutchjax.params.default_params is clutchjax.default_params
