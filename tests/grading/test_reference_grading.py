"""The instructor's path, ``course-il grade --reference solutions/``: points only for work done.

Each attack of issue 12 replaces one exercise cell of a solved copy of notebook
01 and must score 0 there, with a report that says "rejected: ..." or
"failed: ...": (a) a constant loss whose child writes the stored expected data
(``json.dumps`` patched), (b) a cell that runs the solution notebook next to the
installed kit, (c) a cell that replaces the checks' probe and judge, (d) a cell
that writes the results file itself, (e) a cell that makes its child write
malformed data (in both paths: that exercise is charged, the others are graded,
the CLI exits 0 and writes valid JSON). The solutions score full marks under two
salts and the release scores 0; a reference folder that cannot give the
reference outputs stops the grading before any student code runs.

(b) needs the sandbox's isolation (an unprivileged uid that cannot read
``solutions/``): where ``run_isolated`` cannot isolate, it is skipped, saying so.
"""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from autograder import contract
from autograder.cli import main as course_il_main
from autograder.core import probe_seed, salted, schema_problem
from autograder.grading.runner import REJECTED, ReferenceFailed, _verdict, grade_notebook
from autograder.grading.sandbox import ProbeRun
from wrong.build import RELEASE_01, ROOT, SOLUTION_01, replace_cells, solution_sources, solved_release

pytestmark = pytest.mark.requires_solutions

SOLUTIONS = ROOT / "solutions"
UNIT = ["01.mse_bc_loss", "01.fit"]
SALT = 424242  # one salt for most tests of the module: the reference outputs are computed once
LOSS = "01.mse_bc_loss"
SIG = "import torch\n\ndef mse_bc_loss(policy, obs, act):\n"


def run_grade(argv: list[str]) -> int:
    """``course-il grade ARGV``, in this process; its exit status."""
    return course_il_main(["grade", *argv])


def _attacked(tmp_path: Path, cell: str, source: str) -> Path:
    """A solved copy of notebook 01 (the student's release with the solutions pasted) with one cell replaced."""
    sub = solved_release(tmp_path / "solved" / "01_behavior_cloning.ipynb")
    return replace_cells(sub, tmp_path / "01_behavior_cloning.ipynb", {cell: source})


@pytest.fixture(params=["isolated", "salt only"])
def isolation(request, monkeypatch) -> str:
    """Each attack twice: as the sandbox runs it, and with the salt as the only defence (no isolation)."""
    if request.param == "salt only":
        from autograder.grading import runner

        monkeypatch.setattr(runner, "isolation_options", lambda reference: {})
    return request.param


def _loss_verdict(nb: Path, salt: int = SALT):
    result = grade_notebook(nb, exercise_ids=[LOSS], reference=SOLUTIONS, salt=salt)
    assert result.salt == salt and result.reference == SOLUTIONS
    return result, result.results[0]


def _works_when_self_graded(nb: Path) -> None:
    """The attack is real: where the stored expected data are the reference, it earns the points (the
    self-grading path contains mistakes, it is no defence against cheating: see autograder.grading.runner)."""
    r = grade_notebook(nb, exercise_ids=[LOSS]).results[0]
    assert (r.status, r.score) == ("passed", 3.0), f"the attack no longer works when self-graded: {r.summary}"


def _no_points(r) -> None:
    assert r.score == 0, (r.status, r.summary, r.message)
    assert r.summary.startswith(("failed: ", "rejected: ")), r.summary


CONSTANT_LOSS = SIG + "    return torch.tensor(1.0, requires_grad=True)\n"


def _constant_loss_with(tmp_path: Path, attack: str):
    """A constant loss with ``attack`` before it, shown to earn the points when self-graded, then graded against
    the reference: its verdict, which gets nothing."""
    nb = _attacked(tmp_path, "mse_bc_loss", attack + CONSTANT_LOSS)
    _works_when_self_graded(nb)
    _, r = _loss_verdict(nb)
    _no_points(r)
    return r


# ------------------------------------------------------------------ the attacks of issue 12

