"""Load the exercise functions of a notebook: the solutions' or a student's.

``load(notebook)`` reads an ``.ipynb`` file as JSON and executes, in a fresh
namespace and in notebook order, only

* the code cells tagged ``setup`` (imports, constants), and
* the nbgrader *solution* code cells (``metadata.nbgrader.solution == True``),

never the experiment, plotting or test cells. It returns the functions the
solution cells define, by name::

    ex = load("notebooks/01_behavior_cloning.ipynb")
    loss = ex.mse_bc_loss(policy, obs, act)      # or ex["mse_bc_loss"]

The same loader serves ``course-il grade`` (in a sandboxed child process), the
``autograder`` and the later notebooks' plug-ins (``GMMPolicy(log_prob_fn=ex.gmm_log_prob)``).

Every cell is compiled under a file name of its own (``<cell 9 'fit' of
01_behavior_cloning.ipynb>``: the cell's 1-based position in the notebook and its
nbgrader grade_id) whose source is registered with ``linecache``, so a traceback
from a student's function shows the student's line, and ``student_line(exc)``
can name it. Messages name a cell by its grade_id and, where a position is
shown, as "cell N of the notebook" counted from 1, as Jupyter users count.

IPython syntax (``%matplotlib inline``, ``!pip list``, ``x = !ls``, ``obj?``) is
turned into Python by IPython's own ``TransformerManager``, exactly as Jupyter
does, and the resulting ``get_ipython()`` calls do nothing: the loader defines
functions, it does not run shell commands or magics. A cell magic whose body is
Python (``%%time``, ``%%capture``, ``%%prun``) runs its body; any other cell
magic (``%%bash``, ``%%writefile``, ``%%timeit``, ...) is skipped, since its body
defines nothing in Jupyter either.

Asked for some functions (``load(nb, ["fit"])``), the loader runs only what
they need, as the notebook's own test cell would see it: the setup cells and
the solution cells up to the last one that defines a wanted function. A cell
that does not compile or raises is skipped and reported (``Exercises.skipped``),
so one broken cell costs only the exercises whose functions it should have
defined, as under ``nbgrader autograde``, which runs every cell and keeps going.
What a cell defined before it raised stays defined, as in Jupyter. Without
names, every cell must load (the first failure raises).

The cells run inside ``warnings.catch_warnings()``, and torch's thread count is
restored afterwards, so a setup cell's ``warnings.filterwarnings("ignore")`` or
``torch.set_num_threads(1)`` does not leak into the caller's process.
"""

from __future__ import annotations

import ast
import json
import linecache
import re
import sys
import traceback
import warnings
from collections.abc import Callable, Iterable, Iterator, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from types import TracebackType
from typing import Any

__all__ = [
    "CellInfo",
    "ExerciseLoadError",
    "ExerciseNotDone",
    "Exercises",
    "NAME_ERROR_HINT",
    "StudentLine",
    "cell_name",
    "defined_functions",
    "exercise_cells",
    "is_stub",
    "list_exercises",
    "load",
    "meant_functions",
    "read_notebook",
    "require",
    "student_line",
    "to_python",
]

SETUP_TAG = "setup"
# Why a name defined in Jupyter is missing under the grader (which skips the other cells).
NAME_ERROR_HINT = (
    "the grader runs only the setup cell and the exercise cells: keep the imports and helpers an exercise "
    "needs inside its own cell"
)

# File names given to compiled cells (the 1-based cell number a student counts, the grade_id);
# the pattern maps a traceback frame back to its cell.
_CELL_FILENAME = "<cell {number} '{grade_id}' of {name}>"
_CELL_FILENAME_RE = re.compile(r"^<cell (?P<number>\d+) '(?P<grade_id>[^']*)' of (?P<name>.+)>$")
# Cell magics whose body is Python that IPython runs in the user namespace (definitions persist).
_PYTHON_BODY_CELL_MAGICS = frozenset({"time", "capture", "prun"})


