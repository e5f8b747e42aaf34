"""The exercise loader: which cells run, what comes back, and each error it gives."""

from __future__ import annotations

import traceback
import warnings
from pathlib import Path

import nbformat
import pytest
import torch

from course_il.exercises import (NAME_ERROR_HINT, ExerciseLoadError, exercise_cells, list_exercises, load,
                                  student_line, to_python)
from wrong.build import RELEASE_01, SOLUTION_01


def _nbgrader(grade_id: str, solution: bool = False, grade: bool = False, points: float | None = None,
              locked: bool = False) -> dict:
    meta = {"grade": grade, "grade_id": grade_id, "locked": locked, "schema_version": 3, "solution": solution, "task": False}
    if points is not None:
        meta["points"] = points
    return {"nbgrader": meta}


def make_notebook(path: Path, cells: list[tuple[str, str, dict]]) -> Path:
    """cells: (kind, source, metadata) with kind 'code' or 'markdown'."""
    nb = nbformat.v4.new_notebook()
    for kind, source, meta in cells:
        make = nbformat.v4.new_code_cell if kind == "code" else nbformat.v4.new_markdown_cell
        nb.cells.append(make(source, metadata=meta))
    nbformat.write(nb, str(path))
    return path


SETUP = ("code", "import math\nSCALE = 2.0", {"tags": ["setup"], **_nbgrader("setup", locked=True)})


def solution(grade_id: str, source: str) -> tuple[str, str, dict]:
    return ("code", source, _nbgrader(grade_id, solution=True))


def load_error(path: Path, cells: list[tuple[str, str, dict]]) -> ExerciseLoadError:
    """The error ``load`` gives on the notebook ``make_notebook(path, cells)`` (the test fails if it loads)."""
    with pytest.raises(ExerciseLoadError) as exc:
        load(make_notebook(path, cells))
    return exc.value


@pytest.fixture
def simple(tmp_path: Path) -> Path:
    return make_notebook(tmp_path / "simple.ipynb", [
        ("markdown", "# title", {}),
        SETUP,
        ("code", "raise RuntimeError('an experiment cell: must never run')", {}),
        solution("double", "def double(x):\n    return SCALE * x\n\ndef _helper():\n    return 1"),
        ("code", "assert double(1) == 2", _nbgrader("test_double", grade=True, points=2, locked=True)),
        solution("stub", "def stub(x):\n    # YOUR CODE HERE\n    raise NotImplementedError()"),
        ("markdown", "YOUR ANSWER HERE", _nbgrader("written", solution=True, grade=True, points=1)),
    ])


def test_load_runs_only_setup_and_solution_cells(simple: Path) -> None:
    ex = load(simple)
    # the experiment cell raises: had it run, load would have failed
    assert sorted(ex) == ["_helper", "double", "stub"]
    assert ex.double(3) == pytest.approx(6.0)        # sees the setup cell's SCALE
    assert ex["double"](0.5) == pytest.approx(1.0)
    assert ex.namespace["math"].pi == pytest.approx(3.14159, abs=1e-5)


def test_stub_loads_and_raises_when_called(simple: Path) -> None:
    ex = load(simple, ["stub"])
    with pytest.raises(NotImplementedError):
        ex.stub(1)


def test_names_select_and_order(simple: Path) -> None:
    ex = load(simple, ["stub", "double"])
    assert list(ex) == ["stub", "double"] and len(ex) == 2


def test_cells_run_in_order_in_a_fresh_namespace(tmp_path: Path) -> None:
    nb = make_notebook(tmp_path / "order.ipynb", [
        SETUP,
        solution("a", "counter = [1]\ndef f():\n    return counter[0]"),
        solution("b", "counter[0] += 10"),
    ])
    assert load(nb).f() == 11
    assert load(nb).f() == 11  # a second load starts from scratch


def test_missing_function_names_the_notebook_and_the_name(simple: Path) -> None:
    with pytest.raises(ExerciseLoadError, match=r"simple.ipynb defines no function `fit`: did you rename it") as exc:
        load(simple, ["double", "fit"])
    assert "`double`" in str(exc.value)  # says what it does define


def test_missing_function_on_attribute_access(simple: Path) -> None:
    ex = load(simple, ["double"])
    with pytest.raises(AttributeError, match="defines no function `nope`"):
        ex.nope
    with pytest.raises(KeyError, match="defines no function `nope`"):
        ex["nope"]


