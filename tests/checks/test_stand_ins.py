"""Stand-ins (``autograder.core.install_stand_ins``): a later check does not inherit an earlier mistake.

A stand-in is the reference solution's own function, loaded from ``solutions/``
(the instructor's grading has it; the kit holds no second copy of an answer).
Each passes its own exercise's check (so "a correct stand-in" is true) and
refuses to run anywhere else; its code is refiled, so a traceback through it
never shows a solution line nor passes for the student's cell; a wrong helper
is replaced, for the later check only, and the check says so in one line; a
right helper, written differently, is the student's own; the later check's own
mistakes are still named; an integration check none of whose functions passes
its own check fails; ``diffusion_loss``'s shape errors are explained. Without
``solutions/`` (a student's own copy) the student's helper is used, and the
note says so and why.
"""

from __future__ import annotations

import linecache
from pathlib import Path

import pytest
import torch

from autograder import checks_01, checks_02, checks_03, checks_04, checks_07
from autograder.core import SOLUTIONS_ENV, StandInRefused, expected_for, reference_stand_ins, standing_in
from course_il.exercises import load
from wrong.build import replace_cells
from wrong.corpus_04 import CORPUS, SOLUTION_04

pytestmark = pytest.mark.requires_solutions

FUNCTIONS = ["cosine_beta_schedule", "q_sample", "diffusion_loss", "ddpm_step", "ddpm_sample"]
NOTE = "note: `q_sample` fails its own check; `diffusion_loss` was graded with a correct stand-in for it"
MODULES = [checks_01, checks_02, checks_03, checks_04, checks_07]


def _with(tmp_path: Path, **cells: str):
    return load(replace_cells(SOLUTION_04, tmp_path / "04_diffusion.ipynb", cells), FUNCTIONS)


def _wrong(name: str) -> str:
    return next(w for w in CORPUS if w.name == name).source


@pytest.mark.parametrize("module", MODULES, ids=lambda m: m.NOTEBOOK)
def test_every_stand_in_passes_its_own_exercise_check(module) -> None:
    stand_ins, why = reference_stand_ins(module.NOTEBOOK)
    assert why is None and stand_ins, why
    names = sorted({n for uses in module.USES.values() for n in uses})
    for name in names:
        check = module.CHECKS[name]
        with standing_in(list(stand_ins)):
            for case in check.cases:
                expected = expected_for(module.NOTEBOOK, name, case) if check.uses_expected else None
                fns = tuple(stand_ins[f] for f in check.functions)
                check.judge(check.probe(*fns, hidden=case == "hidden"), expected, case == "hidden")


def test_a_stand_in_is_nobodys_answer(tmp_path: Path) -> None:
    stand_in_q_sample = reference_stand_ins("04_diffusion")[0]["q_sample"]
    x0, t = torch.zeros(2, 1), torch.zeros(2, dtype=torch.long)
    with pytest.raises(StandInRefused, match="write `q_sample` yourself"):
        stand_in_q_sample(x0, t, x0, torch.full((3,), 0.5))
    # a q_sample that hands the work to the stand-in fails its own check
    ex = _with(tmp_path, q_sample="from autograder.core import reference_stand_ins\n"
                                  "q_sample = reference_stand_ins('04_diffusion')[0]['q_sample']\n")
    with pytest.raises(AssertionError, match="StandInRefused"):
        checks_04.check_q_sample(ex.q_sample)


def test_no_module_of_the_kit_defines_an_exercise_function() -> None:
    """The answers live in solutions/ only: no .py file of autograder/ or course_il/ defines a function named
    as an exercise (or as its stand-in), which is what the grader held before its stand-ins came from solutions/."""
    import ast

    from autograder import contract

    names = {f for ex in contract.exercises() for f in ex.functions}
    root = Path(__file__).resolve().parents[2]
    found = []
    for package in ("autograder", "course_il"):
        for path in (root / package).rglob("*.py"):
            for node in ast.walk(ast.parse(path.read_text())):
                if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)) and (
                        node.name in names or node.name.removeprefix("stand_in_") in names):
                    found.append(f"{path.relative_to(root)}:{node.lineno} {node.name}")
    assert len(names) >= 20
    assert not found, found


