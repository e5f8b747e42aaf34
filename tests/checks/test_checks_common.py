"""What every notebook's checks do alike, one test per property over the notebooks: the in-notebook front end
(``check_<function>``) prints what passed and keeps stderr clean, the checks leave the caller's random state
alone and refuse a non-function, and the sandboxed grader gives the wrong-answer corpus's verdicts. What is
particular to one notebook's checks stays in ``tests/checks/test_checks_0N.py``."""

from __future__ import annotations

import importlib
import warnings
from functools import cache
from pathlib import Path

import pytest
import torch

from course_il.exercises import load
from wrong.build import replace_cells

# per notebook key (``tests/wrong/corpus_<key>.py``, ``autograder/checks_<key>.py``):
# (check, the reference functions it is given, hidden) called through the notebook front end
FRONT_END = {
    "01": [("mse_bc_loss", ["mse_bc_loss"], False), ("fit", ["fit"], True)],
    "02": [("gmm_log_prob", ["gmm_log_prob"], False), ("gmm_sample", ["gmm_sample"], True)],
    "03": [("discretize", ["discretize", "undiscretize"], False), ("ar_log_prob", ["ar_log_prob"], True),
           ("ar_sample", ["ar_sample"], False)],
    "04": [("q_sample", ["q_sample"], False), ("ddim_sample", ["ddim_sample"], True), ("ddim_eta", ["ddim_sample"], True)],
    "07": [("chunk_demos", ["chunk_demos"], True), ("receding_horizon_step", ["receding_horizon_step"], False)],
    "07_flow": [("flow_matching_loss", ["flow_matching_loss"], True), ("flow_sample", ["flow_sample"], False)],
}

# the checks that draw random numbers of their own, run between seeding torch and drawing from it
RANDOM_STATE = {
    "01": [("fit", ["fit"], False)],
    "02": [("gmm_log_prob", ["gmm_log_prob"], False), ("gmm_sample", ["gmm_sample"], True)],
    "03": [("ar_sample", ["ar_sample"], False)],
    "04": [("diffusion_loss", ["diffusion_loss"], False), ("ddpm_sample", ["ddpm_sample"], False)],
    "07": [("chunk_demos", ["chunk_demos"], False), ("receding_horizon_step", ["receding_horizon_step"], False)],
    "07_flow": [("flow_matching_loss", ["flow_matching_loss"], False), ("flow_sample", ["flow_sample"], False)],
}

# one check per notebook (05 and 06 too: a non-function is refused before anything runs)
NON_FUNCTION = {"01": "fit", "02": "gmm_sample", "03": "ar_sample", "04": "q_sample", "05": "state_visitation",
                "06": "dagger", "07": "chunk_demos", "07_flow": "flow_sample"}

# one wrong answer per exercise through the real runner: (exercise ids graded, {exercise id: wrong answer})
SANDBOXED = {
    "01": (["01.mse_bc_loss", "01.fit"], {"01.mse_bc_loss": "mean_over_all_elements", "01.fit": "no_zero_grad"}),
    "02": (["02.gmm_log_prob", "02.gmm_sample"], {"02.gmm_log_prob": "log_prob_max_instead_of_logsumexp",
                                                  "02.gmm_sample": "sample_component_per_dimension"}),
    "03": (["03.discretize", "03.ar_log_prob", "03.ar_sample"],
           {"03.discretize": "round_instead_of_floor", "03.ar_log_prob": "log_softmax_over_batch",
            "03.ar_sample": "temperature_after_softmax"}),
}


def corpus(key: str):
    """The wrong-answer corpus of ``key``: its NOTEBOOK, SOLUTION, UNITS and CORPUS."""
    return importlib.import_module(f"wrong.corpus_{key}")


def checks(key: str):
    return importlib.import_module(f"autograder.checks_{key}")


def _params(table: dict, slow: bool = False) -> list:
    """One case per notebook of ``table``, skipped in a copy without that solutions notebook."""
    marks = [pytest.mark.slow, pytest.mark.xdist_group("grading_clock")] if slow else []
    return [pytest.param(key, id=key, marks=[pytest.mark.requires_solutions(corpus(key).NOTEBOOK), *marks])
            for key in table]