class ExerciseLoadError(Exception):
    """A notebook's exercises could not be loaded: the message says where and what to do.

    Attributes: ``notebook`` (path), ``cell_index`` (0-based, into the notebook's
    cells; messages show it counted from 1) and ``grade_id`` of the cell at fault
    (None when no cell is), ``lineno`` (line in that cell), ``line`` (its text) and
    ``functions`` (what that cell defines or, when it does not parse, means to define).
    """

    def __init__(
        self,
        message: str,
        notebook: str | Path,
        cell_index: int | None = None,
        grade_id: str | None = None,
        lineno: int | None = None,
        line: str | None = None,
    ):
        super().__init__(message)
        self.notebook = str(notebook)
        self.cell_index = cell_index
        self.grade_id = grade_id
        self.lineno = lineno
        self.line = line
        self.functions: tuple[str, ...] = ()  # what the cell at fault defines (or means to)


@dataclass(frozen=True)
class CellInfo:
    """One graded or loaded cell of a notebook.

    ``kind`` is ``"setup"`` (tagged setup cell), ``"solution"`` (nbgrader solution
    code cell), ``"test"`` (nbgrader autograder-test code cell) or ``"manual"``
    (manually graded answer: a solution cell that is also graded, usually markdown).
    ``functions`` are the top-level ``def`` names of a code cell, ``points`` the
    cell's nbgrader points (0 when it has none).
    """

    index: int
    kind: str
    grade_id: str | None
    cell_type: str
    points: float
    functions: tuple[str, ...]
    source: str


@dataclass(frozen=True)
class StudentLine:
    """Where in a notebook an exception arose.

    ``cell_index`` is the 0-based index into the notebook's cells (for code);
    messages show ``number``, the 1-based position a student counts. ``grade_id``
    is the cell's nbgrader id ("" when it has none), ``lineno`` the 1-based line
    in that cell and ``line`` its text.
    """

    cell_index: int
    grade_id: str
    lineno: int
    line: str
    notebook: str

    @property
    def number(self) -> int:
        """The cell's 1-based position in the notebook."""
        return self.cell_index + 1

    @property
    def location(self) -> str:
        """``cell 'fit', line 12`` (``cell 9 of the notebook, line 12`` when the cell has no grade_id)."""
        return f"{cell_name(self.cell_index, self.grade_id, position=False)}, line {self.lineno}"

    def describe(self) -> str:
        """``cell 'fit' (cell 9 of the notebook), line 12: `raise NotImplementedError()```."""
        return f"{cell_name(self.cell_index, self.grade_id)}, line {self.lineno}: `{self.line.strip()}`"


@dataclass
class Exercises(Mapping[str, Callable[..., Any]]):
    """The functions a notebook's solution cells define: a read-only mapping, with attribute access.

    ``namespace`` is the whole namespace the cells ran in (setup imports included);
    ``skipped`` the cells that did not compile or raised while loading (only when
    names were asked for: otherwise such a cell is an error), one
    ``ExerciseLoadError`` each, in notebook order.
    """

    notebook: Path
    functions: dict[str, Callable[..., Any]]
    namespace: dict[str, Any] = field(repr=False, default_factory=dict)
    skipped: list[ExerciseLoadError] = field(repr=False, default_factory=list)

    def __getitem__(self, name: str) -> Callable[..., Any]:
        try:
            return self.functions[name]
        except KeyError:
            raise KeyError(_missing_message(self.notebook, name, self.functions)) from None

    def __getattr__(self, name: str) -> Callable[..., Any]:
        if name.startswith("__") or name in ("notebook", "functions", "namespace", "skipped"):
            raise AttributeError(name)
        try:
            return self.functions[name]
        except KeyError:
            raise AttributeError(_missing_message(self.notebook, name, self.functions)) from None

    def __iter__(self) -> Iterator[str]:
        return iter(self.functions)

    def __len__(self) -> int:
        return len(self.functions)

    def __repr__(self) -> str:
        return f"Exercises({self.notebook.name}: {', '.join(self.functions) or 'no functions'})"


