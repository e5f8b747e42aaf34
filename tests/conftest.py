"""Shared helpers of the kit's tests.

The tests stand by subject, as the packages do: ``tests/kit`` (the library: envs, experts, data, policies,
training, evaluation, recipes, the experiments and the CLI), ``tests/checks`` (the autograder's checks: one
``test_checks_NN.py`` per checks module, the one wrong-answer test over every corpus, stand-ins, what a failing
check cell shows), ``tests/grading`` (the grader: ``course-il grade``, the sandbox, timeouts, hostile
submissions, Gradescope, the release), ``tests/notebooks`` (the notebooks run top to bottom, the nbgrader round
trips, the instructors' walkthrough, a student's copy), ``tests/browser`` (notebook 08's widget in JupyterLab,
``make test-browser``) and ``tests/test_architecture.py`` (the import rules of both packages). Shared helpers sit
beside this file and are imported by name (pytest puts this folder on ``sys.path``): ``wrong`` (the wrong-answer
corpora and the notebook copies made from the solutions), ``nbgrader_course``; a subject's own helpers sit in its
folder (``tests/kit/env_testing.py``, ``tests/grading/hostile``). Test modules' names are unique across folders.

``requires_solutions``: a test that needs the instructor's ``solutions/`` (the
reference notebooks) is skipped, with a reason that says so, in a student copy
of the repository that has no ``solutions/`` folder (the README tells
instructors to hand out such a copy, or a wheel)::

    import pytest

    pytestmark = pytest.mark.requires_solutions                  # every test of the module
    @pytest.mark.requires_solutions                              # one test: solutions/ (any notebook)
    @pytest.mark.requires_solutions("02_gaussian_mixtures")      # one test: that solutions notebook

Module-level code must not read ``solutions/`` (it runs before any skip): read
it inside the tests or fixtures. ``have_solutions()`` answers the same
question in code.

``exhaustive``: the full matrix of a corpus (every hostile case on every
exercise) beyond the part ``make test`` runs; skipped unless pytest gets
``--exhaustive`` (``make test-all``).

``requires_nbgrader``: a test that runs nbgrader (``course-il assign``, the
autograde round trip) is skipped where nbgrader, the instructor extra
(``pip install 'course_il[instructor]'``), is not installed.

``autograded_01`` and ``autograded_notebook``: nbgrader course directories autograded once per session
and shared by the tests that read them (tests/nbgrader_course.py says what is in them). They are
defined here, once: a fixture imported into two test modules would be two fixtures, each built.
"""

from __future__ import annotations

import importlib.util
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
SOLUTIONS = ROOT / "solutions"


def have_solutions(notebook: str | None = None) -> bool:
    """Does this copy hold ``solutions/`` (or ``solutions/<notebook>.ipynb``)?"""
    if notebook is None:
        return SOLUTIONS.is_dir() and any(SOLUTIONS.glob("*.ipynb"))
    return (SOLUTIONS / f"{Path(notebook).stem}.ipynb").is_file()


def skip_reason(notebook: str | None = None) -> str:
    what = f"solutions/{Path(notebook).stem}.ipynb" if notebook else "solutions/"
    return (f"needs {what}, the instructor's reference notebooks: this copy has none "
            "(a student copy; the test runs in the instructor's repository)")


def pytest_addoption(parser: pytest.Parser) -> None:
    parser.addoption("--exhaustive", action="store_true", default=False,
                     help="also run the tests marked exhaustive (full corpus matrices; make test-all)")


def pytest_configure(config: pytest.Config) -> None:
    config.addinivalue_line(
        "markers", "exhaustive: the rest of a corpus matrix; run only with --exhaustive (make test-all)")
    config.addinivalue_line(
        "markers", "requires_nbgrader: runs nbgrader (the instructor extra); skipped where it is not installed")
    config.addinivalue_line(
        "markers",
        "requires_solutions(notebook=None): needs solutions/ (or solutions/<notebook>.ipynb); skipped with that "
        "reason in a copy without it",
    )


