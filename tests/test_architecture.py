"""The import rules of docs/architecture.md, checked on the source: every ``import`` of ``course_il`` and
``autograder``, at any depth (inside functions too), read with ``ast``.

- the library never imports the grader (``course_il`` -> ``autograder``);
- the checks (``autograder.core``, ``autograder.contract``, ``autograder.checks_NN``) and the shared limits
  (``autograder.limits``) never import the grading machinery (``autograder.grading``) or the commands;
- the grading machinery never imports the commands, and ``autograder.limits`` imports nothing of the kit;
- no module imports another that imports it back, directly or through others.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("course_il", "autograder")

# (modules, what they must never import): prefixes of dotted names; the line of docs/architecture.md
FORBIDDEN = (
    (("course_il",), ("autograder",)),
    (("autograder.core", "autograder.contract", "autograder.checks_", "autograder.limits"),
     ("autograder.grading", "autograder.commands", "autograder.cli")),
    (("autograder.grading",), ("autograder.commands", "autograder.cli")),
    (("autograder.limits",), ("autograder", "course_il")),
)


def _matches(name: str, prefix: str) -> bool:
    return name == prefix or name.startswith(prefix if prefix.endswith("_") else prefix + ".")


def modules(root: Path, packages: tuple[str, ...] = PACKAGES) -> dict[str, Path]:
    """Dotted module name -> file, for every .py below ``root/<package>``."""
    found = {}
    for package in packages:
        for path in sorted((root / package).rglob("*.py")):
            parts = list(path.relative_to(root).with_suffix("").parts)
            if parts[-1] == "__init__":
                parts = parts[:-1]
            found[".".join(parts)] = path
    return found


def import_graph(root: Path, packages: tuple[str, ...] = PACKAGES) -> dict[str, dict[str, int]]:
    """module -> {module of the same packages it imports: line of the first such import}.

    ``import a.b`` and ``from a import b`` (b a module) name ``a.b``; ``from a.b import name`` names ``a.b``;
    relative imports are resolved. A package's own ``__init__`` is not counted as imported by its modules.
    """
    mods = modules(root, packages)
    graph: dict[str, dict[str, int]] = {}
    for name, path in mods.items():
        tree = ast.parse(path.read_text(encoding="utf-8"), filename=str(path))
        here = name.split(".") if path.name == "__init__.py" else name.split(".")[:-1]
        edges: dict[str, int] = {}
        for node in ast.walk(tree):
            targets: list[str] = []
            if isinstance(node, ast.Import):
                targets = [alias.name for alias in node.names]
            elif isinstance(node, ast.ImportFrom):
                if node.level:
                    base = here[:len(here) - node.level + 1]
                    source = ".".join(base + ([node.module] if node.module else []))
                else:
                    source = node.module or ""
                targets = [f"{source}.{alias.name}" if f"{source}.{alias.name}" in mods else source
                           for alias in node.names]
            for target in targets:
                while target and target not in mods:  # import a.b.c where only a.b is ours: a.b
                    target = target.rpartition(".")[0]
                if target and target != name:
                    edges.setdefault(target, node.lineno)
        graph[name] = edges
    return graph


def forbidden_imports(graph: dict[str, dict[str, int]], rules=FORBIDDEN) -> list[str]:
    """``module:line imports target`` for every import a rule forbids."""
    found = []
    for sources, targets in rules:
        for module, edges in graph.items():
            if not any(_matches(module, s) for s in sources):
                continue
            for target, line in edges.items():
                if any(_matches(target, t) for t in targets):
                    found.append(f"{module}:{line} imports {target}")
    return sorted(found)


def import_cycles(graph: dict[str, dict[str, int]]) -> list[list[str]]:
    """One cycle (a -> b -> ... -> a) for every strongly connected group of modules that import each other."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    groups: list[set[str]] = []

    def visit(v: str) -> None:  # Tarjan
        index[v] = low[v] = len(index)
        stack.append(v)
        on_stack.add(v)
        for w in graph.get(v, {}):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on_stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            group = set()
            while True:
                w = stack.pop()
                on_stack.discard(w)
                group.add(w)
                if w == v:
                    break
            if len(group) > 1:
                groups.append(group)

    for v in sorted(graph):
        if v not in index:
            visit(v)
    cycles = []
    for group in groups:  # a path that goes round, inside the group, from its first module back to it
        start = min(group)
        path, seen = [start], {start}
        while True:
            nxt = sorted(w for w in graph[path[-1]] if w in group)
            back = [w for w in nxt if w == start]
            if back and len(path) > 1:
                cycles.append([*path, start])
                break
            fresh = [w for w in nxt if w not in seen]
            step = fresh[0] if fresh else nxt[0]
            if step in seen:  # closes on a module after the first: report that loop
                cycles.append([*path[path.index(step):], step])
                break
            path.append(step)
            seen.add(step)
    return sorted(cycles)


