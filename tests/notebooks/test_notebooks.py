"""Every solution notebook runs top to bottom (fast mode), as a student would run it.

Notebooks 02 to 07 are run once per session, by ``nbgrader autograde`` (the ``solved`` student of the shared
``autograded_notebook`` course directories, tests/nbgrader_course.py): the executed copy serves this test
and the nbgrader round trips. It is checked to be the solution notebook's run: the same code cells in the
same order (the solutions without their BEGIN/END markers, the test cells with their hidden tests), each
executed once, in order, in one kernel. Notebooks 00 and 01 (and every notebook, where nbgrader is not
installed) are executed here.
"""

import importlib.util
from pathlib import Path

import nbformat
import pytest
from nbclient import NotebookClient

from nbgrader_course import AUTOGRADED

ROOT = Path(__file__).resolve().parents[2]
SOLUTIONS = sorted((ROOT / "solutions").glob("*.ipynb"))
MARKERS = ("### BEGIN SOLUTION", "### END SOLUTION")


def _code_sources(nb) -> list[str]:
    """The source of every code cell, without the solution markers' lines (the submission has none)."""
    return ["\n".join(line for line in "".join(c.source).split("\n") if not any(m in line for m in MARKERS))
            for c in nb.cells if c.cell_type == "code"]


def _executed_here(path: Path, tmp_path: Path, monkeypatch) -> nbformat.NotebookNode:
    monkeypatch.setenv("COURSE_IL_FAST", "1")
    monkeypatch.setenv("MPLBACKEND", "Agg")
    monkeypatch.setenv("OMP_WAIT_POLICY", "PASSIVE")
    monkeypatch.chdir(tmp_path)  # figures a notebook writes stay out of the repository
    nb = nbformat.read(path, as_version=4)
    client = NotebookClient(nb, timeout=600, kernel_name="python3", resources={"metadata": {"path": str(tmp_path)}})
    client.execute()
    return nb


def _executed_by_nbgrader(path: Path, autograded_notebook) -> nbformat.NotebookNode:
    nb = nbformat.read(autograded_notebook(path.stem).executed("solved"), as_version=4)
    assert _code_sources(nb) == _code_sources(nbformat.read(path, as_version=4)), \
        f"{path.name}: nbgrader did not run the solution notebook's code cells"
    counts = [c.execution_count for c in nb.cells if c.cell_type == "code"]
    assert None not in counts and counts == sorted(set(counts)), f"{path.name}: cells not run top to bottom: {counts}"
    return nb


@pytest.mark.slow
@pytest.mark.parametrize("path", SOLUTIONS, ids=[p.stem for p in SOLUTIONS])
def test_solution_notebook_executes(path, tmp_path, monkeypatch, request):
    if path.stem in AUTOGRADED and importlib.util.find_spec("nbgrader") is not None:
        nb = _executed_by_nbgrader(path, request.getfixturevalue("autograded_notebook"))
    else:
        nb = _executed_here(path, tmp_path, monkeypatch)
    errors = [o for c in nb.cells if c.cell_type == "code" for o in c.get("outputs", []) if o.get("output_type") == "error"]
    assert not errors, f"{path.name}: {errors[0]['ename']}: {errors[0]['evalue']}"
    stderr = [o.get("text", "") for c in nb.cells if c.cell_type == "code"
              for o in c.get("outputs", []) if o.get("output_type") == "stream" and o.get("name") == "stderr"]
    assert not any(s.strip() for s in stderr), f"{path.name} wrote to stderr (nbgrader zeroes such test cells): {stderr[:2]}"
    _assert_it_shows_its_point(path.stem, nb)
    # tables printed by the notebooks keep their columns (a long agent name does not push its row out)
    for cell in nb.cells:
        text = "".join(o.get("text", "") for o in cell.get("outputs", []) if o.get("output_type") == "stream")
        rows = [line for line in text.splitlines() if line.rstrip().endswith("}") and "{'" in line]
        if "seeded episodes ended" in text and rows:
            assert len({line.index("{'") for line in rows}) == 1, text


# What each notebook must show, in the profile it ran (the fast one here), from the numbers it measured and
# kept with course_il.measured.show_measured: (name, what must hold, how to say it failed)
POINTS = {
    "02_gaussian_mixtures": [
        ("mixture_vs_gaussian", lambda m: m["mixture"] > m["gaussian"], "the mixture does not beat one Gaussian"),
    ],
    "04_diffusion": [
        ("diffusion_vs_mse", lambda m: max(m["ddpm"], m["ddim"]) > m["mse"], "diffusion does not beat MSE"),
        ("diffusion_vs_mse", lambda m: 0.0 < m["ddpm_left_share"] < 1.0, "diffusion goes round one way only"),
    ],
    "06_dagger": [
        ("corridor_dagger_vs_bc", lambda m: m["dagger"] > m["bc_as_many_labels"],
         "DAgger does not beat behavior cloning with as many labels on the corridor"),
        ("highway_dagger_vs_bc", lambda m: m["dagger"] > m["bc_as_many_labels"],
         "DAgger does not beat behavior cloning with as many labels on the Highway"),
        ("highway_dagger_vs_bc", lambda m: m["hg_dagger_labels"] < m["dagger_labels"],
         "HG-DAgger does not need fewer labels than DAgger"),
    ],
}