def test_file_missing(tmp_path: Path) -> None:
    with pytest.raises(ExerciseLoadError, match="does not exist"):
        load(tmp_path / "absent.ipynb")


@pytest.mark.parametrize("content, says", [
    ("{not json", "not valid JSON"),
    ('{"cells": 3}', "no 'cells' list"),
    ("[1, 2]", "no 'cells' list"),
])
def test_not_a_notebook(tmp_path: Path, content: str, says: str) -> None:
    path = tmp_path / "bad.ipynb"
    path.write_text(content)
    with pytest.raises(ExerciseLoadError, match=says):
        load(path)


def test_a_directory_is_not_a_notebook(tmp_path: Path) -> None:
    with pytest.raises(ExerciseLoadError, match="is a directory"):
        load(tmp_path)


def test_syntax_error_names_cell_and_line(tmp_path: Path) -> None:
    err = load_error(tmp_path / "syn.ipynb", [SETUP, solution("fit", "def fit(x):\n    y = x +\n    return y")])
    text = str(err)
    # named by grade_id and by the 1-based position a student counts in Jupyter
    assert "SyntaxError" in text and "cell 'fit' (cell 2 of the notebook), line 2" in text
    assert "y = x +" in text  # shows the offending line
    assert (err.cell_index, err.grade_id, err.lineno) == (1, "fit", 2)


def test_indentation_error_is_a_syntax_error_too(tmp_path: Path) -> None:
    nb = make_notebook(tmp_path / "ind.ipynb", [solution("f", "def f():\nreturn 1")])
    with pytest.raises(ExerciseLoadError, match=r"IndentationError in cell 'f' \(cell 1 of the notebook\), line 2"):
        load(nb)


def test_cell_that_raises_names_cell_exception_and_line(tmp_path: Path) -> None:
    err = load_error(tmp_path / "raises.ipynb", [SETUP, solution("loss", "def loss():\n    return 1\n\nvalue = 1 / 0\n")])
    text = str(err)
    assert "cell 'loss' (cell 2 of the notebook) raised ZeroDivisionError: division by zero, line 4" in text
    assert "value = 1 / 0" in text
    assert err.lineno == 4
    assert isinstance(err.__cause__, ZeroDivisionError)


def test_setup_cell_that_fails_is_a_load_error(tmp_path: Path) -> None:
    nb = make_notebook(tmp_path / "imp.ipynb", [
        ("code", "import no_such_module_xyz", {"tags": ["setup"]}),
        solution("f", "def f():\n    return 1"),
    ])
    with pytest.raises(ExerciseLoadError, match="raised ModuleNotFoundError: No module named 'no_such_module_xyz'"):
        load(nb)


def test_sys_exit_in_a_cell_is_a_load_error_not_an_exit(tmp_path: Path) -> None:
    nb = make_notebook(tmp_path / "exit.ipynb", [solution("f", "import sys\nsys.exit(3)")])
    with pytest.raises(ExerciseLoadError, match="called sys.exit"):
        load(nb)


def test_ipython_magics_are_skipped_with_line_numbers_kept(tmp_path: Path) -> None:
    nb = make_notebook(tmp_path / "magic.ipynb", [
        ("code", "%matplotlib inline\n!echo hi\nK = 3", {"tags": ["setup"]}),
        solution("f", "%timeit 1 + 1\ndef f():\n    return K * undefined_name"),
    ])
    ex = load(nb)
    with pytest.raises(NameError) as exc:
        ex.f()
    where = student_line(exc.value)
    assert where is not None and (where.grade_id, where.lineno) == ("f", 3)
    assert "K * undefined_name" in where.line


def test_a_cell_without_grade_id_is_named_by_its_position(tmp_path: Path) -> None:
    nb = make_notebook(tmp_path / "nogid.ipynb", [
        ("markdown", "# title", {}),
        ("code", "x = 1 / 0", {"tags": ["setup"]}),
    ])
    with pytest.raises(ExerciseLoadError, match=r"cell 2 of the notebook raised ZeroDivisionError"):
        load(nb)


def test_magics_only_at_statement_starts(tmp_path: Path) -> None:
    # valid Python whose lines begin with % or ! must survive: continuation lines and a docstring
    source = (
        "def differ(a, b):\n"
        '    """True when a and b differ.\n'
        "% a docstring line that starts with a percent sign\n"
        '    """\n'
        "    return (a\n"
        "!= b)\n"
        "\n"
        "def remainder(a, b):\n"
        "    return (a\n"
        "% b)\n"
    )
    assert to_python(source) == source
    ex = load(make_notebook(tmp_path / "cont.ipynb", [solution("f", source)]))
    assert ex.differ(1, 2) is True and ex.differ(3, 3) is False
    assert ex.remainder(7, 3) == 1
    assert "% a docstring line" in ex.differ.__doc__


