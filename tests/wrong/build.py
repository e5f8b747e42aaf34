"""Make modified copies of a notebook for tests: replace the source of cells by grade_id; and ``Wrong``,
the one type of a wrong-answer corpus entry (``tests/wrong/corpus_*.py``), with the corpora's makers of
entries (``written``: a cell written out whole; ``edited``: edits of the reference cell; ``edit``)."""

from __future__ import annotations

import copy
import json
from collections.abc import Callable
from dataclasses import dataclass
from functools import cache
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
SOLUTION_01 = ROOT / "solutions" / "01_behavior_cloning.ipynb"
RELEASE_01 = ROOT / "notebooks" / "01_behavior_cloning.ipynb"


def replace_cells(source: Path, dest: Path, cells: dict[str, str]) -> Path:
    """Copy the notebook ``source`` to ``dest`` with the code of each cell in ``cells`` (grade_id -> code) replaced."""
    nb = json.loads(Path(source).read_text(encoding="utf-8"))
    nb = copy.deepcopy(nb)
    missing = set(cells)
    for cell in nb["cells"]:
        grade_id = cell.get("metadata", {}).get("nbgrader", {}).get("grade_id")
        if grade_id in cells:
            cell["source"] = cells[grade_id]
            missing.discard(grade_id)
    if missing:
        raise KeyError(f"{source} has no cells {sorted(missing)}")
    dest.parent.mkdir(parents=True, exist_ok=True)
    dest.write_text(json.dumps(nb, indent=1), encoding="utf-8")
    return dest


def solution_sources(source: Path = SOLUTION_01) -> dict[str, str]:
    """grade_id -> code of the solution cells, without the BEGIN/END SOLUTION markers (what a student would write)."""
    nb = json.loads(Path(source).read_text(encoding="utf-8"))
    out = {}
    for cell in nb["cells"]:
        nbg = cell.get("metadata", {}).get("nbgrader", {})
        if nbg.get("solution") and cell["cell_type"] == "code":
            src = "".join(cell["source"])
            out[nbg["grade_id"]] = "\n".join(l for l in src.split("\n") if "### BEGIN SOLUTION" not in l and "### END SOLUTION" not in l)
    return out


def apply_edits(name: str, cell: str, reference: str, edits: tuple[tuple[str, str], ...]) -> str:
    """The source of wrong answer ``name``: the reference source of ``cell`` with each ``(old, new)`` edit
    applied in turn; ``KeyError`` when an edit no longer finds its text (the solution changed)."""
    src = reference
    for old, new in edits:
        if old not in src:
            raise KeyError(f"wrong answer {name}: {old!r} is not in the reference cell {cell!r}")
        src = src.replace(old, new)
    return src


def solved_release(dest: Path) -> Path:
    """The student release with the solutions pasted into its exercise cells: a perfect submission."""
    return replace_cells(RELEASE_01, dest, solution_sources())


def solution_path(notebook: str) -> Path:
    """``solutions/<notebook>.ipynb`` (not read here: module-level code must not read ``solutions/``)."""
    return ROOT / "solutions" / f"{notebook}.ipynb"


@cache
def _reference_cells(solution: Path) -> dict[str, str]:
    return solution_sources(solution)


@dataclass(frozen=True)
class Wrong:
    """One typical wrong answer: the code of cell ``cell`` (its grade_id), which check ``check`` must reject with
    a message that contains ``says`` (case-insensitive), so an answer rejected for the wrong reason fails its test.

    The code is either written out whole (``code``) or the reference cell of ``solution`` with ``edits``, (old,
    new) replacements that must each match, applied when ``source`` is first read (inside a test, never at import).
    """

    name: str
    cell: str
    check: str
    says: str
    code: str = ""
    edits: tuple[tuple[str, str], ...] = ()
    solution: Path | None = None

    @property
    def source(self) -> str:
        if self.solution is None:
            return self.code
        return apply_edits(self.name, self.cell, _reference_cells(self.solution)[self.cell], self.edits)


def edit(src: str, **replace: str) -> str:
    """``src`` with each ``old=new`` replacement applied in turn; ``__`` in a keyword stands for a space (``**{...}``
    takes any text); an ``old`` that is not found is a corpus out of date with its reference source."""
    for old, new in replace.items():
        old = old.replace("__", " ")
        assert old in src, old
        src = src.replace(old, new)
    return src


def written(cell: str, signature: str, check: str | None = None, prefix: str = "") -> Callable[[str, str, str], Wrong]:
    """The maker of a corpus's wrong answers to ``cell`` written out whole: ``make(name, says, body)`` is the
    ``Wrong`` named ``prefix + name`` whose code is ``signature + body``, which ``check`` (by default the cell's own
    check, of the same name) must reject with a message that says ``says``."""

    def make(name: str, says: str, body: str) -> Wrong:
        return Wrong(prefix + name, cell, check or cell, says, signature + body)

    return make


def edited(solution: Path) -> Callable[..., Wrong]:
    """The maker of a corpus's wrong answers edited into the reference cells of ``solution``:
    ``make(name, cell, says, *edits, check=None)`` is the ``Wrong`` that applies the ``(old, new)`` edits to cell
    ``cell``, which ``check`` (by default the cell's own) must reject with a message that says ``says``."""

    def make(name: str, cell: str, says: str, *edits: tuple[str, str], check: str | None = None) -> Wrong:
        return Wrong(name, cell, check or cell, says, edits=tuple(edits), solution=solution)

    return make


def judge(corpus, check: str, functions, case: str) -> None:
    """Probe and judge the check ``check`` of ``corpus`` (a ``wrong.corpus_*`` module) as the grader does, on
    ``functions`` (name -> function: a loaded notebook, or a dict), with the stored expected data where the
    check uses it; ``AssertionError`` with the check's message when it fails."""
    from autograder.core import expected_for

    spec = corpus.CHECKS[check]
    data = spec.probe(*(functions[f] for f in spec.functions), hidden=case == "hidden")
    expected = expected_for(corpus.NOTEBOOK, check, case) if spec.uses_expected else None
    spec.judge(data, expected, case == "hidden")
