"""Notebook 01's checks beyond the wrong-answer corpus (``tests/checks/test_wrong_answers.py``) and what every notebook's
checks do alike (``tests/checks/test_checks_common.py``): an in-process check rejects a wrong answer, and a fit that
writes to stderr and warns passes with a clean stderr and the caller's warning filters back."""

from __future__ import annotations

import logging
import sys
import warnings
from pathlib import Path

import pytest
from tqdm import tqdm

from autograder import checks_01
from course_il.exercises import load
from wrong.build import replace_cells
from wrong.corpus_01 import CORPUS, SOLUTION as SOLUTION_01

pytestmark = pytest.mark.requires_solutions  # the reference notebook is the corpus's base


def test_an_in_process_check_rejects_a_wrong_answer(tmp_path: Path) -> None:
    # the front end's verdicts themselves (what passed, a clean stderr): tests/checks/test_checks_common.py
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
