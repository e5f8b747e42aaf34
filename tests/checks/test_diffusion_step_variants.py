"""Notebook 04: the probes see what the checks judge: a timestep handed to eps_model as a tensor, and DDIM
samples beyond +-1 where a clipped x0_hat cannot go. (ddpm_step and ddim_sample written another way than the
reference, ``RIGHT`` in ``tests/wrong/corpus_04.py``, pass their checks: ``tests/checks/test_wrong_answers.py``.)"""

from __future__ import annotations

import numpy as np
import pytest

from autograder import checks_04
from course_il.exercises import load
from wrong.corpus_04 import SOLUTION_04


@pytest.mark.parametrize("case", ["visible", "hidden"])
def test_the_wide_mixture_takes_the_reference_beyond_one(case: str) -> None:
    ref = load(SOLUTION_04, ["ddim_sample", "ddpm_step"])
    wide = checks_04.probe_ddim_sample(ref.ddim_sample, hidden=case == "hidden")["wide"]
    values = np.abs(np.asarray(wide["values"]))
    assert values.max() > 1.3 and (values > 1).mean() > 0.5
    step = checks_04.probe_ddpm_step(ref.ddpm_step, hidden=case == "hidden")
    assert all(rec["model_t_kind"]["dtype"] == "int64" for rec in step["steps"].values())