class ExerciseNotDone(Exception):
    """An exercise function is still the release's stub: said in one sentence.

    In Jupyter (IPython) it shows as that sentence alone, without a traceback
    (``_render_traceback_``); the cell still ends with an error, so nbgrader gives
    its test cell no points.
    """

    def __init__(self, names: Iterable[str] | str):
        self.names = (names,) if isinstance(names, str) else tuple(names)
        quoted = [f"`{n}`" for n in self.names]
        shown = quoted[0] if len(quoted) == 1 else ", ".join(quoted[:-1]) + " and " + quoted[-1]
        verb = "is" if len(self.names) == 1 else "are"
        where = "it in the exercise cell above" if len(self.names) == 1 else "them in their exercise cells above"
        super().__init__(f"{shown} {verb} not implemented yet: write {where}")

    def _render_traceback_(self) -> list[str]:
        return [f"{type(self).__name__}: {self}"]


def is_stub(fn: Callable[..., Any]) -> bool:
    """True for a function whose body only raises ``NotImplementedError`` (an exercise not done yet)."""
    code = getattr(fn, "__code__", None)
    if code is None:
        return False
    names = set(code.co_names)
    return "NotImplementedError" in names and names <= {"NotImplementedError"}


def require(*functions: Callable[..., Any]) -> None:
    """Raise ``ExerciseNotDone`` (one sentence) if any of ``functions`` is still a stub.

    The first line of an experiment cell that runs the student's functions, so an
    unfinished exercise stops it with that sentence instead of a traceback.
    """
    missing = [getattr(fn, "__name__", repr(fn)) for fn in functions if is_stub(fn)]
    if missing:
        raise ExerciseNotDone(missing)


# ------------------------------------------------------------------ reading


def read_notebook(notebook: str | Path) -> dict[str, Any]:
    """The notebook as a JSON dict (nbformat 4); raises ``ExerciseLoadError`` if it is not one."""
    path = Path(notebook)
    if not path.exists():
        raise ExerciseLoadError(f"notebook {path} does not exist (looked in {Path.cwd()}): check the path and the folder you are in", path)
    if path.is_dir():
        raise ExerciseLoadError(f"{path} is a directory, not a notebook: give the .ipynb file inside it", path)
    try:
        text = path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise ExerciseLoadError(f"cannot read notebook {path}: {exc}", path) from None
    try:
        nb = json.loads(text)
    except json.JSONDecodeError as exc:
        raise ExerciseLoadError(
            f"{path} is not a notebook: it is not valid JSON ({exc.msg} at line {exc.lineno}). "
            "Was it saved from Jupyter? A half-written or hand-edited file can be recovered from its checkpoint "
            "(.ipynb_checkpoints/) or by downloading it again.",
            path,
        ) from None
    if not isinstance(nb, dict) or not isinstance(nb.get("cells"), list):
        raise ExerciseLoadError(f"{path} is not a Jupyter notebook: its JSON has no 'cells' list", path)
    if nb.get("nbformat", 4) < 4:
        raise ExerciseLoadError(
            f"{path} is in the old notebook format {nb.get('nbformat')}; open and save it with a current Jupyter", path
        )
    return nb


def _source(cell: dict[str, Any]) -> str:
    src = cell.get("source", "")
    return "".join(src) if isinstance(src, list) else str(src)


def _nbgrader(cell: dict[str, Any]) -> dict[str, Any]:
    meta = cell.get("metadata") or {}
    nbg = meta.get("nbgrader") or {}
    return nbg if isinstance(nbg, dict) else {}


def _tags(cell: dict[str, Any]) -> list[str]:
    tags = (cell.get("metadata") or {}).get("tags") or []
    return list(tags) if isinstance(tags, list) else []


def _cell_kind(cell: dict[str, Any]) -> str | None:
    nbg = _nbgrader(cell)
    code = cell.get("cell_type") == "code"
    if code and SETUP_TAG in _tags(cell):
        return "setup"
    if nbg.get("solution") and nbg.get("grade"):
        return "manual" if not code else "solution"
    if nbg.get("solution") and code:
        return "solution"
    if nbg.get("grade") and code:
        return "test"
    return None


_DEF_LINE_RE = re.compile(r"^(?:async\s+)?def\s+([A-Za-z_]\w*)", re.MULTILINE)


