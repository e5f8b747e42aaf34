"""The exercise contract: which notebook asks for which functions, for how many points.

One ``Exercise`` per nbgrader autograder-test cell. Its ``points`` equal that
cell's points in ``solutions/`` (a test asserts it), so ``course-il grade`` and
``nbgrader autograde`` hand out the same points. An exercise is all-or-nothing,
like an nbgrader test cell: its visible and (for grading) hidden cases must all
pass. ``course-il grade --list`` prints this table (``autograder.commands.grade``); ``docs/exercises.md``
documents the signatures.
"""

from __future__ import annotations

import importlib
from dataclasses import dataclass
from types import ModuleType

from autograder.core import Check
from autograder.limits import DEFAULT_TIMEOUT

TIMEOUT_FACTOR = 2.5
"""an exercise's timeout is at least this many times its ``measured`` seconds (themselves measured under load
4-5, about 1.7 times the time at load 3 forked from the zygote: 2.5 x that is over 4 x the time on a quiet machine)"""
GRADESCOPE_FLOOR = 2.0
"""the Gradescope bundle never lowers a timeout below this many times ``measured``"""
MEASURED_UNIT = 6.0
"""``measured`` of an exercise that trains nothing: under half a second forked from the grader's zygote, 1.3-5.7 s
in a fresh interpreter under load 4-5 (``COURSE_IL_GRADE_ZYGOTE=0``: torch imported inside the timeout)"""


@dataclass(frozen=True)
class Exercise:
    """One graded exercise.

    ``id`` (``01.mse_bc_loss``), ``notebook`` (stem of the notebook file and name
    of its nbgrader assignment), ``functions`` (what the student writes, in the
    order the check takes them), ``points``, ``grade_id`` (of the nbgrader test
    cell), ``checks`` (module) and ``check`` (key into its ``CHECKS``).

    ``timeout``: the wall-clock seconds ``course-il grade`` gives it when no
    ``--timeout`` is given. ``measured``: the seconds the solution's grading of this
    exercise took in a fresh interpreter (``COURSE_IL_GRADE_ZYGOTE=0``, so the torch import,
    loading the notebook and the integration checks' demonstrations count) on a shared
    two-core machine at load 4-5, rounded up (2026-12-15; docs/exercises.md says how to
    measure again after changing what a check does).
    """

    id: str
    notebook: str
    functions: tuple[str, ...]
    points: float
    grade_id: str
    checks: str
    check: str
    timeout: float = DEFAULT_TIMEOUT
    measured: float = MEASURED_UNIT

    @property
    def function(self) -> str:
        """The function name(s) as one string: ``fit`` or ``mse_bc_loss + fit``."""
        return " + ".join(self.functions)

    def module(self) -> ModuleType:
        return importlib.import_module(self.checks)

    def get_check(self) -> Check:
        return self.module().CHECKS[self.check]

    @property
    def cases(self) -> tuple[str, ...]:
        """``visible`` (the notebook's own test) and, where there is one, ``hidden``."""
        return self.get_check().cases


CHECK_MODULES = ("autograder.checks_01", "autograder.checks_02", "autograder.checks_03", "autograder.checks_04",
                 "autograder.checks_05", "autograder.checks_06", "autograder.checks_07", "autograder.checks_07_flow")
"""the checks modules, in the order of the table; a notebook's exercises are its modules' ``CHECKS``, in order
(07's flow-matching checks sit beside the chunks', in ``checks_07_flow``)"""


def _derive() -> dict[str, tuple[Exercise, ...]]:
    """The exercises of every notebook, one per check of its modules' ``CHECKS``: its functions, points,
    timeout and measured seconds are the check's own (``core.Check``); ids and cell names follow the check."""
    notebooks: dict[str, list[Exercise]] = {}
    for name in CHECK_MODULES:
        module = importlib.import_module(name)
        for key, check in module.CHECKS.items():
            notebooks.setdefault(module.NOTEBOOK, []).append(Exercise(
                f"{module.NOTEBOOK[:2]}.{key}", module.NOTEBOOK, check.functions, check.points, f"test_{key}", name,
                key, timeout=check.timeout or DEFAULT_TIMEOUT, measured=check.measured or MEASURED_UNIT))
    return {notebook: tuple(group) for notebook, group in notebooks.items()}


def __getattr__(name: str) -> object:
    """``NOTEBOOKS`` (notebook stem -> its exercises), derived from the checks modules when first asked for:
    importing the contract imports no checks module (nor torch)."""
    if name == "NOTEBOOKS":
        globals()["NOTEBOOKS"] = _derive()
        return globals()["NOTEBOOKS"]
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def _notebooks() -> dict[str, tuple[Exercise, ...]]:
    return globals()["NOTEBOOKS"] if "NOTEBOOKS" in globals() else __getattr__("NOTEBOOKS")  # type: ignore[return-value]


def exercises(notebook: str | None = None) -> list[Exercise]:
    """All exercises, or those of one notebook (by stem, e.g. ``01_behavior_cloning``)."""
    notebooks = _notebooks()
    if notebook is None:
        return [ex for group in notebooks.values() for ex in group]
    if notebook not in notebooks:
        raise KeyError(f"no graded notebook {notebook!r}; graded notebooks: {', '.join(notebooks)}")
    return list(notebooks[notebook])


def get(exercise_id: str) -> Exercise:
    """The exercise with this id (``01.fit``)."""
    for ex in exercises():
        if ex.id == exercise_id:
            return ex
    raise KeyError(f"no exercise {exercise_id!r}; exercises: {', '.join(e.id for e in exercises())}")


def total_points(notebook: str) -> float:
    return float(sum(ex.points for ex in exercises(notebook)))

