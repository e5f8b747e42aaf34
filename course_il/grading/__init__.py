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
from typing import Any

DEFAULT_TIMEOUT = 60.0  # wall-clock seconds per exercise
DEFAULT_MEMORY_MB = 3072  # address space per exercise; torch alone maps ~650 MB

_LAZY = {
    "GRADER_ERROR": "course_il.grading.runner",
    "ExerciseResult": "course_il.grading.runner",
    "GradingError": "course_il.grading.runner",
    "NotebookResult": "course_il.grading.runner",
    "StaleExpectedError": "course_il.grading.runner",
    "check_expected": "course_il.grading.runner",
    "grade_notebook": "course_il.grading.runner",
    "identify": "course_il.grading.runner",
    "ungradable": "course_il.grading.runner",
    "ProbeRun": "course_il.grading.sandbox",
    "run_probes": "course_il.grading.sandbox",
    "format_result": "course_il.grading.report",
    "gradescope_results": "course_il.grading.report",
    "results_file_names": "course_il.grading.report",
    "write_gradescope": "course_il.grading.report",
}

__all__ = ["DEFAULT_MEMORY_MB", "DEFAULT_TIMEOUT", *_LAZY]


def __getattr__(name: str) -> Any:
    if name in _LAZY:
        return getattr(importlib.import_module(_LAZY[name]), name)
    raise AttributeError(f"module 'course_il.grading' has no attribute {name!r}")
