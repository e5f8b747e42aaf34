"""Notebook 04: ddpm_step and ddim_sample written another way than the reference pass their checks
(``RIGHT_STEPS`` in ``tests/wrong/corpus_04.py``), and the probes see what the checks judge: a timestep
handed to eps_model as a tensor, and DDIM samples beyond +-1 where a clipped x0_hat cannot go."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from autograder import checks_04
from autograder.core import expected_for
from course_il.exercises import load
from wrong.build import replace_cells
from wrong.corpus_04 import RIGHT_STEPS, SOLUTION_04

NOTEBOOK = "04_diffusion"


def _judge(check_name: str, fn, case: str) -> None:
    check = checks_04.CHECKS[check_name]
    data = check.probe(fn, hidden=case == "hidden")
    check.judge(data, expected_for(NOTEBOOK, check_name, case), case == "hidden")


@pytest.mark.parametrize("case", ["visible", "hidden"])
@pytest.mark.parametrize("name", list(RIGHT_STEPS))
def test_correct_answers_written_differently_pass(name: str, case: str, tmp_path: Path) -> None:
    cells = RIGHT_STEPS[name]
    ex = load(replace_cells(SOLUTION_04, tmp_path / f"{NOTEBOOK}.ipynb", cells), list(cells))
    for cell in cells:
        _judge(cell, ex[cell], case)


@pytest.mark.parametrize("case", ["visible", "hidden"])
def test_the_wide_mixture_takes_the_reference_beyond_one(case: str) -> None:
    ref = load(SOLUTION_04, ["ddim_sample", "ddpm_step"])
    wide = checks_04.probe_ddim_sample(ref.ddim_sample, hidden=case == "hidden")["wide"]
    values = np.abs(np.asarray(wide["values"]))
    assert values.max() > 1.3 and (values > 1).mean() > 0.5
    step = checks_04.probe_ddpm_step(ref.ddpm_step, hidden=case == "hidden")
    assert all(rec["model_t_kind"]["dtype"] == "int64" for rec in step["steps"].values())
