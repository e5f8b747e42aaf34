"""Grading: the sandboxed runner, verdicts, reports, Gradescope results, nbgrader glue.

``grade_notebook(path)`` grades one notebook file exercise by exercise, each in
its own child process (``sandbox``), and returns a ``NotebookResult``;
``format_result`` and ``write_gradescope`` present it; ``release`` builds the
student release with nbgrader and the expected data.

The names below are imported on first use, so that ``course-il --help`` (which
reads the defaults) does not import torch or nbgrader.
"""

from __future__ import annotations

import importlib
import sys
from typing import Any

DEFAULT_TIMEOUT = 60.0  # wall-clock seconds of an exercise whose contract entry gives no other (Exercise.timeout)
# Python's -P (3.11+): the grader's helper processes do not put the working directory on sys.path, so a
# folder that holds another autograder/ or course_il/ (a course directory, a student's copy) is not imported.
SAFE_PATH: tuple[str, ...] = ("-P",) if sys.version_info >= (3, 11) else ()
DEFAULT_MEMORY_MB = 3072  # address space per exercise; torch alone maps ~650 MB

_LAZY = {
    "GRADER_ERROR": "autograder.grading.runner",
    "REJECTED": "autograder.grading.runner",
    "ReferenceFailed": "autograder.grading.runner",
    "draw_salt": "autograder.grading.runner",
    "reference_outputs": "autograder.grading.reference",
    "ExerciseResult": "autograder.grading.runner",
    "GradingError": "autograder.grading.runner",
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

__all__ = ["DEFAULT_MEMORY_MB", "DEFAULT_TIMEOUT", "SAFE_PATH", *_LAZY]


def __getattr__(name: str) -> Any:
    if name in _LAZY:
        return getattr(importlib.import_module(_LAZY[name]), name)
    raise AttributeError(f"module 'autograder.grading' has no attribute {name!r}")
