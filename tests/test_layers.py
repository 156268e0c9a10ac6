"""The layer rule of /work/shared/design/ARCHITECTURE.md, enforced on the imports of ``crowdzoo/``.

Every ``.py`` file under ``crowdzoo/`` is parsed with ``ast`` (nothing is imported). An import is

- a static import anywhere in the file (``import x``, ``from x import y``; inside functions, ``try`` blocks and
  ``if TYPE_CHECKING:`` too; relative imports resolved against the file's package), or
- an import by string: any string literal in the code (docstrings aside) that is a dotted crowdzoo module path,
  optionally with a ``:attribute`` (``"crowdzoo.policies.baselines"``, ``"crowdzoo.policies.sarl:SARLPolicy"``),
  as passed to ``importlib.import_module`` or kept in a registry table.

Each module maps to its *unit*: its top-level subpackage (``crowdzoo.envs.x`` -> ``envs``) or top-level module
(``crowdzoo.config`` -> ``config``, ``crowdzoo.cli`` -> ``cli``); ``crowdzoo/__init__.py`` is the unit
``__init__``. The *upper* units are envs, policies, eval, viz, train, cli and mujoco; every other unit is a
*bottom* unit (core, humans, scenarios, control, config, paths, _optional, checkpoint, and any new leaf module or
package). Imports of the bare package (``import crowdzoo``, ``from crowdzoo import __version__``) are no layer
edge: importing any ``crowdzoo.x`` runs ``crowdzoo/__init__.py`` first anyway, so it is governed by its own rule.

The rules, one test each:

1. Bottom units import nothing from {envs, policies, eval, viz, train, cli, mujoco}.
2. ``viz`` imports only bottom units.
3. ``mujoco`` imports only bottom units and ``viz``.
4. ``envs`` and ``policies`` never import each other.
5. ``envs`` imports only bottom units, ``viz`` and ``mujoco`` (never eval, train, cli).
6. ``policies`` imports only bottom units and ``viz`` (never mujoco, eval, train, cli: a policy sees only
   observations).
7. ``eval`` imports neither ``train`` nor ``cli``.
8. Nothing but ``cli`` (and ``crowdzoo/__main__.py``, if it exists) imports ``cli``.
9. ``crowdzoo/__init__.py`` (otherwise exempt) imports neither ``cli``, ``train`` nor ``eval``.
10. No cycle between units (the unit graph without self-loops has no strongly connected component of two or
    more units).

Each assertion message lists every offending ``file:line -> imported module``. The self-tests at the end feed the
same checks a synthetic package with known violations, so these tests can fail.
"""

from __future__ import annotations

import ast
import re
from dataclasses import dataclass
from pathlib import Path

import networkx as nx
import pytest

REPO = Path(__file__).resolve().parents[1]
PACKAGE_DIR = REPO / "crowdzoo"

UPPER = frozenset({"envs", "policies", "eval", "viz", "train", "cli", "mujoco"})
SPECIAL = UPPER | {"__init__", "__main__"}


# ----------------------------------------------------------------------------------------------- the parser


@dataclass(frozen=True)
class Import:
    """One import edge: `source` (a module of the package, in `file` at `line`) imports module `target`."""

    file: str  # path relative to the repository (or the package's parent)
    line: int
    source: str
    target: str
    by_string: bool = False

    def __str__(self) -> str:
        how = " (by string)" if self.by_string else ""
        return f"{self.file}:{self.line} -> {self.target}{how}"


def unit_of(module: str, package: str = "crowdzoo") -> str | None:
    """The layer unit of a module of `package`, None for a module outside it."""
    parts = module.split(".")
    if parts[0] != package:
        return None
    return "__init__" if len(parts) == 1 else parts[1]


def is_bottom(unit: str) -> bool:
    return unit not in SPECIAL


