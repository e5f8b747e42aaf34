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


NOTEBOOKS: dict[str, tuple[Exercise, ...]] = {
    "01_behavior_cloning": (
        Exercise("01.mse_bc_loss", "01_behavior_cloning", ("mse_bc_loss",), 3, "test_mse_bc_loss",
                 "autograder.checks_01", "mse_bc_loss"),
        Exercise("01.fit", "01_behavior_cloning", ("fit",), 4, "test_fit",
                 "autograder.checks_01", "fit"),
        Exercise("01.bc_integration", "01_behavior_cloning", ("mse_bc_loss", "fit"), 3, "test_bc_integration",
                 "autograder.checks_01", "bc_integration", measured=7.0),
    ),
    "02_gaussian_mixtures": (
        Exercise("02.gmm_log_prob", "02_gaussian_mixtures", ("gmm_log_prob",), 4, "test_gmm_log_prob",
                 "autograder.checks_02", "gmm_log_prob"),
        Exercise("02.gmm_sample", "02_gaussian_mixtures", ("gmm_sample",), 3, "test_gmm_sample",
                 "autograder.checks_02", "gmm_sample"),
        Exercise("02.gmm_integration", "02_gaussian_mixtures", ("gmm_log_prob", "gmm_sample"), 3,
                 "test_gmm_integration", "autograder.checks_02", "gmm_integration", measured=13.0),
    ),
    "03_autoregressive": (
        Exercise("03.discretize", "03_autoregressive", ("discretize", "undiscretize"), 3, "test_discretize",
                 "autograder.checks_03", "discretize"),
        Exercise("03.ar_log_prob", "03_autoregressive", ("ar_log_prob",), 4, "test_ar_log_prob",
                 "autograder.checks_03", "ar_log_prob"),
        Exercise("03.ar_sample", "03_autoregressive", ("ar_sample",), 4, "test_ar_sample",
                 "autograder.checks_03", "ar_sample"),
        Exercise("03.ar_integration", "03_autoregressive", ("discretize", "undiscretize", "ar_log_prob", "ar_sample"),
                 3, "test_ar_integration", "autograder.checks_03", "ar_integration", measured=12.0),
    ),
    "04_diffusion": tuple(
        Exercise(f"04.{check}", "04_diffusion", functions, points, f"test_{check}", "autograder.checks_04", check,
                 **limits)
        for check, functions, points, limits in (
            ("cosine_beta_schedule", ("cosine_beta_schedule",), 2, {}),
            ("q_sample", ("q_sample",), 2, {}),
            ("diffusion_loss", ("diffusion_loss",), 3, {}),
            ("ddpm_step", ("ddpm_step",), 3, {}),
            ("ddpm_sample", ("ddpm_sample",), 3, {}),
            ("ddim_sample", ("ddim_sample",), 3, {}),
            # trains a diffusion policy: 27 s at load 3 from the zygote, 47 s in a fresh interpreter at load 5 (it
            # once timed out at 60 s, a correct solution); as long as an nbgrader test cell may run
            ("diffusion_integration", ("cosine_beta_schedule", "diffusion_loss", "ddpm_sample"), 4,
             {"timeout": 120.0, "measured": 47.0}),
        )
    ),
    "05_covariate_shift": (
        Exercise("05.state_visitation", "05_covariate_shift", ("state_visitation",), 3, "test_state_visitation",
                 "autograder.checks_05", "state_visitation"),
        Exercise("05.expected_mistakes", "05_covariate_shift", ("expected_mistakes",), 4, "test_expected_mistakes",
                 "autograder.checks_05", "expected_mistakes"),
    ),
    "06_dagger": (
        Exercise("06.dagger", "06_dagger", ("dagger",), 5, "test_dagger", "autograder.checks_06", "dagger"),
        Exercise("06.hg_dagger", "06_dagger", ("hg_dagger",), 4, "test_hg_dagger", "autograder.checks_06", "hg_dagger"),
        Exercise("06.dagger_integration", "06_dagger", ("dagger",), 3, "test_dagger_integration",
                 "autograder.checks_06", "dagger_integration"),
    ),
    "07_pusht": tuple(
        Exercise(f"07.{check}", "07_pusht", functions, points, f"test_{check}", module, check)
        for check, functions, points, module in (
            ("chunk_demos", ("chunk_demos",), 3, "autograder.checks_07"),
            ("receding_horizon_step", ("receding_horizon_step",), 3, "autograder.checks_07"),
            ("chunk_integration", ("chunk_demos", "receding_horizon_step"), 2, "autograder.checks_07"),
            # flow matching: its checks sit beside the chunks' (autograder/checks_07_flow.py)
            ("flow_matching_loss", ("flow_matching_loss",), 3, "autograder.checks_07_flow"),
            ("flow_sample", ("flow_sample",), 3, "autograder.checks_07_flow"),
        )
    ),
}


def exercises(notebook: str | None = None) -> list[Exercise]:
    """All exercises, or those of one notebook (by stem, e.g. ``01_behavior_cloning``)."""
    if notebook is None:
        return [ex for group in NOTEBOOKS.values() for ex in group]
    if notebook not in NOTEBOOKS:
        raise KeyError(f"no graded notebook {notebook!r}; graded notebooks: {', '.join(NOTEBOOKS)}")
    return list(NOTEBOOKS[notebook])


def get(exercise_id: str) -> Exercise:
    """The exercise with this id (``01.fit``)."""
    for ex in exercises():
        if ex.id == exercise_id:
            return ex
    raise KeyError(f"no exercise {exercise_id!r}; exercises: {', '.join(e.id for e in exercises())}")


def total_points(notebook: str) -> float:
    return float(sum(ex.points for ex in exercises(notebook)))