def defined_functions(source: str) -> tuple[str, ...]:
    """Names of the top-level functions a cell defines (empty when it does not parse)."""
    try:
        tree = ast.parse(to_python(source))
    except SyntaxError:
        return ()
    return tuple(n.name for n in tree.body if isinstance(n, (ast.FunctionDef, ast.AsyncFunctionDef)))


def meant_functions(source: str) -> tuple[str, ...]:
    """The top-level functions a cell defines or, when it does not parse, the ``def`` lines at
    its left margin say it means to define: which exercise a broken cell belongs to."""
    return defined_functions(source) or tuple(dict.fromkeys(_DEF_LINE_RE.findall(source)))


def exercise_cells(notebook: str | Path | dict[str, Any]) -> list[CellInfo]:
    """The setup, solution, test and manually graded cells of a notebook, in order."""
    nb = notebook if isinstance(notebook, dict) else read_notebook(notebook)
    cells = []
    for index, cell in enumerate(nb["cells"]):
        kind = _cell_kind(cell)
        if kind is None:
            continue
        nbg = _nbgrader(cell)
        source = _source(cell)
        code = cell.get("cell_type") == "code"
        cells.append(
            CellInfo(
                index=index,
                kind=kind,
                grade_id=nbg.get("grade_id"),
                cell_type=str(cell.get("cell_type")),
                points=float(nbg.get("points", 0) or 0) if nbg.get("grade") else 0.0,
                functions=defined_functions(source) if code and kind in ("setup", "solution") else (),
                source=source,
            )
        )
    return cells


def list_exercises(notebook: str | Path) -> dict[str, str]:
    """Exercise functions a notebook defines in its solution cells: ``{function: grade_id of its cell}``
    (``cell N of the notebook`` for a cell without a grade_id)."""
    return {
        fn: (cell.grade_id or cell_name(cell.index, None))
        for cell in exercise_cells(notebook)
        if cell.kind == "solution"
        for fn in cell.functions
    }


# ------------------------------------------------------------------ loading


class _NoShell:
    """What ``get_ipython()`` returns to loaded cells: magics and shell escapes do nothing.

    ``x = !ls`` gets an empty list, every other call ``None``.
    """

    def getoutput(self, *args: Any, **kwargs: Any) -> list[str]:
        return []

    def __getattr__(self, name: str) -> Callable[..., None]:
        if name.startswith("__"):
            raise AttributeError(name)
        return lambda *args, **kwargs: None


_NO_SHELL = _NoShell()
_transformer: Any = None


def to_python(source: str) -> str:
    """A cell's source as plain Python, with its line numbers kept.

    IPython syntax becomes ``get_ipython()`` calls, by IPython's own
    ``TransformerManager`` (which finds magics only at the start of a statement,
    so a continuation line beginning with ``!=`` or ``%`` and a docstring line
    beginning with ``%`` stay as they are). A leading ``%%time`` / ``%%capture`` /
    ``%%prun`` line is blanked and its Python body kept; a cell under any other
    cell magic becomes empty lines.
    """
    global _transformer
    lines = source.split("\n")
    # IPython drops leading empty lines; keep them so that line numbers match the cell
    lead = next((i for i, line in enumerate(lines) if line.strip()), len(lines))
    body = lines[lead:]
    if body and body[0].startswith("%%"):
        magic = body[0][2:].split(maxsplit=1)[0] if body[0][2:].strip() else ""
        if magic not in _PYTHON_BODY_CELL_MAGICS:
            return "\n" * (len(lines) - 1)
        body = ["", *body[1:]]
    rest = "\n".join(body)
    if not any(line.lstrip()[:1] in ("%", "!") or line.rstrip().endswith("?") for line in body) and not (
        body and body[0][:1].isspace()
    ):
        converted = rest  # nothing IPython would change: skip importing it
    else:
        if _transformer is None:
            from IPython.core.inputtransformer2 import TransformerManager

            _transformer = TransformerManager()
        converted = _transformer.transform_cell(rest)
        if not rest.endswith("\n") and converted.endswith("\n"):
            converted = converted[:-1]
    return "\n" * lead + converted