def _module_name(path: Path, package_dir: Path) -> tuple[str, bool]:
    """(dotted module name, is it a package __init__) of a file under `package_dir`."""
    rel = path.relative_to(package_dir.parent).with_suffix("")
    parts = list(rel.parts)
    if parts[-1] == "__init__":
        return ".".join(parts[:-1]), True
    return ".".join(parts), False


def _known_modules(package_dir: Path) -> set[str]:
    out = set()
    for p in package_dir.rglob("*.py"):
        name, _ = _module_name(p, package_dir)
        parts = name.split(".")
        out.update(".".join(parts[:i]) for i in range(1, len(parts) + 1))
    return out


def _docstring_nodes(tree: ast.AST) -> set[int]:
    ids = set()
    for node in ast.walk(tree):
        if isinstance(node, (ast.Module, ast.ClassDef, ast.FunctionDef, ast.AsyncFunctionDef)) and node.body:
            first = node.body[0]
            if isinstance(first, ast.Expr) and isinstance(first.value, ast.Constant) \
                    and isinstance(first.value.value, str):
                ids.add(id(first.value))
    return ids


def imports_in_source(source: str, module: str, *, is_package: bool = False, package: str = "crowdzoo",
                      known_modules: set[str] | None = None, filename: str = "<string>") -> list[Import]:
    """Every import of a `package` module made by the code `source` of module `module` (static and by string)."""
    tree = ast.parse(source, filename=filename)
    known = known_modules or set()
    string_path = re.compile(rf"{re.escape(package)}(\.[A-Za-z_]\w*)+(:[A-Za-z_][\w.]*)?")
    out: list[Import] = []

    def add(line: int, target: str, by_string: bool = False) -> None:
        if unit_of(target, package) is not None:
            out.append(Import(filename, line, module, target, by_string))

    docstrings = _docstring_nodes(tree)
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            for alias in node.names:
                add(node.lineno, alias.name)
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = module.split(".") if is_package else module.split(".")[:-1]
                base = base[:len(base) - (node.level - 1)] if node.level > 1 else base
                base_mod = ".".join(base + ([node.module] if node.module else []))
            else:
                base_mod = node.module or ""
            for alias in node.names:
                sub = f"{base_mod}.{alias.name}"
                # `from crowdzoo import envs` imports the subpackage; `from crowdzoo import __version__` a name
                add(node.lineno, sub if alias.name != "*" and sub in known else base_mod)
        elif isinstance(node, ast.Constant) and isinstance(node.value, str) and id(node) not in docstrings:
            if string_path.fullmatch(node.value):
                add(node.lineno, node.value.split(":")[0], by_string=True)
    return sorted(set(out), key=lambda i: (i.line, i.target, i.by_string))


def package_imports(package_dir: Path = PACKAGE_DIR) -> list[Import]:
    """Every import of its own modules made by the package at `package_dir` (a folder named after it)."""
    package_dir = Path(package_dir)
    known = _known_modules(package_dir)
    out = []
    for p in sorted(package_dir.rglob("*.py")):
        module, is_pkg = _module_name(p, package_dir)
        out += imports_in_source(p.read_text(encoding="utf-8"), module, is_package=is_pkg,
                                 package=package_dir.name, known_modules=known,
                                 filename=str(p.relative_to(package_dir.parent)))
    return out


# ----------------------------------------------------------------------------------------------- the rules


def _edges(imports: list[Import], package: str = "crowdzoo"):
    """(import, source unit, target unit) for the layer edges: other units, the bare package aside."""
    for imp in imports:
        s, t = unit_of(imp.source, package), unit_of(imp.target, package)
        if s is None or t is None or s == t or t == "__init__":
            continue
        yield imp, s, t


def rule_bottom(imports, package="crowdzoo"):
    return [i for i, s, t in _edges(imports, package) if is_bottom(s) and t in UPPER]


def rule_viz(imports, package="crowdzoo"):
    return [i for i, s, t in _edges(imports, package) if s == "viz" and not is_bottom(t)]