def _describe(cycle: list[str], graph: dict[str, dict[str, int]]) -> str:
    return " -> ".join(f"{a} (line {graph[a][b]})" for a, b in zip(cycle, cycle[1:])) + f" -> {cycle[-1]}"


# ------------------------------------------------------------------ the kit


@pytest.fixture(scope="module")
def graph() -> dict[str, dict[str, int]]:
    return import_graph(ROOT)


def test_the_graph_sees_imports_at_every_depth(graph) -> None:
    # module level, inside a function, and a package's own submodule
    assert "autograder.contract" in graph["autograder.grading.runner"]
    assert "autograder.grading.child" in graph["autograder.grading.supervisor"]  # inside _worker
    assert "course_il.exercises" in graph["autograder.grading.child"]  # inside a function
    assert "autograder.grading.batch" in graph["autograder.commands.grade"]  # inside run


def test_nothing_imports_what_the_architecture_forbids(graph) -> None:
    assert forbidden_imports(graph) == []


def test_no_import_cycles(graph) -> None:
    cycles = import_cycles(graph)
    assert not cycles, "import cycles:\n" + "\n".join(_describe(c, graph) for c in cycles)


def test_the_grading_options_are_declared_once() -> None:
    # every grading front end declares --timeout, --memory-mb, ... through autograder.grading.options.add_option
    from autograder.grading.options import OPTIONS

    flags = {flag for names, _ in OPTIONS.values() for flag in names}
    declared = []
    for name, path in modules(ROOT).items():
        if name == "autograder.grading.options" or not name.startswith("autograder"):  # the library's own --jobs
            continue
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            if isinstance(node, ast.Call) and getattr(node.func, "attr", "") in ("add_argument", "addoption"):
                declared += [f"{name}:{node.lineno} {a.value}" for a in node.args
                             if isinstance(a, ast.Constant) and a.value in flags]
    assert declared == []


def test_the_docs_state_the_rule_the_test_checks() -> None:
    text = (ROOT / "docs" / "architecture.md").read_text(encoding="utf-8")
    rule = next(line for line in text.splitlines() if line.startswith("Never imported"))
    for sources, targets in FORBIDDEN:
        for name in (*sources, *targets):
            assert f"`{name.rstrip('_')}" in rule, (name, rule)


# ------------------------------------------------------------------ the checker itself can fail


def _package(root: Path, files: dict[str, str]) -> Path:
    for rel, text in files.items():
        path = root / rel
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(text, encoding="utf-8")
    return root


def test_the_checker_reports_a_cycle_through_a_function_level_import(tmp_path: Path) -> None:
    root = _package(tmp_path, {
        "lib/__init__.py": "",
        "lib/a.py": "from lib import b\n",
        "lib/b.py": "import os\n\ndef f():\n    from .c import g\n    return g\n",
        "lib/c.py": "def g():\n    import lib.a\n",
        "lib/d.py": "from lib.a import something\n",  # into the cycle, not part of it
    })
    graph = import_graph(root, ("lib",))
    assert graph["lib.b"] == {"lib.c": 4}
    cycles = import_cycles(graph)
    assert cycles == [["lib.a", "lib.b", "lib.c", "lib.a"]]
    assert _describe(cycles[0], graph) == "lib.a (line 1) -> lib.b (line 4) -> lib.c (line 2) -> lib.a"


