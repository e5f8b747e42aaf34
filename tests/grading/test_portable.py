"""Self-grading on a platform without ``fork`` or ``resource`` (Windows): each exercise runs in a spawned
``python -m autograder.grading.child``, with its time limit and without memory limits, and the grader says so
in one line. Forced here on Linux, with ``COURSE_IL_NO_FORK=1`` or without ``os.fork``."""

from __future__ import annotations

import os
import sys
import time
from pathlib import Path

import pytest

from autograder.grading import grade_notebook, sandbox
from wrong.build import RELEASE_01, SOLUTION_01, replace_cells

NOTE = "each exercise runs in a spawned Python process, with its time limit but without memory limits"


def _outcome(path: Path) -> list[tuple[str, float, str, str, str]]:
    return [(r.exercise.id, r.score, r.status, r.summary, r.message) for r in grade_notebook(path).results]


@pytest.fixture
def portable(monkeypatch):
    """Force the portable path (``COURSE_IL_NO_FORK=1``); the supervised path must not run while it is on."""
    monkeypatch.setenv("COURSE_IL_NO_FORK", "1")
    monkeypatch.setattr(sandbox, "_said_portable", False)

    real = sandbox._run_supervised

    def supervised(*args, **kwargs):
        assert sandbox.portable_reason() is None, "the supervised path ran on the portable path"
        return real(*args, **kwargs)

    monkeypatch.setattr(sandbox, "_run_supervised", supervised)
    return monkeypatch


def test_why_the_portable_path(monkeypatch) -> None:
    monkeypatch.delenv("COURSE_IL_NO_FORK", raising=False)
    assert sandbox.portable_reason() is None  # Linux: the supervised path
    monkeypatch.setenv("COURSE_IL_NO_FORK", "1")
    assert sandbox.portable_reason() == "COURSE_IL_NO_FORK=1"
    monkeypatch.delenv("COURSE_IL_NO_FORK")
    monkeypatch.setitem(sys.modules, "resource", None)  # `import resource` raises ImportError
    assert sandbox.portable_reason() == "this platform has no resource limits"
    monkeypatch.delattr(os, "fork")
    assert sandbox.portable_reason() == "this platform has no fork"


def test_the_solution_and_the_stubs_get_the_same_grades_without_fork(portable, capfd) -> None:
    portable.delenv("COURSE_IL_NO_FORK")
    supervised = {path: _outcome(path) for path in (SOLUTION_01, RELEASE_01)}
    assert [r[1] for r in supervised[SOLUTION_01]] == [3, 4, 3] and [r[1] for r in supervised[RELEASE_01]] == [0, 0, 0]
    capfd.readouterr()

    portable.setenv("COURSE_IL_NO_FORK", "1")
    assert _outcome(SOLUTION_01) == supervised[SOLUTION_01]
    portable.delenv("COURSE_IL_NO_FORK")
    portable.delattr(os, "fork")  # what Windows is like
    assert _outcome(RELEASE_01) == supervised[RELEASE_01]
    err = capfd.readouterr().err
    assert err.count(NOTE) == 1 and f"note: COURSE_IL_NO_FORK=1: {NOTE}" in err  # one line, once per process


def test_a_hung_exercise_still_stops_at_its_timeout(portable, tmp_path: Path) -> None:
    nb = replace_cells(RELEASE_01, tmp_path / "01_behavior_cloning.ipynb",
                       {"mse_bc_loss": "import time\ndef mse_bc_loss(policy, obs, act):\n    while True:\n"
                                       "        time.sleep(0.05)\n"})
    t0 = time.monotonic()
    r = grade_notebook(nb, timeout=8, exercise_ids=["01.mse_bc_loss"]).results[0]
    assert (r.status, r.summary, r.score) == ("timeout", "timeout after 8s", 0.0)
    assert time.monotonic() - t0 < 30


def test_the_instructors_path_needs_the_supervisor(portable) -> None:
    problem = sandbox.isolation_problem()
    assert problem is not None and "COURSE_IL_NO_FORK=1" in problem