def rule_mujoco(imports, package="crowdzoo"):
    return [i for i, s, t in _edges(imports, package) if s == "mujoco" and not (is_bottom(t) or t == "viz")]


def rule_siblings(imports, package="crowdzoo"):
    return [i for i, s, t in _edges(imports, package) if {s, t} == {"envs", "policies"}]


def rule_envs(imports, package="crowdzoo"):
    # importing policies is rule 4's
    return [i for i, s, t in _edges(imports, package)
            if s == "envs" and not (is_bottom(t) or t in ("viz", "mujoco", "policies"))]


def rule_policies(imports, package="crowdzoo"):
    # importing envs is rule 4's
    return [i for i, s, t in _edges(imports, package)
            if s == "policies" and not (is_bottom(t) or t in ("viz", "envs"))]


def rule_eval(imports, package="crowdzoo"):
    return [i for i, s, t in _edges(imports, package) if s == "eval" and t in ("train", "cli")]


def rule_cli_imported(imports, package="crowdzoo"):
    return [i for i, s, t in _edges(imports, package) if t == "cli" and s not in ("cli", "__main__")]


def rule_init(imports, package="crowdzoo"):
    return [i for i, s, t in _edges(imports, package) if s == "__init__" and t in ("cli", "train", "eval")]


def unit_graph(imports, package="crowdzoo") -> nx.DiGraph:
    """Units as nodes, an edge u -> v (with its imports in `imports`) when a module of u imports one of v."""
    g = nx.DiGraph()
    for imp, s, t in _edges(imports, package):
        if g.has_edge(s, t):
            g.edges[s, t]["imports"].append(imp)
        else:
            g.add_edge(s, t, imports=[imp])
    return g


def rule_cycles(imports, package="crowdzoo"):
    """(cycles, offending imports): the simple cycles between units (up to 30) and every import on an edge
    inside a strongly connected component of two or more units."""
    g = unit_graph(imports, package)
    sccs = [c for c in nx.strongly_connected_components(g) if len(c) > 1]
    offending = [imp for c in sccs for s, t, d in g.subgraph(c).edges(data=True) for imp in d["imports"]]
    cycles = []
    for cyc in nx.simple_cycles(g):
        cycles.append(cyc)
        if len(cycles) >= 30:
            break
    return sorted(cycles, key=lambda c: (len(c), c)), sorted(offending, key=lambda i: (i.file, i.line))


def _message(rule: str, bad: list[Import]) -> str:
    return f"{rule}: {len(bad)} offending import(s)\n" + "\n".join(f"  {i}" for i in bad)


# ----------------------------------------------------------------------------------------------- the tests


@pytest.fixture(scope="module")
def imports() -> list[Import]:
    return package_imports(PACKAGE_DIR)


def test_parser_sees_the_package(imports):
    """Sanity: the parser finds the package's imports, static and by string (else every rule passes vacuously)."""
    units = {unit_of(i.source) for i in imports}
    assert {"cli", "envs", "policies", "core"} <= units
    assert any(i.by_string for i in imports)


def test_bottom_units_import_nothing_above(imports):
    bad = rule_bottom(imports)
    assert not bad, _message("bottom units import from envs/policies/eval/viz/train/cli/mujoco", bad)


def test_viz_builds_only_on_bottom(imports):
    bad = rule_viz(imports)
    assert not bad, _message("viz imports a non-bottom unit", bad)


def test_mujoco_builds_only_on_bottom_and_viz(imports):
    bad = rule_mujoco(imports)
    assert not bad, _message("mujoco imports a unit other than bottom and viz", bad)


def test_envs_and_policies_do_not_import_each_other(imports):
    bad = rule_siblings(imports)
    assert not bad, _message("envs and policies import each other", bad)


def test_envs_builds_only_on_bottom_viz_mujoco(imports):
    bad = rule_envs(imports)
    assert not bad, _message("envs imports eval/train/cli", bad)