@cache
def reference(key: str):
    """The solution notebook's functions: those the corpus covers and those the calls of ``key`` use."""
    names = sorted({*(f for unit in corpus(key).UNITS for f in corpus(key).CHECKS[unit].functions),
                    *(f for table in (FRONT_END, RANDOM_STATE) for _, fns, _ in table.get(key, []) for f in fns)})
    return load(corpus(key).SOLUTION, names)


def _call(key: str, check: str, functions: list[str], hidden: bool) -> None:
    ref = reference(key)
    fn = getattr(checks(key), f"check_{check}")
    fn(*(getattr(ref, f) for f in functions), **({"hidden": True} if hidden else {}))


@pytest.mark.parametrize("key", _params(FRONT_END))
def test_in_process_checks_are_the_notebook_front_end(key: str, capfd) -> None:
    reference(key)  # loading the notebook prints nothing that counts
    capfd.readouterr()
    # pytest records warnings itself, so they would never reach stderr here: record them too
    # (nbgrader zeroes a test cell that writes to stderr, and a warning is printed there)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        for check, functions, hidden in FRONT_END[key]:
            _call(key, check, functions, hidden)
    out = capfd.readouterr()
    for check, _, hidden in FRONT_END[key]:
        assert f"check_{check}: all {'hidden' if hidden else 'visible'} checks passed" in out.out, out.out
    assert out.err == "" and [str(w.message) for w in caught] == []


@pytest.mark.parametrize("key", _params(RANDOM_STATE))
def test_checks_leave_the_callers_random_state_alone(key: str) -> None:
    reference(key)
    torch.manual_seed(123)
    expected = torch.rand(3)
    torch.manual_seed(123)
    for check, functions, hidden in RANDOM_STATE[key]:
        _call(key, check, functions, hidden)
    assert torch.equal(torch.rand(3), expected)


@pytest.mark.parametrize("key", list(NON_FUNCTION))
def test_check_rejects_a_non_function(key: str) -> None:
    name = NON_FUNCTION[key]
    with pytest.raises(TypeError, match="pass the function itself"):
        getattr(checks(key), f"check_{name}")(name)


@pytest.mark.parametrize("key", _params(SANDBOXED, slow=True))
def test_sandboxed_grader_gives_the_same_verdicts(key: str, tmp_path: Path) -> None:
    # one wrong answer per exercise through the real runner: score 0 on that exercise only
    from autograder.grading import grade_notebook

    c = corpus(key)
    units, picks = SANDBOXED[key]
    for bad_id, name in picks.items():
        wrong = next(w for w in c.CORPUS if w.name == name)
        nb = replace_cells(c.SOLUTION, tmp_path / wrong.name / f"{c.NOTEBOOK}.ipynb", {wrong.cell: wrong.source})
        result = grade_notebook(nb, exercise_ids=units)
        by_id = {r.exercise.id: r for r in result.results}
        assert by_id[bad_id].score == 0 and by_id[bad_id].status == "failed"
        assert wrong.says.lower() in by_id[bad_id].message.lower()
        for good in units:
            if good != bad_id:
                assert by_id[good].status == "passed" and by_id[good].score == by_id[good].max_score


@pytest.mark.parametrize("key", list(NON_FUNCTION))
def test_every_check_has_its_front_end_and_its_exercise(key: str) -> None:
    # check_<name>(<its functions>[, hidden=False]) for every check (core.front_end), and the contract's exercises
    # are the module's CHECKS, in order, with their points (autograder/contract.py derives them)
    import inspect

    from autograder import contract

    module = checks(key)
    for name, check in module.CHECKS.items():
        params = list(inspect.signature(getattr(module, f"check_{name}")).parameters)
        assert params[:len(check.functions)] == list(check.functions), name
        assert params[len(check.functions):] in ([], ["hidden"]), name
        with pytest.raises(TypeError, match="missing a required argument"):
            getattr(module, f"check_{name}")()
    mine = [ex for ex in contract.exercises(module.NOTEBOOK) if ex.checks == module.__name__]
    assert [(ex.check, ex.functions, ex.points) for ex in mine] == [
        (name, c.functions, c.points) for name, c in module.CHECKS.items()]
    assert all(c.points > 0 for c in module.CHECKS.values())
