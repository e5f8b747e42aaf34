"""What ``course-il grade`` prints for an exercise not done yet: ``not done``, and where to write it.

In a notebook the check cell sits under the exercise, so ``ExerciseNotDone``
says "write it in the exercise cell above"; in a terminal (the grade report,
the pytest front end, Gradescope's page) the heading says ``not done`` (not
``error``) and the message names the notebook file and the function to write.
"""

from __future__ import annotations

from pathlib import Path

from autograder import contract
from autograder.core import in_terminal
from autograder.grading.report import format_result, gradescope_results
from autograder.grading.runner import ExerciseResult, NotebookResult
from course_il.exercises import ExerciseNotDone


def _not_done(exercise_id: str, stubs: list[str]) -> ExerciseResult:
    message = str(ExerciseNotDone(stubs))
    return ExerciseResult(contract.get(exercise_id), 0.0, "error", f"not done: {message}", message)


def _result() -> NotebookResult:
    return NotebookResult(Path("04_diffusion.ipynb"), "04_diffusion",
                          [_not_done("04.q_sample", ["q_sample"]),
                           _not_done("04.diffusion_integration", ["diffusion_loss", "ddpm_sample"])])


def test_the_report_says_not_done_and_where_to_write_it() -> None:
    text = format_result(_result())
    assert "cell above" not in text and "cells above" not in text, text
    assert "--- 04.q_sample (q_sample): not done" in text, text
    assert "): error" not in text, text
    assert "write it in 04_diffusion.ipynb, in the exercise cell that defines `def q_sample(`" in text, text
    assert ("write them in 04_diffusion.ipynb, in the exercise cells that define `def diffusion_loss(` and "
            "`def ddpm_sample(`") in text, text


def test_gradescope_feedback_names_the_notebook_too() -> None:
    outputs = [t["output"] for t in gradescope_results(_result())["tests"]]
    assert all("above" not in o and "04_diffusion.ipynb" in o for o in outputs), outputs


def test_other_messages_are_left_alone() -> None:
    text = "q_sample on a batch of B=6, D=2 (main case) raised an error"
    assert in_terminal(text, "04_diffusion", ("q_sample",)) == text