def test_policies_build_only_on_bottom_and_viz(imports):
    bad = rule_policies(imports)
    assert not bad, _message("policies import mujoco/eval/train/cli", bad)


def test_eval_imports_neither_train_nor_cli(imports):
    bad = rule_eval(imports)
    assert not bad, _message("eval imports train or cli", bad)


def test_nothing_but_cli_imports_cli(imports):
    bad = rule_cli_imported(imports)
    assert not bad, _message("a unit other than cli/__main__ imports cli", bad)


def test_package_init_stays_thin(imports):
    bad = rule_init(imports)
    assert not bad, _message("crowdzoo/__init__.py imports cli, train or eval", bad)


def test_no_cycles_between_units(imports):
    cycles, bad = rule_cycles(imports)
    assert not cycles, ("cycles between units: " + "; ".join(" -> ".join(c + [c[0]]) for c in cycles) + "\n"
                        + _message("imports on those cycles", bad))


# ----------------------------------------------------------------------------------------------- self-tests


def test_parser_resolves_relative_local_and_string_imports():
    src = '''
"""crowdzoo.envs.crowd_env in a docstring is no import."""
import numpy as np
import crowdzoo.config
from . import world
from ..policies import base
from ...crowdzoo_other import x
from crowdzoo import __version__, viz

def f():
    """crowdzoo.envs.crowd_env"""
    from crowdzoo.train.common import thing
    return importlib.import_module("crowdzoo.mujoco.rollout")

REGISTRY = {"a": "crowdzoo.policies.sarl:SARLPolicy", "msg": "see crowdzoo.cli for more", "p": "crowdzoo"}
'''
    known = {"crowdzoo", "crowdzoo.viz", "crowdzoo.core", "crowdzoo.core.world"}
    got = imports_in_source(src, "crowdzoo.core.thing", known_modules=known, filename="crowdzoo/core/thing.py")
    targets = [(i.line, i.target, i.by_string) for i in got]
    assert targets == [
        (4, "crowdzoo.config", False),
        (5, "crowdzoo.core.world", False),
        (6, "crowdzoo.policies", False),
        (8, "crowdzoo", False),
        (8, "crowdzoo.viz", False),
        (12, "crowdzoo.train.common", False),
        (13, "crowdzoo.mujoco.rollout", True),
        (15, "crowdzoo.policies.sarl", True),
    ], targets


def _write(root: Path, rel: str, text: str = "") -> None:
    p = root / rel
    p.parent.mkdir(parents=True, exist_ok=True)
    p.write_text(text)


