"""The defaults and errors that the checks and the grading machinery both need.

This module sits below both floors of the grader: ``autograder.contract`` and
the checks read the default timeout here, ``autograder.grading`` (runner,
sandbox, zygote, batch, Gradescope) the limits and ``GradingError``; it imports
nothing of the kit, so neither floor has to import the other for them.
"""

from __future__ import annotations

import sys

DEFAULT_TIMEOUT = 60.0  # wall-clock seconds of an exercise whose contract entry gives no other (Exercise.timeout)
DEFAULT_MEMORY_MB = 3072  # address space per exercise; torch alone maps ~650 MB
# Python's -P (3.11+): the grader's helper processes do not put the working directory on sys.path, so a
# folder that holds another autograder/ or course_il/ (a course directory, a student's copy) is not imported.
SAFE_PATH: tuple[str, ...] = ("-P",) if sys.version_info >= (3, 11) else ()
# What every grading child and the reference process run with: torch's OpenMP threads busy-wait, so one thread,
# passive, on a shared 2-core machine; no display; the kit's fast profile; no hash salt, unbuffered output.
CHILD_ENV = {"OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "1", "OMP_WAIT_POLICY": "PASSIVE", "MPLBACKEND": "Agg",
             "COURSE_IL_FAST": "1", "PYTHONHASHSEED": "0", "PYTHONUNBUFFERED": "1", "TQDM_DISABLE": "1"}


class GradingError(Exception):
    """A file cannot be graded (no such file, not a notebook, unknown assignment)."""