def test_line_magics_and_shell_escapes_in_a_solution_cell_do_nothing(tmp_path: Path) -> None:
    nb = make_notebook(tmp_path / "magic2.ipynb", [
        SETUP,
        solution("f", "%matplotlib inline\n!pip list\nfiles = !ls\ndef f():\n    %time 1 + 1\n    return SCALE"),
    ])
    ex = load(nb)
    assert ex.f() == pytest.approx(2.0)  # the magic inside the function is a no-op call
    assert ex.namespace["files"] == []
    assert to_python("%matplotlib inline\nx = 1").count("\n") == 1  # one line per line


def test_cell_magics_keep_a_python_body_and_skip_the_others(tmp_path: Path) -> None:
    nb = make_notebook(tmp_path / "cellmagic.ipynb", [
        solution("timed", "\n%%time\ndef timed():\n    return 4"),
        solution("shell", "%%bash\necho this is not python\nls -l"),
    ])
    ex = load(nb)
    assert sorted(ex) == ["timed"] and ex.timed() == 4
    assert to_python("\n%%time\ndef g():\n    pass") == "\n\ndef g():\n    pass"  # line numbers kept


def test_load_does_not_leak_warning_filters_or_torch_threads(tmp_path: Path) -> None:
    nb = make_notebook(tmp_path / "leaky.ipynb", [
        ("code", "import warnings\nwarnings.filterwarnings('ignore')\nimport torch\ntorch.set_num_threads(3)",
         {"tags": ["setup"]}),
        solution("f", "def f():\n    return 1"),
    ])
    filters, threads = list(warnings.filters), torch.get_num_threads()
    assert load(nb).f() == 1
    assert warnings.filters == filters
    assert torch.get_num_threads() == threads
    with pytest.warns(UserWarning, match="still shown"):  # the caller's warnings still work
        warnings.warn("still shown", UserWarning)


def test_name_error_at_load_says_the_other_cells_do_not_run(tmp_path: Path) -> None:
    err = load_error(tmp_path / "helper.ipynb", [
        ("code", "def helper():\n    return 2", {}),  # an ordinary cell: Jupyter runs it, the grader does not
        solution("f", "FACTOR = helper()\ndef f():\n    return FACTOR"),
    ])
    assert "raised NameError: name 'helper' is not defined" in str(err)
    assert NAME_ERROR_HINT in str(err)


def test_traceback_shows_the_students_source(simple: Path) -> None:
    ex = load(simple)
    with pytest.raises(NotImplementedError) as exc:
        ex.stub(1)
    text = "".join(traceback.format_exception(exc.value))
    assert "raise NotImplementedError()" in text  # linecache knows the cell's lines
    where = student_line(exc.value, simple)
    assert where.location == "cell 'stub', line 3"
    assert (where.cell_index, where.number) == (5, 6)
    assert where.describe() == "cell 'stub' (cell 6 of the notebook), line 3: `raise NotImplementedError()`"
    assert "<cell 6 'stub' of simple.ipynb>" in text  # the traceback counts cells from 1 too


def test_student_line_is_none_outside_notebook_code() -> None:
    try:
        int("x")
    except ValueError as exc:
        assert student_line(exc) is None


def test_names_must_be_identifiers(simple: Path) -> None:
    with pytest.raises(ValueError, match="identifiers"):
        load(simple, ["not a name"])


def test_exercise_cells_and_listing(simple: Path) -> None:
    cells = exercise_cells(simple)
    kinds = [(c.kind, c.grade_id, c.points) for c in cells]
    assert kinds == [("setup", "setup", 0.0), ("solution", "double", 0.0), ("test", "test_double", 2.0),
                     ("solution", "stub", 0.0), ("manual", "written", 1.0)]
    assert list_exercises(simple) == {"double": "double", "_helper": "double", "stub": "stub"}