def test_rules_catch_a_synthetic_violating_package(tmp_path):
    """A tmp package with one violation of each rule: every check must report it (so the checks can fail)."""
    pkg = tmp_path / "crowdzoo"
    _write(pkg, "__init__.py", "def f():\n    from crowdzoo.eval import runner\n")
    _write(pkg, "config.py", "")
    _write(pkg, "core/__init__.py", "")
    _write(pkg, "core/world.py", "def step():\n    from ..envs import crowd_env\n")  # bottom -> envs
    _write(pkg, "scenarios/__init__.py", "from crowdzoo.core import world\n")
    _write(pkg, "newleaf.py", "X = 'crowdzoo.viz.frames'\n")  # a new bottom unit, by string
    _write(pkg, "viz/__init__.py", "")
    _write(pkg, "viz/frames.py", "from crowdzoo.policies import base\n")  # viz -> policies
    _write(pkg, "mujoco/__init__.py", "")
    _write(pkg, "mujoco/rollout.py", "from crowdzoo.cli import main\n")  # mujoco -> cli
    _write(pkg, "envs/__init__.py", "")
    _write(pkg, "envs/crowd_env.py", "from crowdzoo.policies.base import P\nfrom crowdzoo.train import t\n")
    _write(pkg, "policies/__init__.py", "")
    _write(pkg, "policies/base.py", "import crowdzoo.mujoco.rollout\nimport crowdzoo.envs.crowd_env\n")
    _write(pkg, "eval/__init__.py", "")
    _write(pkg, "eval/runner.py", "import importlib\nM = importlib.import_module('crowdzoo.cli')\n")
    _write(pkg, "train/__init__.py", "")
    _write(pkg, "cli.py", "from crowdzoo.mujoco import rollout\nfrom crowdzoo import __version__\n")
    imps = package_imports(pkg)

    def found(rule):
        return sorted(f"{i.file}:{i.line}->{i.target}" for i in rule(imps))

    assert found(rule_bottom) == ["crowdzoo/core/world.py:2->crowdzoo.envs.crowd_env",
                                  "crowdzoo/newleaf.py:1->crowdzoo.viz.frames"]
    assert found(rule_viz) == ["crowdzoo/viz/frames.py:1->crowdzoo.policies.base"]
    assert found(rule_mujoco) == ["crowdzoo/mujoco/rollout.py:1->crowdzoo.cli"]
    assert found(rule_siblings) == ["crowdzoo/envs/crowd_env.py:1->crowdzoo.policies.base",
                                    "crowdzoo/policies/base.py:2->crowdzoo.envs.crowd_env"]
    assert found(rule_envs) == ["crowdzoo/envs/crowd_env.py:2->crowdzoo.train"]
    assert found(rule_policies) == ["crowdzoo/policies/base.py:1->crowdzoo.mujoco.rollout"]
    assert found(rule_eval) == ["crowdzoo/eval/runner.py:2->crowdzoo.cli"]
    assert found(rule_cli_imported) == ["crowdzoo/eval/runner.py:2->crowdzoo.cli",
                                        "crowdzoo/mujoco/rollout.py:1->crowdzoo.cli"]
    assert found(rule_init) == ["crowdzoo/__init__.py:2->crowdzoo.eval.runner"]
    cycles, on_cycles = rule_cycles(imps)
    as_sets = {frozenset(c) for c in cycles}
    assert frozenset({"cli", "mujoco"}) in as_sets
    assert frozenset({"envs", "policies"}) in as_sets
    assert "crowdzoo/cli.py:1 -> crowdzoo.mujoco.rollout" in {str(i) for i in on_cycles}


def test_a_clean_synthetic_package_passes(tmp_path):
    pkg = tmp_path / "crowdzoo"
    _write(pkg, "__init__.py", "def env():\n    from crowdzoo.envs import crowd_env\n")
    _write(pkg, "config.py", "")
    _write(pkg, "core/__init__.py", "from crowdzoo.config import X\nfrom crowdzoo import __version__\n")
    _write(pkg, "viz/__init__.py", "from crowdzoo.core import Y\n")
    _write(pkg, "mujoco/__init__.py", "from crowdzoo.viz import Z\n")
    _write(pkg, "envs/__init__.py", "")
    _write(pkg, "envs/crowd_env.py", "from crowdzoo.mujoco import W\nfrom . import options\n")
    _write(pkg, "policies/__init__.py", "R = {'a': 'crowdzoo.policies.base:P'}\n")
    _write(pkg, "eval/__init__.py", "from crowdzoo.envs import crowd_env\nfrom crowdzoo.policies import P\n")
    _write(pkg, "train/__init__.py", "from crowdzoo.eval import E\n")
    _write(pkg, "cli.py", "T = {'x': 'crowdzoo.train'}\n")
    _write(pkg, "__main__.py", "from crowdzoo.cli import main\n")
    imps = package_imports(pkg)
    for rule in (rule_bottom, rule_viz, rule_mujoco, rule_siblings, rule_envs, rule_policies, rule_eval,
                 rule_cli_imported, rule_init):
        assert rule(imps) == [], rule.__name__
    assert rule_cycles(imps) == ([], [])
