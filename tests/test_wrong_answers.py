"""The grader can fail: every typical wrong answer is rejected by the check meant for it.

The corpus (``tests/wrong/corpus_01.py``) replaces one solution cell in a copy of
the solutions notebook. The check for that exercise must fail with a message
that names the mistake, and the check of the other exercise must still pass
(so each check tests its own function, not its neighbour).
"""

from __future__ import annotations

import logging
import sys
import warnings
from pathlib import Path

import pytest
import torch
from tqdm import tqdm

from autograder import checks_01
from autograder.core import expected_for
from course_il.exercises import load
from autograder.grading import grade_notebook
from wrong.build import SOLUTION_01, replace_cells
from wrong.corpus_01 import CORPUS, Wrong

pytestmark = pytest.mark.requires_solutions  # the reference notebook is the corpus's base

NOTEBOOK = "01_behavior_cloning"
UNIT_CHECKS = ("mse_bc_loss", "fit")


def _judge(check_name: str, fn, case: str) -> None:
    check = checks_01.CHECKS[check_name]
    data = check.probe(fn, hidden=case == "hidden")
    check.judge(data, expected_for(NOTEBOOK, check_name, case), case == "hidden")


def test_corpus_has_at_least_three_wrong_answers_per_exercise() -> None:
    for name in UNIT_CHECKS:
        assert sum(w.check == name for w in CORPUS) >= 3, name
    assert len({w.name for w in CORPUS}) == len(CORPUS)


@pytest.mark.parametrize("case", ["visible", "hidden"])
@pytest.mark.parametrize("wrong", CORPUS, ids=lambda w: w.name)
def test_wrong_answer_is_rejected_by_its_check(wrong: Wrong, case: str, tmp_path: Path) -> None:
    nb = replace_cells(SOLUTION_01, tmp_path / f"{NOTEBOOK}.ipynb", {wrong.cell: wrong.source})
    ex = load(nb, ["mse_bc_loss", "fit"])
    with pytest.raises(AssertionError) as exc:
        _judge(wrong.check, ex[wrong.check], case)
    message = str(exc.value)
    assert wrong.says.lower() in message.lower(), message
    assert "expected:" in message and "hint:" in message  # what was expected, what came back, a hint
    other = next(c for c in UNIT_CHECKS if c != wrong.check)
    _judge(other, ex[other], case)  # the neighbouring exercise is untouched and passes


@pytest.mark.parametrize("case", ["visible", "hidden"])
def test_reference_passes_its_own_checks(case: str) -> None:
    ex = load(SOLUTION_01, ["mse_bc_loss", "fit"])
    for name in UNIT_CHECKS:
        _judge(name, ex[name], case)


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
