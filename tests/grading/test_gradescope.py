"""The Gradescope bundle: ``course-il gradescope-bundle`` and its ``run_autograder``, in a fake autograder root.

The bundle is unpacked into ``ROOT/source`` of a temporary folder, ``setup.sh``
runs with the install skipped (``AUTOGRADER_SKIP_INSTALL``; ``AUTOGRADER_VENV``
is this venv), and ``run_autograder`` grades ``ROOT/submission`` as Gradescope
would; every results.json is validated against Gradescope's format
(https://gradescope-autograders.readthedocs.io/en/latest/specs/).
"""

from __future__ import annotations

import json
import os
import re
import shutil
import stat
import subprocess
import sys
import zipfile
from pathlib import Path

import jsonschema
import pytest

from autograder.grading import gradescope
from autograder.cli import main
from wrong.build import RELEASE_01, ROOT, SOLUTION_01, replace_cells

NB = "01_behavior_cloning.ipynb"
pytestmark = pytest.mark.requires_solutions("01_behavior_cloning")

_VISIBILITY = {"enum": ["hidden", "after_due_date", "after_published", "visible"]}
_SCORE = {"type": "number", "minimum": 0}
RESULTS_SCHEMA = {  # Gradescope's results.json, as its specification describes it
    "type": "object",
    "required": ["score", "execution_time", "output", "tests", "stdout_visibility"],
    "properties": {
        "score": _SCORE,
        "execution_time": {"type": "integer", "minimum": 0},
        "output": {"type": "string", "minLength": 1},
        "visibility": _VISIBILITY,
        "stdout_visibility": _VISIBILITY,
        "extra_data": {"type": "object"},
        "tests": {
            "type": "array",
            "items": {
                "type": "object",
                "required": ["name", "score", "max_score", "output", "visibility", "status"],
                "properties": {
                    "name": {"type": "string", "minLength": 1},
                    "score": _SCORE,
                    "max_score": _SCORE,
                    "status": {"enum": ["passed", "failed"]},
                    "output": {"type": "string"},
                    "visibility": _VISIBILITY,
                    "number": {"type": "string"},
                    "tags": {"type": "array", "items": {"type": "string"}},
                },
            },
        },
        "leaderboard": {"type": "array"},
    },
}


def valid_results(path: Path) -> dict:
    doc = json.loads(path.read_text())  # strict JSON: no NaN (Gradescope's parser rejects it)
    jsonschema.validate(doc, RESULTS_SCHEMA)
    assert all(t["score"] <= t["max_score"] for t in doc["tests"])
    if doc["tests"]:
        assert doc["score"] == pytest.approx(sum(t["score"] for t in doc["tests"]))
    return doc