def _assert_it_shows_its_point(stem: str, nb) -> None:
    from course_il.measured import measured_in

    measured = measured_in(nb)
    for name, holds, problem in POINTS.get(stem, []):
        assert name in measured, f"{stem}: the notebook did not measure {name!r} (show_measured)"
        assert holds(measured[name]), f"{stem} in fast mode: {problem}: {name} = {measured[name]}"


def test_measured_numbers_are_kept_in_the_output_and_read_back() -> None:
    from course_il.measured import MIME, measured_in, show_measured

    nb = {"cells": [{"cell_type": "code", "outputs": [
        {"output_type": "display_data", "data": {"text/plain": "measured x: a 1", MIME: {"name": "x", "a": 1.0}}},
        {"output_type": "stream", "name": "stdout", "text": "measured y: b 2\n"}]},
        {"cell_type": "markdown", "source": "text"}]}
    assert measured_in(nb) == {"x": {"a": 1.0}}  # a plain print is not a measurement
    assert show_measured("z", rate=0.5, n=3) == {"rate": 0.5, "n": 3.0}  # outside a kernel: printed
    with pytest.raises(ValueError, match="needs a name and at least one number"):
        show_measured("z")
    assert all(stem in {p.stem for p in SOLUTIONS} for stem in POINTS) or not SOLUTIONS


@pytest.mark.requires_solutions
def test_solution_notebook_is_there_to_run():
    assert SOLUTIONS, "solutions/ holds no notebook"


def test_solution_notebooks_are_committed_without_outputs():
    for path in SOLUTIONS + sorted((ROOT / "notebooks").glob("*.ipynb")):
        nb = nbformat.read(path, as_version=4)
        with_outputs = [i for i, c in enumerate(nb.cells) if c.cell_type == "code" and (c.outputs or c.execution_count)]
        assert not with_outputs, f"{path.relative_to(ROOT)} has outputs in cells {with_outputs}: strip them before committing"


# ------------------------------------------------------------------ what the notebooks' sources promise (cheap, static)

RELEASE = sorted((ROOT / "notebooks").glob("0[01]_*.ipynb"))
OURS = [p for p in SOLUTIONS if p.name[:2] in ("00", "01")] + RELEASE


def _code(path: Path) -> list[str]:
    return ["".join(c.source) for c in nbformat.read(path, as_version=4).cells if c.cell_type == "code"]


@pytest.mark.parametrize("path", OURS, ids=lambda p: f"{p.parent.name}/{p.stem}")
def test_warnings_stay_visible_and_the_budget_comes_from_the_recipe(path: Path) -> None:
    code = "\n".join(_code(path))
    assert "filterwarnings" not in code and "simplefilter" not in code  # a student needs to see F.mse_loss's warning
    assert "from course_il.recipe import profile" in code and "course_il import reproduce" not in code
    assert "reproduce.FAST" not in code and "reproduce.FULL" not in code


@pytest.mark.parametrize("path", OURS, ids=lambda p: f"{p.parent.name}/{p.stem}")
def test_the_release_opens_without_unsaved_changes(path: Path) -> None:
    # JupyterLab fills in a minimal language_info on opening, which marks the notebook as changed
    info = nbformat.read(path, as_version=4).metadata["language_info"]
    assert {"codemirror_mode", "file_extension", "mimetype", "nbconvert_exporter", "pygments_lexer", "version"} <= set(info)


@pytest.mark.parametrize("path", [p for p in OURS if p.name.startswith("01")], ids=lambda p: p.parent.name)
def test_experiments_say_in_one_sentence_that_an_exercise_is_not_done(path: Path) -> None:
    cells = _code(path)
    uses = [c for c in cells if any(name in c for name in ("run_bc(", "losses_", "result_one", "policy_one"))
            and "def fit" not in c]
    assert len(uses) >= 5
    for cell in uses:
        assert cell.lstrip().startswith("require(mse_bc_loss, fit)"), cell[:80]
    text = "\n".join(cells)
    assert "losses_wide" in text.split("result_wide =")[-1] or "np.mean(losses_wide" in text  # the wide net's loss
    assert '"none" if it ended' in text  # what the mode 'none' means


def test_written_answer_cells_are_marked() -> None:
    from autograder.grading.release import TEXT_STUB

    for path in [p for p in RELEASE if p.name.startswith("01")]:
        nb = nbformat.read(path, as_version=4)
        answers = [c for c in nb.cells if c.cell_type == "markdown" and c.metadata.get("nbgrader", {}).get("solution")]
        assert answers and all(c.source == TEXT_STUB for c in answers)
        questions = [nb.cells[i - 1].source for i, c in enumerate(nb.cells) if c in answers]
        assert all("graded by hand" in q and "cell below" in q for q in questions)