@pytest.mark.requires_solutions
def test_loads_the_course_solutions_and_the_release() -> None:
    ref = load(SOLUTION_01, ["mse_bc_loss", "fit"])
    net = torch.nn.Linear(2, 2)
    obs, act = torch.ones(3, 2), torch.zeros(3, 2)
    with torch.no_grad():
        net.weight.zero_(); net.bias.fill_(1.0)
    assert float(ref.mse_bc_loss(net, obs, act).detach()) == pytest.approx(2.0)  # each sample: 1^2 + 1^2
    stubs = load(RELEASE_01, ["mse_bc_loss", "fit"])
    with pytest.raises(NotImplementedError, match="mse_bc_loss"):
        stubs.mse_bc_loss(net, obs, act)


# ------------------------------------------------------------------ one broken cell costs only its own exercises


def test_asked_for_names_a_broken_cell_costs_only_its_functions(tmp_path: Path) -> None:
    nb = make_notebook(tmp_path / "partly.ipynb", [
        SETUP,
        solution("good", "def good(x):\n    return SCALE * x"),
        solution("broken", "def broken(x)\n    return x"),
        solution("later", "def later(x):\n    return good(x) + 1"),
    ])
    ex = load(nb, ["good", "later"])
    assert ex.good(1) == 2.0 and ex.later(1) == 3.0
    assert [e.grade_id for e in ex.skipped] == ["broken"]
    assert "SyntaxError in cell 'broken' (cell 3 of the notebook), line 1" in str(ex.skipped[0])
    assert ex.skipped[0].functions == ("broken",)  # known although the cell does not parse
    with pytest.raises(ExerciseLoadError, match=r"SyntaxError in cell 'broken' \(cell 3 of the notebook\), line 1") as exc:
        load(nb, ["broken"])  # the wanted function's own cell: its error is the reason
    assert exc.value.lineno == 1
    with pytest.raises(ExerciseLoadError, match="SyntaxError"):
        load(nb)  # without names every cell must load


def test_asked_for_names_only_the_cells_up_to_the_last_wanted_run(tmp_path: Path) -> None:
    nb = make_notebook(tmp_path / "order.ipynb", [
        SETUP,
        solution("first", "def first():\n    return 1"),
        solution("boom", "raise SystemExit('must not run: it comes after the wanted cell')"),
    ])
    ex = load(nb, ["first"])
    assert ex.first() == 1 and ex.skipped == []


def test_a_cell_that_raises_after_its_def_keeps_the_function_as_jupyter_does(tmp_path: Path) -> None:
    nb = make_notebook(tmp_path / "after.ipynb", [
        SETUP,
        solution("loss", "def loss():\n    return 1\n\nprint(undefined_name)\n"),
        solution("other", "undefined_call()\n\ndef other():\n    return 2\n"),
    ])
    ex = load(nb, ["loss"])
    assert ex.loss() == 1 and "NameError" in str(ex.skipped[0])
    with pytest.raises(ExerciseLoadError, match=r"cell 'other' \(cell 3 of the notebook\) raised NameError"):
        load(nb, ["other"])  # raised before its def: the function never existed, in Jupyter neither


def test_a_broken_setup_cell_is_fatal_even_for_one_function(tmp_path: Path) -> None:
    nb = make_notebook(tmp_path / "setup.ipynb", [
        ("code", "import no_such_module_xyz", {"tags": ["setup"]}),
        solution("f", "def f():\n    return 1"),
    ])
    with pytest.raises(ExerciseLoadError, match="No module named 'no_such_module_xyz'"):
        load(nb, ["f"])


@pytest.mark.requires_solutions
def test_stubs_are_told_in_one_sentence() -> None:
    from course_il.exercises import ExerciseNotDone, is_stub, require

    stubs = load(RELEASE_01, ["mse_bc_loss", "fit"])
    ref = load(SOLUTION_01, ["mse_bc_loss", "fit"])
    assert is_stub(stubs.fit) and is_stub(stubs.mse_bc_loss)
    assert not is_stub(ref.fit) and not is_stub(ref.mse_bc_loss) and not is_stub(len)
    require(ref.fit, ref.mse_bc_loss)  # done: nothing happens
    with pytest.raises(ExerciseNotDone) as exc:
        require(ref.mse_bc_loss, stubs.fit)
    assert str(exc.value) == "`fit` is not implemented yet: write it in the exercise cell above"
    assert exc.value._render_traceback_() == [f"ExerciseNotDone: {exc.value}"]  # IPython shows this line only
    with pytest.raises(ExerciseNotDone, match="`mse_bc_loss` and `fit` are not implemented yet"):
        require(stubs.mse_bc_loss, stubs.fit)