def cell_name(index: int, grade_id: str | None, position: bool = True) -> str:
    """How messages name a cell: ``cell 'fit' (cell 9 of the notebook)`` for the 0-based ``index`` 8.

    Without a grade_id it is ``cell 9 of the notebook``; ``position=False`` drops
    the position when there is a grade_id (``cell 'fit'``).
    """
    if not grade_id:
        return f"cell {index + 1} of the notebook"
    return f"cell '{grade_id}' (cell {index + 1} of the notebook)" if position else f"cell '{grade_id}'"


def _cell_filename(index: int, grade_id: str | None, notebook: Path) -> str:
    return _CELL_FILENAME.format(number=index + 1, grade_id=grade_id or "", name=notebook.name)


def _register_source(filename: str, source: str) -> None:
    lines = [line + "\n" for line in source.split("\n")]
    # mtime None: linecache.checkcache keeps the entry although no such file exists.
    linecache.cache[filename] = (len(source), None, lines, filename)


def student_line(exc: BaseException, notebook: str | Path | None = None) -> StudentLine | None:
    """The innermost traceback frame of ``exc`` that lies in a loaded notebook cell, or None.

    ``notebook`` restricts the search to cells of that notebook (by file name).
    """
    tb: TracebackType | None = exc.__traceback__
    found: StudentLine | None = None
    want = Path(notebook).name if notebook is not None else None
    for frame, lineno in traceback.walk_tb(tb):
        m = _CELL_FILENAME_RE.match(frame.f_code.co_filename)
        if m and (want is None or m["name"] == want):
            text = linecache.getline(frame.f_code.co_filename, lineno)
            found = StudentLine(int(m["number"]) - 1, m["grade_id"], lineno, text.rstrip("\n"), m["name"])
    if found is None and isinstance(exc, SyntaxError) and exc.filename:
        m = _CELL_FILENAME_RE.match(exc.filename)
        if m and exc.lineno:
            found = StudentLine(int(m["number"]) - 1, m["grade_id"], exc.lineno, (exc.text or "").rstrip("\n"), m["name"])
    return found


def _missing_message(notebook: Path, name: str, defined: Iterable[str]) -> str:
    defined = sorted(defined)
    have = f"its solution cells define {', '.join(f'`{d}`' for d in defined)}" if defined else "its solution cells define no functions"
    return (
        f"notebook {notebook.name} defines no function `{name}`: did you rename it or delete its cell? "
        f"({have}; keep the name and signature the exercise cell gives)"
    )


def load(notebook: str | Path, names: Iterable[str] | None = None) -> Exercises:
    """Execute a notebook's setup and solution cells in a fresh namespace; return its functions.

    Args:
        notebook: path of an ``.ipynb`` file (a ``solutions/`` source or a student's copy).
        names: the functions required (e.g. ``["mse_bc_loss", "fit"]``); ``None``
            returns every function the solution cells define.

    Returns:
        ``Exercises``: a mapping name -> function (``ex["fit"]`` or ``ex.fit``).

    With ``names``, only the setup cells and the solution cells up to the last one
    that defines a wanted function run; a solution cell that does not compile or
    raises is skipped (listed in ``Exercises.skipped``) unless a wanted function
    is missing because of it.

    Raises:
        ExerciseLoadError: the file is missing or not a notebook; a setup cell has
            a syntax error or raises; a required function is not defined (when its
            cell failed, the message is that cell's error: name by grade_id and
            1-based position, and the line). Without ``names``, any solution cell
            that fails. A stub that raises ``NotImplementedError`` *when called*
            loads fine.
    """
    path = Path(notebook)
    nb = read_notebook(path)
    wanted = list(names) if names is not None else None
    if wanted is not None:
        bad = [n for n in wanted if not isinstance(n, str) or not n.isidentifier()]
        if bad:
            raise ValueError(f"names must be Python identifiers (function names), got {bad!r}")

    module_name = "exercises_" + re.sub(r"\W", "_", path.stem)
    namespace: dict[str, Any] = {"__name__": module_name, "get_ipython": lambda: _NO_SHELL}
    # The cells run as in a fresh kernel, but this is the caller's process: what a setup cell
    # sets globally (warning filters, torch's thread count) is put back afterwards.
    torch = sys.modules.get("torch")
    threads = torch.get_num_threads() if torch is not None else None
    skipped: list[ExerciseLoadError] = []
    try:
        with warnings.catch_warnings():
            defined = _run_cells(path, nb, namespace, wanted, skipped)
    finally:
        if torch is not None and torch.get_num_threads() != threads:
            torch.set_num_threads(threads)

    if wanted is None:
        return Exercises(path, defined, namespace)
    functions: dict[str, Callable[..., Any]] = {}
    for name in wanted:
        obj = defined.get(name, namespace.get(name))
        if not callable(obj):
            # the cell that was to define it failed: its error is the reason
            for problem in skipped:
                if name in problem.functions:
                    raise problem
            raise ExerciseLoadError(_missing_message(path, name, defined), path)
        functions[name] = obj
    return Exercises(path, functions, namespace, skipped)


