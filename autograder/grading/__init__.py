"""Grading: the sandboxed runner, verdicts, reports, Gradescope results, nbgrader glue.

``grade_notebook(path)`` grades one notebook file exercise by exercise, each in
its own child process (``sandbox.run_isolated``), and returns a ``NotebookResult``;
``format_result`` and ``write_gradescope`` present it; ``release`` builds the
student release with nbgrader and the expected data.

The names below are imported on first use, so that ``course-il --help`` does not
import torch or nbgrader; the limits and ``GradingError`` come from
``autograder.limits``, below the checks and this package.
"""

from __future__ import annotations

import importlib
from typing import Any

from autograder.limits import DEFAULT_MEMORY_MB, DEFAULT_TIMEOUT, SAFE_PATH, GradingError

_LAZY = {name: f"autograder.grading.{module}" for module, names in {
    "runner": ("GRADER_ERROR", "REJECTED", "ReferenceFailed", "draw_salt", "ExerciseResult", "NotebookResult",
               "StaleExpectedError", "check_expected", "grade_notebook", "identify", "ungradable"),
    "reference": ("reference_outputs",),
    "sandbox": ("ProbeRun", "ProbeSpec", "run_isolated"),
    "report": ("format_result", "gradescope_results", "results_file_names", "write_gradescope"),
}.items() for name in names}

__all__ = ["DEFAULT_MEMORY_MB", "DEFAULT_TIMEOUT", "SAFE_PATH", "GradingError", *_LAZY]


def __getattr__(name: str) -> Any:
    if name in _LAZY:
        return getattr(importlib.import_module(_LAZY[name]), name)
    raise AttributeError(f"module 'autograder.grading' has no attribute {name!r}")
