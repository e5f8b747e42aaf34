"""Stand-ins (``autograder.core.install_stand_ins``): a later check does not inherit an earlier mistake.

Each stand-in passes its own exercise's check (so "a correct stand-in" is true)
and refuses to run anywhere else (so it is nobody's answer); a wrong helper is
replaced, for the later check only, and the check says so in one line; a right
helper, written differently, is the student's own; the later check's own
mistakes are still named; an integration check none of whose functions passes
its own check fails; ``diffusion_loss``'s shape errors are explained.
"""

from __future__ import annotations

from pathlib import Path

import pytest
import torch

from autograder import checks_01, checks_02, checks_04
from autograder.core import StandInRefused, expected_for, standing_in
from course_il.exercises import load
from wrong.build import replace_cells
from wrong.corpus_04 import CORPUS, SOLUTION_04

pytestmark = pytest.mark.requires_solutions("04_diffusion")

FUNCTIONS = ["cosine_beta_schedule", "q_sample", "diffusion_loss", "ddpm_step", "ddpm_sample"]
NOTE = "note: `q_sample` fails its own check; `diffusion_loss` was graded with a correct stand-in for it"


def _with(tmp_path: Path, **cells: str):
    return load(replace_cells(SOLUTION_04, tmp_path / "04_diffusion.ipynb", cells), FUNCTIONS)


def _wrong(name: str) -> str:
    return next(w for w in CORPUS if w.name == name).source


@pytest.mark.parametrize("module", [checks_01, checks_02, checks_04], ids=lambda m: m.NOTEBOOK)
def test_every_stand_in_passes_its_own_exercise_check(module) -> None:
    for name, fn in module.STAND_INS.items():
        check = module.CHECKS[name]
        with standing_in(list(module.STAND_INS)):
            for case in check.cases:
                expected = expected_for(module.NOTEBOOK, name, case) if check.uses_expected else None
                check.judge(check.probe(fn, hidden=case == "hidden"), expected, case == "hidden")


def test_a_stand_in_is_nobodys_answer(tmp_path: Path) -> None:
    x0, t = torch.zeros(2, 1), torch.zeros(2, dtype=torch.long)
    with pytest.raises(StandInRefused, match="write `q_sample` yourself"):
        checks_04.stand_in_q_sample(x0, t, x0, torch.full((3,), 0.5))
    # a q_sample that hands the work to the stand-in fails its own check
    ex = _with(tmp_path, q_sample="from autograder.checks_04 import stand_in_q_sample as q_sample\n")
    with pytest.raises(AssertionError, match="StandInRefused"):
        checks_04.check_q_sample(ex.q_sample)


@pytest.mark.parametrize("wrong", ["q_no_trailing_dim", "q_swapped_coefficients", "q_off_by_one"])
def test_a_wrong_q_sample_does_not_cost_diffusion_loss(wrong: str, tmp_path: Path, capsys) -> None:
    ex = _with(tmp_path, q_sample=_wrong(wrong))
    broken = ex.namespace["q_sample"]
    for hidden in (False, True):
        checks_04.check_diffusion_loss(ex.diffusion_loss, hidden=hidden)
    out = capsys.readouterr().out
    assert "check_diffusion_loss: all visible checks passed" in out and NOTE in out, out
    assert ex.namespace["q_sample"] is broken  # the namespace is the student's again


def test_a_stub_q_sample_is_not_written_yet(tmp_path: Path) -> None:
    stub = "def q_sample(x0, t, noise, alphas_cumprod):\n    raise NotImplementedError()\n"
    data = checks_04.CHECKS["diffusion_loss"].probe(_with(tmp_path, q_sample=stub).diffusion_loss)
    assert data["stand_ins"] == [{"name": "q_sample", "why": "is not written yet"}]


def test_a_right_q_sample_written_differently_is_the_students_own(tmp_path: Path) -> None:
    other = ("import torch\n\ndef q_sample(x0, t, noise, alphas_cumprod):\n"
             "    ab = torch.gather(alphas_cumprod, 0, t)[:, None]\n"
             "    return torch.sqrt(ab) * x0 + torch.sqrt(1.0 - ab) * noise\n")
    ex = _with(tmp_path, q_sample=other)
    data = checks_04.CHECKS["diffusion_loss"].probe(ex.diffusion_loss)
    assert data["stand_ins"] == []


def test_diffusion_loss_mistakes_are_still_named_with_the_note(tmp_path: Path) -> None:
    loss = next(w for w in CORPUS if w.name == "loss_mean_over_all_elements")
    ex = _with(tmp_path, q_sample=_wrong("q_no_trailing_dim"), diffusion_loss=loss.source)
    with pytest.raises(AssertionError) as exc:
        checks_04.check_diffusion_loss(ex.diffusion_loss)
    message = str(exc.value)
    assert loss.says in message and "hint:" in message, message
    assert message.splitlines()[-1] == NOTE, message


def test_a_shape_error_in_diffusion_loss_is_explained(tmp_path: Path) -> None:
    inlined = next(w for w in CORPUS if w.name == "loss_t_from_one").source.replace(
        "torch.randint(1, T,", "torch.randint(0, T,").replace(
        "x_t = q_sample(act, t, noise, alphas_cumprod)",
        "ab = alphas_cumprod[t]\n    x_t = ab.sqrt() * act + (1 - ab).sqrt() * noise")
    assert "ab.sqrt() * act" in inlined
    with pytest.raises(AssertionError) as exc:
        checks_04.check_diffusion_loss(_with(tmp_path, diffusion_loss=inlined).diffusion_loss)
    message = str(exc.value)
    assert message.startswith("diffusion_loss raised RuntimeError at line"), message
    assert "size of tensor a (400)" in message and "trailing dimension" in message, message


def test_an_integration_check_needs_one_function_of_its_own() -> None:
    check = checks_02.CHECKS["gmm_integration"]
    data = {"stand_ins": [{"name": "gmm_log_prob", "why": "fails its own check"},
                          {"name": "gmm_sample", "why": "fails its own check"}],
            "config": {"n_eval": 20}, "final_loss": 1.0, "success_rate": 1.0, "n_success": 20, "end_reasons": {}}
    with pytest.raises(AssertionError, match="none of `gmm_log_prob` and `gmm_sample` passes its own check"):
        check.judge(data, None, False)
    data["stand_ins"] = data["stand_ins"][:1]
    check.judge(data, None, False)  # gmm_sample is the student's: graded with the stand-in density