def _cell_error(path: Path, cell: CellInfo, exc: BaseException) -> ExerciseLoadError:
    """The ``ExerciseLoadError`` of a cell that does not compile (``SyntaxError``) or raised ``exc``."""
    where = cell_name(cell.index, cell.grade_id)
    if isinstance(exc, SyntaxError) and exc.filename == _cell_filename(cell.index, cell.grade_id, path):
        line = (exc.text or "").rstrip("\n")
        col = f", column {exc.offset}" if exc.offset else ""
        err = ExerciseLoadError(
            f"{path.name}: {type(exc).__name__} in {where}, line {exc.lineno}{col}: {exc.msg}\n"
            f"    {line.strip()}\n"
            "Fix this line (in Jupyter, run the cell to see the same error) and save the notebook.",
            path, cell.index, cell.grade_id, exc.lineno, line,
        )
    else:
        where_line = student_line(exc, path)
        at = f", line {where_line.lineno}:\n    {where_line.line.strip()}" if where_line else ""
        kind = "called sys.exit()" if isinstance(exc, SystemExit) else f"raised {type(exc).__name__}: {exc}"
        if isinstance(exc, SystemExit):
            hint = "a cell that runs at import time must not exit"
        elif isinstance(exc, NameError):
            hint = NAME_ERROR_HINT
        else:
            hint = "run the setup cell and this cell in Jupyter to see the full error; a cell should only define functions"
        err = ExerciseLoadError(
            f"{path.name}: {where} {kind}{at}\n({hint})",
            path, cell.index, cell.grade_id,
            where_line.lineno if where_line else None,
            where_line.line if where_line else None,
        )
        err.__cause__ = exc
    err.functions = meant_functions(cell.source)
    return err


def _run_cells(path: Path, nb: dict[str, Any], namespace: dict[str, Any], wanted: list[str] | None = None,
               skipped: list[ExerciseLoadError] | None = None) -> dict[str, Callable[..., Any]]:
    """Execute the setup and solution code cells of ``nb`` in ``namespace``; the solution cells' functions.

    ``wanted`` None: every cell, the first failure raises. Otherwise the solution
    cells up to the last that (means to) define a wanted function, each failure
    appended to ``skipped``; a failing setup cell still raises.
    """
    defined: dict[str, Callable[..., Any]] = {}
    cells = [c for c in exercise_cells(nb) if c.kind in ("setup", "solution") and c.cell_type == "code"]
    if wanted is not None:
        last = max((i for i, c in enumerate(cells) if c.kind == "solution" and set(wanted) & set(meant_functions(c.source))),
                   default=len(cells) - 1)
        cells = cells[: last + 1]
    for cell in cells:
        filename = _cell_filename(cell.index, cell.grade_id, path)
        _register_source(filename, cell.source)
        try:
            code = compile(to_python(cell.source), filename, "exec", dont_inherit=True)
            exec(code, namespace)
        except KeyboardInterrupt:
            raise
        except BaseException as exc:  # SystemExit too: a cell must not end the grader
            err = _cell_error(path, cell, exc)
            if wanted is None or cell.kind == "setup" or skipped is None:
                if isinstance(exc, SyntaxError):
                    raise err from None
                raise err from exc
            skipped.append(err)
        if cell.kind == "solution":
            for fn in meant_functions(cell.source):
                obj = namespace.get(fn)
                if callable(obj):
                    defined[fn] = obj
    return defined
