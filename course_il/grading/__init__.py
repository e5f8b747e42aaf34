"""Grading: the sandboxed runner, verdicts, reports, Gradescope results, nbgrader glue.

``grade_notebook(path)`` grades one notebook file exercise by exercise, each in
its own child process (``sandbox``), and returns a ``NotebookResult``;
``report.format_result`` and ``report.write_gradescope`` present it;
``nbgrader`` builds the student release.
"""

from course_il.grading.report import format_result, gradescope_results, write_gradescope
from course_il.grading.runner import ExerciseResult, GradingError, NotebookResult, grade_notebook, identify
from course_il.grading.sandbox import DEFAULT_MEMORY_MB, DEFAULT_TIMEOUT, ProbeRun, run_probes

__all__ = [
    "DEFAULT_MEMORY_MB",
    "DEFAULT_TIMEOUT",
    "ExerciseResult",
    "GradingError",
    "NotebookResult",
    "ProbeRun",
    "format_result",
    "grade_notebook",
    "gradescope_results",
    "identify",
    "run_probes",
    "write_gradescope",
]