def test_the_checker_reports_a_forbidden_import(tmp_path: Path) -> None:
    root = _package(tmp_path, {
        "course_il/__init__.py": "",
        "course_il/tool.py": "def run():\n    from autograder.grading import runner\n",
        "autograder/__init__.py": "",
        "autograder/core.py": "",
        "autograder/checks_01.py": "from autograder import core\nfrom autograder.grading.runner import GradingError\n",
        "autograder/grading/__init__.py": "",
        "autograder/grading/runner.py": "from autograder import core\nimport course_il.tool\n",
    })
    graph = import_graph(root)
    assert forbidden_imports(graph) == [
        "autograder.checks_01:2 imports autograder.grading.runner",
        "course_il.tool:2 imports autograder.grading.runner",
    ]
    assert import_cycles(graph) == [["autograder.grading.runner", "course_il.tool", "autograder.grading.runner"]]


def test_the_checker_accepts_a_tree_without_cycles(tmp_path: Path) -> None:
    root = _package(tmp_path, {
        "lib/__init__.py": "from lib.a import f\n",  # a package that re-exports its module: no cycle
        "lib/a.py": "from . import b\n\ndef f():\n    from lib.b import g\n",
        "lib/b.py": "import json\n",
    })
    graph = import_graph(root, ("lib",))
    assert graph == {"lib": {"lib.a": 1}, "lib.a": {"lib.b": 1}, "lib.b": {}}
    assert import_cycles(graph) == []


# ------------------------------------------------------------------ notebooks and their helpers

NOTEBOOK_FORBIDDEN = ("course_il.experiments", "course_il.reproduce")
"""what a notebook never imports: the experiments and the main job are the kit's consumers, not its API"""


def notebook_imports(path: Path) -> list[tuple[int, int, str]]:
    """(cell index, line, dotted name) of every import of ``course_il`` in a notebook's code cells, at any depth.

    ``from a import b`` names ``a.b``; lines of IPython magics (``%``, ``!``) are blanked before parsing."""
    import json

    cells = json.loads(path.read_text(encoding="utf-8"))["cells"]
    found = []
    for i, cell in enumerate(cells):
        if cell["cell_type"] != "code":
            continue
        source = "".join(cell["source"])
        lines = ["" if line.lstrip().startswith(("%", "!")) else line for line in source.splitlines()]
        for node in ast.walk(ast.parse("\n".join(lines), filename=f"{path.name}[{i}]")):
            if isinstance(node, ast.Import):
                names = [alias.name for alias in node.names]
            elif isinstance(node, ast.ImportFrom) and node.module:
                names = [f"{node.module}.{alias.name}" for alias in node.names]
            else:
                continue
            found += [(i, node.lineno, name) for name in names if _matches(name, "course_il")]
    return found


def test_notebooks_import_the_kits_public_modules_not_the_experiments() -> None:
    notebooks = sorted((ROOT / "solutions").glob("*.ipynb"))
    assert len(notebooks) >= 9, notebooks
    bad = [f"{nb.name} cell {cell} line {line}: {name}" for nb in notebooks
           for cell, line, name in notebook_imports(nb) if any(_matches(name, f) for f in NOTEBOOK_FORBIDDEN)]
    assert bad == [], "notebooks import the experiments or the main job:\n" + "\n".join(bad)


def test_the_experiment_modules_define_no_plot_helpers() -> None:
    # what a notebook draws lives in course_il.viz; an experiment module imports it from there
    found = [f"{name}:{node.lineno} {node.name}" for name, path in modules(ROOT, ("course_il",)).items()
             if name.startswith("course_il.experiments")
             for node in ast.walk(ast.parse(path.read_text(encoding="utf-8")))
             if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)) and node.name.startswith("plot_")]
    assert found == []


def test_the_notebook_checker_sees_imports_in_any_form(tmp_path: Path) -> None:
    import json

    cells = [{"cell_type": "markdown", "source": ["from course_il.experiments import gmm\n"]},
             {"cell_type": "code", "source": ["%matplotlib inline\n", "import numpy as np\n",
                                              "from course_il.experiments import autoregressive as ar\n"]},
             {"cell_type": "code", "source": ["def f():\n", "    import course_il.reproduce\n",
                                              "    from course_il.viz import plot_trajectories\n"]}]
    path = tmp_path / "nb.ipynb"
    path.write_text(json.dumps({"cells": cells}), encoding="utf-8")
    assert notebook_imports(path) == [(1, 3, "course_il.experiments.autoregressive"), (2, 2, "course_il.reproduce"),
                                      (2, 3, "course_il.viz.plot_trajectories")]
