"""Notebook 01's checks beyond the wrong-answer corpus (``tests/test_wrong_answers.py``): the in-notebook front
end prints what passed and keeps stderr clean, the checks leave the caller's random state alone and refuse a
non-function, and the sandboxed grader gives the corpus's verdicts."""

from __future__ import annotations

import logging
import sys
import warnings
from pathlib import Path

import pytest
import torch
from tqdm import tqdm

from autograder import checks_01
from autograder.grading import grade_notebook
from course_il.exercises import load
from wrong.build import replace_cells
from wrong.corpus_01 import CORPUS, NOTEBOOK, SOLUTION as SOLUTION_01

pytestmark = pytest.mark.requires_solutions  # the reference notebook is the corpus's base


def test_in_process_checks_are_the_notebook_front_end(tmp_path: Path, capfd) -> None:
    ref = load(SOLUTION_01, ["mse_bc_loss", "fit"])
    # pytest records warnings itself, so they would never reach stderr here: record them too
    # (nbgrader zeroes a test cell that writes to stderr, and a warning is printed there)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        checks_01.check_mse_bc_loss(ref.mse_bc_loss)
        checks_01.check_fit(ref.fit, hidden=True)
    out = capfd.readouterr()
    assert "check_mse_bc_loss: all visible checks passed" in out.out
    assert "check_fit: all hidden checks passed" in out.out
    assert out.err == "" and [str(w.message) for w in caught] == []
    wrong = next(w for w in CORPUS if w.name == "sum_over_batch")
    bad = load(replace_cells(SOLUTION_01, tmp_path / "x.ipynb", {wrong.cell: wrong.source}), ["mse_bc_loss"])
    with pytest.raises(AssertionError, match="summed over the batch"):
        checks_01.check_mse_bc_loss(bad.mse_bc_loss)


def test_a_fit_that_writes_to_stderr_and_warns_passes_in_process_with_a_clean_stderr(capfd) -> None:
    ref = load(SOLUTION_01, ["fit"])

    def noisy_fit(*args, **kwargs):  # a correct fit with a progress bar, a log line and a warning
        for _ in tqdm(range(3), desc="fitting", disable=False):
            pass
        print("fit: starting", file=sys.stderr)
        logging.getLogger("student").warning("logged to stderr")
        warnings.warn("a warning from fit", UserWarning)
        return ref.fit(*args, **kwargs)

    print("the capture works", file=sys.stderr)
    assert capfd.readouterr().err == "the capture works\n"  # so an empty err below means something
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        checks_01.check_fit(noisy_fit)
    out = capfd.readouterr()
    assert out.err == "" and [str(w.message) for w in caught] == []
    assert "fit: starting" in out.out and "fitting" in out.out  # echoed to stdout: the student still sees it
    assert "check_fit: all visible checks passed" in out.out
    with warnings.catch_warnings(record=True) as caught:  # the caller's filters are back afterwards
        warnings.simplefilter("always")
        warnings.warn("after the check", UserWarning)
    assert [str(w.message) for w in caught] == ["after the check"]


def test_checks_leave_the_callers_random_state_alone() -> None:
    ref = load(SOLUTION_01, ["fit"])
    torch.manual_seed(123)
    expected = torch.rand(3)
    torch.manual_seed(123)
    checks_01.check_fit(ref.fit)
    assert torch.equal(torch.rand(3), expected)


def test_check_rejects_a_non_function() -> None:
    with pytest.raises(TypeError, match="pass the function itself"):
        checks_01.check_fit("fit")


@pytest.mark.slow
def test_sandboxed_grader_gives_the_same_verdicts(tmp_path: Path) -> None:
    # one wrong answer per exercise through the real runner: score 0 on that exercise only
    loss = next(w for w in CORPUS if w.name == "mean_over_all_elements")
    fit = next(w for w in CORPUS if w.name == "no_zero_grad")
    for wrong, bad_id, good_id in ((loss, "01.mse_bc_loss", "01.fit"), (fit, "01.fit", "01.mse_bc_loss")):
        nb = replace_cells(SOLUTION_01, tmp_path / wrong.name / f"{NOTEBOOK}.ipynb", {wrong.cell: wrong.source})
        result = grade_notebook(nb, exercise_ids=["01.mse_bc_loss", "01.fit"])
        by_id = {r.exercise.id: r for r in result.results}
        assert by_id[bad_id].score == 0 and by_id[bad_id].status == "failed"
        assert wrong.says.lower() in by_id[bad_id].message.lower()
        assert by_id[good_id].status == "passed" and by_id[good_id].score == by_id[good_id].max_score