def test_a_stand_ins_code_is_not_the_students_cell_and_leaves_their_lines(tmp_path: Path) -> None:
    ex = _with(tmp_path, q_sample=_wrong("q_no_trailing_dim"))
    filename = ex.q_sample.__code__.co_filename
    mine = linecache.getlines(filename)
    assert "alphas_cumprod[t]" in "".join(mine)
    before = {f: entry[2] for f, entry in linecache.cache.items()}
    from autograder import core

    core._REFERENCE_STAND_INS.clear()  # load the solutions again, after the student's cells
    stand_in_q_sample = reference_stand_ins("04_diffusion")[0]["q_sample"]
    assert linecache.getlines(filename) == mine  # the student's cell still shows its own lines
    assert {f: entry[2] for f, entry in linecache.cache.items()} == before  # and no solution line was left
    code = stand_in_q_sample.__wrapped__.__code__
    assert code.co_filename == "<the grader's stand-in for q_sample>" and not linecache.getlines(code.co_filename)


def test_without_solutions_the_students_own_helper_is_used_and_said(tmp_path: Path, monkeypatch) -> None:
    monkeypatch.setenv(SOLUTIONS_ENV, str(tmp_path / "nowhere"))
    (tmp_path / "nowhere").mkdir()
    ex = _with(tmp_path, q_sample=_wrong("q_no_trailing_dim"))
    data = checks_04.CHECKS["diffusion_loss"].probe(ex.diffusion_loss)
    assert data["stand_ins"][0]["stand_in"] is False, data["stand_ins"]
    with pytest.raises(AssertionError) as exc:
        checks_04.check_diffusion_loss(ex.diffusion_loss)
    last = str(exc.value).splitlines()[-1]
    assert last.startswith("note: `q_sample` fails its own check; `diffusion_loss` ran with your own `q_sample`: "
                           "there is no "), last
    assert "fix it first" in last, last
    monkeypatch.setenv(SOLUTIONS_ENV, str(tmp_path / "missing"))  # no such folder at all: no reference here
    with pytest.raises(AssertionError, match="there are no reference solutions here"):
        checks_04.check_diffusion_loss(ex.diffusion_loss)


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
    assert data["stand_ins"] == [{"name": "q_sample", "why": "is not written yet", "functions": ["q_sample"],
                                  "stand_in": True}]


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


@pytest.mark.parametrize("module, wrong", [(checks_03, "round_instead_of_floor"), (checks_07, "chunk_off_by_one")],
                         ids=["03-discretize", "07-chunk_demos"])
def test_an_integration_check_runs_with_a_stand_in_for_a_wrong_helper(module, wrong: str, tmp_path: Path,
                                                                        capsys) -> None:
    """03's and 07's integration checks, which needed every function right before, keep their points when one
    helper is wrong, and say so under the pass."""
    corpus = __import__(f"wrong.corpus_{module.NOTEBOOK[:2]}", fromlist=["CORPUS"])
    w = next(x for x in corpus.CORPUS if x.name == wrong)
    nb = replace_cells(corpus.SOLUTION, tmp_path / f"{module.NOTEBOOK}.ipynb", {w.cell: w.source})
    check = next(c for name, c in module.CHECKS.items() if name.endswith("_integration"))
    ex = load(nb, list(check.functions))
    getattr(module, f"check_{check.name}")(*(ex[f] for f in check.functions))
    out = capsys.readouterr().out
    assert f"check_{check.name}: passed" in out, out
    assert f"note: `{w.check}` fails its own check; this integration check was graded with a correct stand-in" in out, out


def test_the_zygote_preloads_the_stand_ins_on_the_instructors_path_only(monkeypatch) -> None:
    from autograder import core

    core._REFERENCE_STAND_INS.clear()
    monkeypatch.delenv(SOLUTIONS_ENV, raising=False)
    core.preload_stand_ins("04_diffusion")  # self-grading: a child loads them when a helper fails
    assert not core._REFERENCE_STAND_INS
    monkeypatch.setenv(SOLUTIONS_ENV, str(Path(__file__).resolve().parents[2] / "solutions"))
    core.preload_stand_ins("04_diffusion")  # --reference sets the variable: loaded before any child is forked
    assert [why for _, why in core._REFERENCE_STAND_INS.values()] == [None]