@pytest.fixture(scope="module")
def bundle(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("bundle") / "bundle.zip"
    assert main(["gradescope-bundle", "01", "-o", str(out)]) == 0
    return out


def env_for(root: Path) -> dict[str, str]:
    return {**os.environ, "AUTOGRADER_ROOT": str(root), "AUTOGRADER_VENV": sys.prefix, "AUTOGRADER_SKIP_INSTALL": "1",
            "OMP_NUM_THREADS": "1", "OMP_WAIT_POLICY": "PASSIVE"}


@pytest.fixture(scope="module")
def autograder_root(bundle: Path, tmp_path_factory) -> Path:
    """A fake /autograder after Gradescope's image build: the zip in source/, setup.sh run, run_autograder copied."""
    root = tmp_path_factory.mktemp("autograder")
    with zipfile.ZipFile(bundle) as zf:
        for info in zf.infolist():  # as Gradescope unpacks it: the executable bits kept
            target = Path(zf.extract(info, root / "source"))
            mode = info.external_attr >> 16
            if mode:
                target.chmod(mode & 0o777)
    proc = subprocess.run(["bash", str(root / "source" / "setup.sh")], env=env_for(root), capture_output=True,
                          text=True, timeout=120)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    shutil.copy2(root / "source" / "run_autograder", root / "run_autograder")
    return root


def run_autograder(root: Path, files: dict[str, Path | str]) -> dict:
    """Put ``files`` (name -> notebook path or text) in the submission folder, run run_autograder, read results."""
    for folder in ("submission", "results"):
        shutil.rmtree(root / folder, ignore_errors=True)
        (root / folder).mkdir()
    for name, content in files.items():
        target = root / "submission" / name
        target.parent.mkdir(parents=True, exist_ok=True)
        if isinstance(content, Path):
            shutil.copy2(content, target)
        else:
            target.write_text(content)
    proc = subprocess.run([str(root / "run_autograder")], cwd=root, env=env_for(root), capture_output=True, text=True,
                          timeout=600)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    return valid_results(root / "results" / "results.json")


# ------------------------------------------------------------------ the bundle


def test_the_bundle_holds_setup_run_autograder_the_wheel_and_only_its_reference(bundle: Path) -> None:
    with zipfile.ZipFile(bundle) as zf:
        names = zf.namelist()
        assert {"setup.sh", "run_autograder", f"reference/{NB}"} <= set(names)
        assert all(zf.getinfo(n).external_attr >> 16 & stat.S_IXUSR for n in ("setup.sh", "run_autograder"))
        wheel = next(n for n in names if n.endswith(".whl"))
        setup = zf.read("setup.sh").decode()
        run = zf.read("run_autograder").decode()
        assert zf.read(f"reference/{NB}") == SOLUTION_01.read_bytes()
        assert [n for n in names if n.startswith("reference/")] == [f"reference/{NB}"]  # no other solution
        inner = zipfile.ZipFile(zf.open(wheel))
        files = inner.namelist()
    assert "autograder/grading/gradescope.py" in files and "course_il/cli.py" in files and "autograder/cli.py" in files
    assert not any("solutions" in f or f.endswith(".ipynb") for f in files)
    # torch first (the Makefile's pin, overridable), then the kit from the wheel in the zip
    assert 'TORCH_SPEC="${TORCH_SPEC:-torch==2.13.0}"' in setup
    assert setup.index('"$TORCH_SPEC"') < setup.index(f'"$SOURCE"/{wheel}')
    assert 'install -d -m 700 "$ROOT/reference"' in setup and 'rm -rf "$SOURCE/reference"' in setup
    assert "--reference \"$ROOT/reference\"" in run and "--timeout 60 " in run


def test_the_timeouts_keep_a_run_inside_gradescopes_ten_minutes(tmp_path: Path, capsys) -> None:
    from autograder import contract

    for notebook in contract.NOTEBOOKS:  # every exercise timing out, the reference outputs and start-up still fit
        timeouts, note = gradescope.bundle_timeouts(notebook)
        group = contract.exercises(notebook)
        assert list(timeouts) == [ex.id for ex in group]
        worst = gradescope.worst_case_seconds(timeouts)
        assert worst == sum(timeouts.values()) + gradescope.REFERENCE_ALLOWANCE_SECONDS + gradescope.STARTUP_SECONDS
        assert worst <= gradescope.RUN_BUDGET_SECONDS < gradescope.GRADESCOPE_LIMIT_SECONDS, notebook
        for ex in group:  # never more than the exercise's own, never below twice a correct solution's time
            assert contract.GRADESCOPE_FLOOR * ex.measured <= timeouts[ex.id] <= ex.timeout, (ex.id, timeouts)
        own = {ex.id: ex.timeout for ex in group}
        fits = gradescope.worst_case_seconds(own) <= gradescope.RUN_BUDGET_SECONDS
        if fits:
            assert timeouts == own and note.startswith("each exercise's own timeout"), notebook
        else:
            assert "lowered to" in note, notebook
        assert fits or notebook == "04_diffusion", f"{notebook}'s own timeouts no longer fit the budget"
    # 04 (eight exercises, one training for half a minute) is the one lowered; its training keeps the most time,
    # and every other check keeps about six times the 6 s a correct solution takes
    timeouts, note = gradescope.bundle_timeouts("04_diffusion")
    assert max(timeouts, key=timeouts.get) == "04.diffusion_integration"
    assert timeouts["04.diffusion_integration"] >= 90 and min(timeouts.values()) >= 35, timeouts
    guide = " ".join((ROOT / "docs" / "instructors.md").read_text(encoding="utf-8").split())
    assert (f"to {timeouts['04.cosine_beta_schedule']:g} s, and {timeouts['04.diffusion_integration']:g} s for its "
            "diffusion training") in guide, "docs/instructors.md states 04's bundle timeouts"
    assert f"{gradescope.REFERENCE_ALLOWANCE_SECONDS:.0f} s for the reference outputs" in guide
    # the reference outputs of 04 took 71 s at load 5 (once 127 s): the allowance covers that
    assert gradescope.REFERENCE_ALLOWANCE_SECONDS >= 130
    # one --timeout for every exercise: refused when a run could pass the budget
    assert main(["gradescope-bundle", "01_behavior_cloning", "-o", str(tmp_path / "b.zip"), "--timeout", "200",
                 "--wheel", str(tmp_path / "none.whl")]) == 2
    err = capsys.readouterr().err
    assert "could take 780 s" in err and "give --timeout 120 or less" in err and not (tmp_path / "b.zip").exists()
    assert gradescope.bundle_timeouts("01_behavior_cloning", 45)[0] == dict.fromkeys(
        (ex.id for ex in contract.exercises("01_behavior_cloning")), 45.0)
    assert main(["gradescope-bundle", "99_nope", "-o", str(tmp_path / "b.zip")]) == 2
    assert "no assignment '99_nope'" in capsys.readouterr().err
    assert gradescope.assignment_of(RELEASE_01) == "01_behavior_cloning"
    assert gradescope.assignment_of("01_behavior_cloning.ipynb") == "01_behavior_cloning"


def test_fit_timeouts_lowers_in_proportion_and_holds_the_floors() -> None:
    own = {"a": 60.0, "b": 60.0, "c": 120.0}
    assert gradescope.fit_timeouts(own, dict.fromkeys(own, 1.0), budget=240) == (own, [])
    assert gradescope.fit_timeouts(own, dict.fromkeys(own, 1.0), budget=120) == ({"a": 30.0, "b": 30.0, "c": 60.0}, [])
    # c's floor (70 s) is above half its own: held there, a and b share the rest
    timeouts, held = gradescope.fit_timeouts(own, {"a": 1.0, "b": 1.0, "c": 69.5}, budget=120)
    assert timeouts == {"a": 25.0, "b": 25.0, "c": 70.0} and held == ["c"]
    assert sum(timeouts.values()) <= 120
    with pytest.raises(gradescope.BundleError, match="even at their floors the time limits take 130 s"):
        gradescope.fit_timeouts(own, {"a": 30.0, "b": 30.0, "c": 70.0}, budget=120)


@pytest.mark.requires_solutions("04_diffusion")
def test_the_04_bundle_says_which_timeouts_it_chose_and_passes_them(tmp_path: Path) -> None:
    wheel = tmp_path / "course_il-0-py3-none-any.whl"
    with zipfile.ZipFile(wheel, "w") as zf:
        zf.writestr("course_il/__init__.py", "")
    bundle = gradescope.write_bundle("04", tmp_path / "04.zip", wheel=wheel)
    timeouts, note = gradescope.bundle_timeouts("04_diffusion")
    assert bundle.timeouts == timeouts and bundle.note == note and bundle.timeout == max(timeouts.values())
    assert bundle.worst_case_seconds == gradescope.worst_case_seconds(timeouts) <= gradescope.RUN_BUDGET_SECONDS
    with zipfile.ZipFile(bundle.path) as zf:
        run = zf.read("run_autograder").decode()
        setup = zf.read("setup.sh").decode()
    for script in (run, setup):  # both say, in their header, what was chosen
        header = " ".join(line[2:] for line in script.splitlines() if line.startswith("# "))
        assert f"Chosen: {note}." in header and "lowered to" in header, header
        for ex, seconds in timeouts.items():
            assert re.search(rf"{re.escape(ex)} {seconds:g}[,.]", header), (ex, header)
        assert f"about {bundle.worst_case_seconds:.0f} s" in header
    assert "04.diffusion_integration held at" in note
    for ex, seconds in timeouts.items():  # each exercise's timeout reaches course-il grade
        assert f"--timeout {ex}={seconds:g}" in run


def test_run_autograder_passes_each_exercises_timeout_to_the_grader(tmp_path: Path) -> None:
    # the bundle's command line: python -m autograder.grading.gradescope run --timeout ID=S ...
    (tmp_path / "submission").mkdir()
    replace_cells(SOLUTION_01, tmp_path / "submission" / NB,
                  {"mse_bc_loss": "import time\ndef mse_bc_loss(policy, obs, act):\n    while True:\n"
                                  "        time.sleep(0.1)\n"})
    proc = subprocess.run([sys.executable, "-m", "autograder.grading.gradescope", "run", "--root", str(tmp_path),
                           "--notebook", "01_behavior_cloning", "--timeout", "01.mse_bc_loss=2", "--timeout",
                           "01.bc_integration=2.5", "--memory-mb", "3072"],
                          env=env_for(tmp_path), capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert "--timeout 01.mse_bc_loss=2 --timeout 01.bc_integration=2.5" in proc.stdout  # the grader's command
    doc = valid_results(tmp_path / "results" / "results.json")
    loss, fit, integration = doc["tests"]
    assert "did not finish within 2 s" in loss["output"] and "did not finish within 2.5 s" in integration["output"]
    assert fit["status"] == "passed"  # its own timeout (60 s)


def test_setup_puts_the_reference_where_only_root_reads_it(autograder_root: Path) -> None:
    reference = autograder_root / "reference"
    assert stat.S_IMODE(reference.stat().st_mode) == 0o700
    assert stat.S_IMODE((reference / NB).stat().st_mode) == 0o600
    assert not (autograder_root / "source" / "reference").exists()
    assert stat.S_IMODE((autograder_root / "source").stat().st_mode) == 0o700


# ------------------------------------------------------------------ run_autograder


def test_no_notebook_several_notebooks_or_another_assignment_say_so(autograder_root: Path) -> None:
    doc = run_autograder(autograder_root, {})
    assert doc["score"] == 0 and doc["tests"] == [] and "No notebook was submitted" in doc["output"]
    assert f"upload {NB}" in doc["output"]
    doc = run_autograder(autograder_root, {"notes.txt": "hello"})
    assert "No notebook was submitted (the submission holds notes.txt)" in doc["output"]
    doc = run_autograder(autograder_root, {"a.ipynb": RELEASE_01, "b/c.ipynb": RELEASE_01})
    assert doc["score"] == 0 and "2 notebooks were submitted (a.ipynb, b/c.ipynb)" in doc["output"]
    assert f"submit only {NB}" in doc["output"]
    other = ROOT / "notebooks" / "02_gaussian_mixtures.ipynb"
    doc = run_autograder(autograder_root, {"02_gaussian_mixtures.ipynb": other})
    assert "is the notebook of 02_gaussian_mixtures, but this assignment is 01_behavior_cloning" in doc["output"]


def test_a_file_that_is_not_a_notebook_scores_0_with_the_reason(autograder_root: Path) -> None:
    doc = run_autograder(autograder_root, {NB: "print('not a notebook')", ".ipynb_checkpoints/x.ipynb": "{}"})
    assert doc["score"] == 0 and "could not be graded" in doc["output"] and "not a notebook" in doc["output"]
    assert [t["max_score"] for t in doc["tests"]] == [3.0, 4.0, 3.0]


@pytest.mark.slow
@pytest.mark.skipif(not sys.platform.startswith("linux") or os.geteuid() != 0,
                    reason="the bundle's --reference path runs students' code as another user: needs root on Linux")
def test_run_autograder_grades_a_correct_and_a_wrong_submission(autograder_root: Path, tmp_path: Path) -> None:
    doc = run_autograder(autograder_root, {NB: SOLUTION_01})
    assert [(t["name"], t["score"], t["status"]) for t in doc["tests"]] == [
        ("01.mse_bc_loss (mse_bc_loss)", 3.0, "passed"), ("01.fit (fit)", 4.0, "passed"),
        ("01.bc_integration (mse_bc_loss + fit)", 3.0, "passed")], doc
    assert doc["score"] == 10.0 and re.fullmatch(
        rf"{NB}: 10 / 10 points \(probe salt (\d+): regrade exactly with --salt \1\)", doc["output"]), doc["output"]
    assert doc["stdout_visibility"] == "hidden" and doc["execution_time"] < gradescope.RUN_BUDGET_SECONDS
    log = (autograder_root / "results" / "results.json").parent
    assert not (log / "results.json.partial").exists()

    wrong = replace_cells(SOLUTION_01, tmp_path / "alice.ipynb",
                          {"mse_bc_loss": "def mse_bc_loss(policy, obs, act):\n"
                                          "    return ((policy(obs) - act) ** 2).sum()\n"})
    doc = run_autograder(autograder_root, {"alice.ipynb": wrong, "notes.md": "my notes"})  # a renamed copy
    by_name = {t["name"]: t for t in doc["tests"]}
    assert by_name["01.mse_bc_loss (mse_bc_loss)"]["score"] == 0
    assert by_name["01.mse_bc_loss (mse_bc_loss)"]["status"] == "failed"
    assert by_name["01.fit (fit)"]["score"] == 4.0 and doc["score"] < 10


def test_a_run_that_would_pass_its_budget_is_stopped_and_says_so(tmp_path: Path) -> None:
    # run_autograder stops the grading at its budget (540 s in the bundle), so Gradescope's 10 minutes never hit
    (tmp_path / "submission").mkdir()
    replace_cells(SOLUTION_01, tmp_path / "submission" / NB,
                  {"mse_bc_loss": "import time\ndef mse_bc_loss(policy, obs, act):\n    while True:\n"
                                  "        time.sleep(0.1)\n"})
    doc = gradescope.run(tmp_path, "01_behavior_cloning", timeout=60, memory_mb=3072, reference=None, budget=8)
    assert valid_results(tmp_path / "results" / "results.json") == doc
    assert doc["score"] == 0 and "Grading took longer than 8 s and was stopped" in doc["output"]
    assert 8 <= doc["execution_time"] < 30
