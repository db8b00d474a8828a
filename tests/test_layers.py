"""The layers of docs/development.md hold: no import runs from a lower floor to a higher one, and none closes a circle.

Every ``import`` and ``from ... import`` of the project's packages and scripts is read with :mod:`ast`,
those inside functions included (a function-level import hides a circle, it does not remove it).
"""

from __future__ import annotations

import ast
import graphlib
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]

#: The floors, bottom up (docs/development.md, "Layers"): a module may import its own floor and those below.
FLOORS: dict[str, int] = {
    "common": 0,  # atomic files, safe names, safe YAML, CLI argument types, Ray sessions
    "envs": 1,  # physics, scenarios, the batched core, the Gymnasium/PettingZoo/SB3 views
    "controllers": 2,  # the Controller Protocol, the classical controllers and their name table
    "evaluation": 3,  # one episode's science: rollout, metrics, scores, suites, leaderboards, figures
    "agents": 4,  # SB3: training, loading, the SB3Policy adapter
    "policies": 5,  # the one policy registry: every --policy name built into a Controller
    "harness": 6,  # the run machinery of lf-evaluate: runner, cells, CLI, progress, Ray
    "evaluate": 7, "train": 7, "scripts": 7, "experiments": 7, "benchmarks": 7, "examples": 7,  # entry points
}


def modules(root: Path, floors: dict[str, int]) -> dict[str, Path]:
    """Every module of ``root`` under a name of ``floors`` (a package folder or a top-level ``NAME.py``) → its file."""
    out: dict[str, Path] = {}
    for top in floors:
        if (root / f"{top}.py").is_file():
            out[top] = root / f"{top}.py"
        for path in sorted((root / top).rglob("*.py")) if (root / top).is_dir() else []:
            parts = path.relative_to(root).with_suffix("").parts
            out[".".join(parts[:-1] if parts[-1] == "__init__" else parts)] = path
    return out


def imports(root: Path, floors: dict[str, int]) -> list[tuple[str, str, int]]:
    """(importing module, imported project module, line) of every import in ``root``'s modules, at any depth."""
    known = modules(root, floors)
    out = []
    for name, path in known.items():
        package = name if path.name == "__init__.py" else name.rpartition(".")[0]
        for node in ast.walk(ast.parse(path.read_text(), str(path))):
            targets: list[str] = []
            if isinstance(node, ast.Import):
                targets = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom):
                base = node.module or ""
                if node.level:
                    anchor = package.split(".")[: len(package.split(".")) - node.level + 1] if package else []
                    base = ".".join([*anchor, *([base] if base else [])])
                targets = [f"{base}.{a.name}" if f"{base}.{a.name}" in known else base for a in node.names]
            for target in targets:
                while target and target not in known:  # `import a.b.c` of a name inside a.b: the module a.b
                    target = target.rpartition(".")[0]
                if target and target != name and (name, target, node.lineno) not in out:
                    out.append((name, target, node.lineno))
    return out


def violations(root: Path, floors: dict[str, int]) -> list[str]:
    """One line per upward import (``file:line: a (floor i) imports b (floor j)``) and one per circle."""
    files = modules(root, floors)
    edges = imports(root, floors)
    floor = {m: floors[m.split(".")[0]] for m in files}
    where = {(a, b): f"{files[a].relative_to(root)}:{line}" for a, b, line in reversed(edges)}
    out = [f"{where[a, b]}: {a} (floor {floor[a]}) imports {b} (floor {floor[b]}), a higher floor"
           for a, b, _ in edges if floor[b] > floor[a]]
    graph: dict[str, set[str]] = {m: set() for m in files}
    for a, b, _ in edges:
        graph[a].add(b)
    while True:
        try:
            graphlib.TopologicalSorter(graph).prepare()
            return out
        except graphlib.CycleError as err:
            cycle = err.args[1]  # [a, b, ..., a]: each imported by the one after it (graphlib's order)
            steps = [(cycle[i + 1], cycle[i]) for i in range(len(cycle) - 1)]
            out.append("import circle: " + "; ".join(f"{where[a, b]}: {a} imports {b}" for a, b in steps))
            a, b = steps[0]
            graph[a].discard(b)  # report the next circle too


def test_no_import_runs_up_a_floor_or_closes_a_circle():
    found = violations(ROOT, FLOORS)
    assert not found, "\n".join(found)


def test_every_project_package_has_a_floor():
    packages = {p.parent.name for p in ROOT.glob("*/__init__.py")} - {"tests"}
    assert packages <= set(FLOORS), f"give {sorted(packages - set(FLOORS))} a floor in FLOORS and docs/development.md"


def _tree(root: Path, files: dict[str, str]) -> Path:
    for rel, text in files.items():
        (root / rel).parent.mkdir(parents=True, exist_ok=True)
        (root / rel).write_text(text)
    return root


@pytest.mark.parametrize("statement", ["from high.mod import x", "import high.mod", "from high import mod",
                                       "import high"])
def test_the_checker_names_an_upward_import_even_inside_a_function(tmp_path, statement):
    root = _tree(tmp_path, {"low/__init__.py": "", "low/mod.py": f"def f():\n    {statement}\n",
                            "high/__init__.py": "", "high/mod.py": "import os\n"})
    found = violations(root, {"low": 0, "high": 1})
    assert len(found) == 1 and found[0].startswith(f"{Path('low/mod.py')}:2: low.mod (floor 0) imports high"), found


def test_the_checker_names_a_circle_and_its_lines(tmp_path):
    root = _tree(tmp_path, {"pkg/__init__.py": "", "pkg/a.py": "from pkg.b import x\n",
                            "pkg/b.py": "x = 1\n\n\ndef f():\n    from . import c\n", "pkg/c.py": "from .a import y\n"})
    found = violations(root, {"pkg": 0})
    assert len(found) == 1 and found[0].startswith("import circle: "), found
    for edge in (f"{Path('pkg/a.py')}:1: pkg.a imports pkg.b", f"{Path('pkg/b.py')}:5: pkg.b imports pkg.c",
                 f"{Path('pkg/c.py')}:1: pkg.c imports pkg.a"):
        assert edge in found[0], found


def test_the_checker_passes_a_tree_whose_imports_point_down(tmp_path):
    root = _tree(tmp_path, {"low/__init__.py": "", "low/mod.py": "import os\n", "high/__init__.py": "",
                            "high/mod.py": "from low import mod\nfrom . import other\n",
                            "high/other.py": "import low\n", "run.py": "import high.mod\n"})
    assert violations(root, {"low": 0, "high": 1, "run": 2}) == []
