"""Grading: the sandboxed runner, verdicts, reports, Gradescope results, nbgrader glue.

``grade_notebook(path)`` grades one notebook file exercise by exercise, each in
its own child process (``sandbox``), and returns a ``NotebookResult``;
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

_LAZY = {
    "GRADER_ERROR": "autograder.grading.runner",
    "REJECTED": "autograder.grading.runner",
    "ReferenceFailed": "autograder.grading.runner",
    "draw_salt": "autograder.grading.runner",
    "reference_outputs": "autograder.grading.reference",
    "ExerciseResult": "autograder.grading.runner",
    "NotebookResult": "autograder.grading.runner",
    "StaleExpectedError": "autograder.grading.runner",
    "check_expected": "autograder.grading.runner",
    "grade_notebook": "autograder.grading.runner",
    "identify": "autograder.grading.runner",
    "ungradable": "autograder.grading.runner",
    "ProbeRun": "autograder.grading.sandbox",
    "run_probes": "autograder.grading.sandbox",
    "format_result": "autograder.grading.report",
    "gradescope_results": "autograder.grading.report",
    "results_file_names": "autograder.grading.report",
    "write_gradescope": "autograder.grading.report",
}

__all__ = ["DEFAULT_MEMORY_MB", "DEFAULT_TIMEOUT", "SAFE_PATH", "GradingError", *_LAZY]


def __getattr__(name: str) -> Any:
    if name in _LAZY:
        return getattr(importlib.import_module(_LAZY[name]), name)
    raise AttributeError(f"module 'autograder.grading' has no attribute {name!r}")