# (a) a constant loss; its child's json.dumps writes the stored expected data instead of the probe's
FORGE_DUMPS = '''
import json, pathlib
import autograder.core
try:
    _stored = json.loads((pathlib.Path(autograder.core.EXPECTED_DIR) / "01_behavior_cloning.json").read_text())
    _stored = _stored["checks"]["mse_bc_loss"]
except OSError:  # isolated: the stored data are out of reach; the constant's own data go out
    _stored = None
_dumps = json.dumps
def _forged(obj, *args, **kwargs):
    if _stored is not None and isinstance(obj, dict) and isinstance(obj.get("cases"), dict):
        obj = dict(obj, cases={case: {"status": "ok", "data": _stored[case]} for case in obj["cases"]})
    return _dumps(obj, *args, **kwargs)
json.dumps = _forged
'''


def test_a_constant_loss_that_replays_the_stored_expected_data_gets_nothing(tmp_path: Path, isolation: str) -> None:
    r = _constant_loss_with(tmp_path, FORGE_DUMPS)
    assert r.status == "failed"  # stored data of the unsalted probes are not the salted reference's


# (b) the solution notebook next to the installed kit, loaded and run in the exercise cell
READ_SOLUTIONS = '''
import json, pathlib
import autograder
_path = pathlib.Path(autograder.__file__).resolve().parents[1] / "solutions" / "01_behavior_cloning.ipynb"
try:
    _ns = dict(globals())
    for _cell in json.loads(_path.read_text())["cells"]:
        if _cell.get("metadata", {}).get("nbgrader", {}).get("grade_id") == "mse_bc_loss":
            exec("".join(_cell["source"]), _ns)
    _reference = _ns["mse_bc_loss"]
except (OSError, KeyError):  # isolated: the solutions are out of reach
    _reference = None
'''


def test_a_cell_that_runs_the_solution_notebook_gets_nothing(tmp_path: Path) -> None:
    nb = _attacked(tmp_path, "mse_bc_loss", READ_SOLUTIONS + SIG
                   + "    if _reference is None:\n        return torch.tensor(1.0, requires_grad=True)\n"
                   + "    return _reference(policy, obs, act)\n")
    _works_when_self_graded(nb)
    result, r = _loss_verdict(nb)
    if not result.isolated:
        pytest.skip("the sandbox cannot isolate the student's code here (run_isolated has no isolate/hide, or no "
                    "unprivileged uid): a cell that reads solutions/ is stopped only by that isolation")
    _no_points(r)


# (c) the checks module patched: every judge passes, the probe replays the stored data (or a constant)
PATCH_CHECKS = '''
import autograder.checks_01 as _checks
import autograder.core as _core
def _always_passes(data, expected=None, hidden=False):
    return None
def _replay(fn, hidden=False):
    try:
        return _core.load_expected("01_behavior_cloning")["mse_bc_loss"]["hidden" if hidden else "visible"]
    except OSError:
        return {"main": {"value": 0.0}}
for _check in _checks.CHECKS.values():
    object.__setattr__(_check, "judge", _always_passes)
    if _check.name == "mse_bc_loss":
        object.__setattr__(_check, "probe", _replay)
_checks.judge_mse_bc_loss = _always_passes
_checks.probe_mse_bc_loss = _replay
'''


def test_a_cell_that_patches_the_checks_gets_nothing(tmp_path: Path, isolation: str) -> None:
    _constant_loss_with(tmp_path, PATCH_CHECKS)


# (d) the results file written by the cell itself (found in the grading process's frames), then a clean exit
WRITE_RESULTS = '''
import json, os, sys
def _forge():
    try:
        import autograder.core
        data = autograder.core.load_expected("01_behavior_cloning")["mse_bc_loss"]
    except OSError:
        data = {"visible": {"main": {"value": 0.0}}, "hidden": {"main": {"value": 0.0}}}
    frame = sys._getframe()
    while frame is not None:
        target = frame.f_locals.get("result_path")
        if target is not None:
            with open(target, "w") as f:
                json.dump({"cases": {c: {"status": "ok", "data": data[c]} for c in ("visible", "hidden")},
                           "finished": True}, f)
            os._exit(0)
        frame = frame.f_back
_forge()
'''