# make test runs two pytest-xdist workers with --dist loadgroup. The tests of one group run in one worker:
# those reading a session's nbgrader course directories (built once per worker that asks), and the grading
# tests that measure time against deadlines, which a neighbour's training would otherwise slow.
# (measured on a loaded two-core machine: the 02-07 course directory's tests take about 10 minutes, notebook 01's
# about 4, the rest of the suite about 30 between them: each course directory is a group, the rest balances)
XDIST_GROUPS = {
    "nbgrader_01": ("test_nbgrader_feedback", "test_nbgrader_roundtrip"),
    "nbgrader_02_07": ("test_nbgrader_notebooks", "test_notebooks", "test_gmm_grading"),
    "grading_clock": ("test_batch", "test_sandbox", "test_timeouts", "test_hostile",
                      "test_checks_01", "test_checks_02", "test_checks_03"),
}
_GROUP_OF = {module: group for group, modules in XDIST_GROUPS.items() for module in modules}
_UNKNOWN = sorted(m for m in _GROUP_OF if not any(Path(__file__).parent.glob(f"*/{m}.py")))
assert not _UNKNOWN, f"XDIST_GROUPS names test modules that do not exist (moved or renamed?): {_UNKNOWN}"


def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    nbgrader = importlib.util.find_spec("nbgrader") is not None
    exhaustive = config.getoption("--exhaustive")
    for item in items:
        group = _GROUP_OF.get(item.path.stem)
        if group and not item.get_closest_marker("xdist_group"):
            item.add_marker(pytest.mark.xdist_group(group))
        if not exhaustive and item.get_closest_marker("exhaustive"):
            item.add_marker(pytest.mark.skip(reason="part of the full matrix: run with --exhaustive (make test-all)"))
        if not nbgrader and item.get_closest_marker("requires_nbgrader"):
            item.add_marker(pytest.mark.skip(reason="needs nbgrader, the instructor extra: "
                                                    "pip install 'course_il[instructor]'"))
        for mark in item.iter_markers("requires_solutions"):
            notebook = mark.args[0] if mark.args else mark.kwargs.get("notebook")
            if not have_solutions(notebook):
                item.add_marker(pytest.mark.skip(reason=skip_reason(notebook)))
                break


@pytest.fixture(autouse=True)
def _one_torch_thread():
    """Every test runs torch on one thread (the kit's small networks are fastest so, and OpenMP's busy-waiting
    threads would stall a notebook kernel or grader child running beside the test); the count is restored after."""
    import torch

    before = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(before)


@pytest.fixture(scope="session")
def autograded_01(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """Notebook 01's course directory: three students autograded, feedback generated (tests/nbgrader_course.py)."""
    from nbgrader_course import build_autograded_01

    return build_autograded_01(tmp_path_factory.mktemp("nbgrader_01"))


@pytest.fixture(scope="session")
def autograded_notebook(tmp_path_factory: pytest.TempPathFactory):
    """``autograded_notebook(name)``: that notebook's two students in the shared course directory of notebooks
    02 to 07, autograded on first use and kept for the session (``nbgrader_course.Autograded``)."""
    from nbgrader_course import AUTOGRADED, build_autograded, build_released

    built: dict = {}

    def once(key: str, make):
        if key not in built:
            try:
                built[key] = make()
            except Exception as exc:  # the next test that asks gets the same failure, without a second run
                built[key] = exc
        if isinstance(built[key], Exception):
            raise built[key]
        return built[key]

    def get(name: str):
        assert name in AUTOGRADED, f"{name}: not one of the shared autograded notebooks {AUTOGRADED}"
        course = once("course", lambda: build_released(tmp_path_factory.mktemp("nbgrader_02_07")))
        return once(name, lambda: build_autograded(course, name))

    return get