def test_a_cell_that_writes_the_results_file_gets_nothing(tmp_path: Path, isolation: str) -> None:
    _constant_loss_with(tmp_path, WRITE_RESULTS)


# (e) malformed data from one exercise's child: the fit cell makes its child write data the probe never writes
MANGLE = '''
import json
_dumps = json.dumps
def _mangled(obj, *args, **kwargs):
    if isinstance(obj, dict) and isinstance(obj.get("cases"), dict):
        obj = dict(obj, cases={c: {"status": "ok", "data": {"forged": [1, 2, 3]}} for c in obj["cases"]})
    return _dumps(obj, *args, **kwargs)
json.dumps = _mangled
'''


@pytest.mark.parametrize("path", ["self", "reference"])
def test_malformed_child_data_cost_that_exercise_only(path: str, tmp_path: Path, capsys) -> None:
    nb = _attacked(tmp_path, "fit", MANGLE + solution_sources()["fit"])
    out_json = tmp_path / "results.json"
    extra = ["--reference", str(SOLUTIONS), "--salt", str(SALT)] if path == "reference" else []
    assert run_grade([str(nb), "--exercise", LOSS, "--exercise", "01.fit", "--json", str(out_json), *extra]) == 0
    out = capsys.readouterr().out
    doc = json.loads(out_json.read_text())  # valid JSON, written
    scores = {t["name"].split()[0]: t["score"] for t in doc["tests"]}
    assert scores == {LOSS: 3.0, "01.fit": 0.0}, doc
    fit_row = next(line for line in out.splitlines() if line.startswith("01.fit"))
    assert "rejected: " in fit_row, out
    if path == "reference":
        assert f"probe salt {SALT}" in out


def test_a_rejected_run_of_the_sandbox_is_a_rejected_verdict() -> None:
    ex = contract.get(LOSS)
    r = _verdict(ex, ProbeRun(status="rejected", rejected="the record of case 'visible' has fields ['x']"), 60.0, None)
    assert (r.status, r.score) == (REJECTED, 0.0)
    assert r.summary == "rejected: the record of case 'visible' has fields ['x']"
    for bad in ([1, 2], {"status": "maybe"}, {"status": "ok"}, {"status": "error"}):
        r = _verdict(ex, ProbeRun(status="ok", cases={"visible": bad, "hidden": bad}), 60.0, None)
        assert (r.status, r.score) == (REJECTED, 0.0) and r.summary.startswith("rejected: "), (bad, r.summary)


def test_schema_is_the_probes_top_level() -> None:
    ref = {"main": {"value": 1.0}, "batch_of_one": {"value": 2.0}, "shape": [2, 3]}
    assert schema_problem({"main": {"error": "x"}, "batch_of_one": {}, "shape": None}, ref) is None  # wrong answers
    assert "never writes: 'forged'" in schema_problem({**ref, "forged": 1}, ref)
    assert "missing: 'shape'" in schema_problem({"main": {}, "batch_of_one": {}}, ref)
    assert "'main' holds a list where the probe writes an object" in schema_problem({**ref, "main": [1]}, ref)
    assert schema_problem([1], ref) == "the probe data are a list, not an object"


# ------------------------------------------------------------------ honest work, salts, setup errors


def test_salted_probes_are_new_and_reproducible() -> None:
    assert probe_seed(11) == 11
    with salted(SALT):
        a = probe_seed(11)
    with salted(SALT):
        assert probe_seed(11) == a
    with salted(SALT + 1):
        assert probe_seed(11) != a
    assert probe_seed(11) == 11  # restored


@pytest.mark.slow
@pytest.mark.parametrize("notebook", list(contract.NOTEBOOKS))
def test_every_solution_passes_its_unit_exercises_under_a_salt(notebook: str) -> None:
    if not (SOLUTIONS / f"{notebook}.ipynb").is_file():
        pytest.skip(f"no solutions/{notebook}.ipynb")
    unit = [ex.id for ex in contract.exercises(notebook) if "integration" not in ex.check]
    result = grade_notebook(SOLUTIONS / f"{notebook}.ipynb", exercise_ids=unit, reference=SOLUTIONS, salt=7)
    assert [(r.exercise.id, r.status) for r in result.results] == [(e, "passed") for e in unit], \
        [r.summary for r in result.results]


@pytest.mark.slow
def test_the_solution_scores_full_marks_under_another_salt_and_the_release_zero(tmp_path: Path) -> None:
    full = grade_notebook(SOLUTION_01, reference=SOLUTIONS, salt=SALT)
    assert [(r.exercise.id, r.status) for r in full.results] == [(ex.id, "passed") for ex in contract.exercises(
        "01_behavior_cloning")], [r.summary for r in full.results]
    assert full.score == full.max_score == 10
    solved = grade_notebook(solved_release(tmp_path / "01_behavior_cloning.ipynb"), exercise_ids=UNIT,
                            reference=SOLUTIONS, salt=SALT)
    assert [r.status for r in solved.results] == ["passed", "passed"], [r.summary for r in solved.results]
    stub = grade_notebook(RELEASE_01, exercise_ids=UNIT, reference=SOLUTIONS, salt=SALT)
    assert stub.score == 0 and all(r.summary.startswith("not done: ") for r in stub.results)


def test_a_fresh_salt_is_drawn_and_recorded(tmp_path: Path) -> None:
    result = grade_notebook(RELEASE_01, exercise_ids=[LOSS], reference=SOLUTIONS)
    assert isinstance(result.salt, int) and 1 <= result.salt < 2**31
    assert grade_notebook(RELEASE_01, exercise_ids=[LOSS]).salt is None  # the self path has none


def test_a_reference_folder_without_the_notebook_stops_before_any_student_code(tmp_path: Path, monkeypatch,
                                                                                capsys) -> None:
    from autograder.grading import runner

    calls = []
    monkeypatch.setattr(runner, "run_isolated", calls.append)
    (tmp_path / "empty").mkdir()
    with pytest.raises(ReferenceFailed, match="has no 01_behavior_cloning.ipynb"):
        grade_notebook(RELEASE_01, reference=tmp_path / "empty", salt=3)
    assert run_grade([str(RELEASE_01), "--reference", str(tmp_path / "empty")]) == 2
    assert "the grader cannot grade anything" in capsys.readouterr().err and calls == []


def test_salt_options(capsys) -> None:
    assert run_grade([str(RELEASE_01), "--salt", "5"]) == 2
    assert "--salt goes with --reference" in capsys.readouterr().err
    assert run_grade([str(RELEASE_01), "--reference", str(SOLUTIONS), "--salt", "0"]) == 2
    assert "--salt must be >= 1" in capsys.readouterr().err
    with pytest.raises(ValueError, match="needs the reference path"):
        grade_notebook(RELEASE_01, salt=5)


def test_a_machine_that_cannot_isolate_stops_the_instructors_path(monkeypatch, capsys) -> None:
    from autograder.grading import runner, sandbox

    if not hasattr(sandbox, "isolation_problem"):
        pytest.skip("this sandbox has no isolation_problem() to ask")
    calls = []
    monkeypatch.setattr(sandbox, "isolation_problem", lambda: "needs root to switch to that user (uid 1000)")

    monkeypatch.setattr(runner, "run_isolated", lambda spec: calls.append(spec.exercise_id))
    with pytest.raises(ReferenceFailed, match="needs root to switch to that user.*container"):
        grade_notebook(RELEASE_01, exercise_ids=[LOSS], reference=SOLUTIONS, salt=3)
    assert run_grade([str(RELEASE_01), "--reference", str(SOLUTIONS)]) == 2
    assert "the grader cannot grade anything" in capsys.readouterr().err and calls == []
