"""The worker of ``course-il grade``: load a notebook, run one exercise's probes, write plain data.

``run(spec)`` runs inside the worker process that ``autograder.grading.supervisor``
sets up (limits, isolation); ``spec`` names the notebook, the exercise id, the
cases, the probe salt and ``result``, the file that receives JSON, rewritten
after every case so that a crash later leaves the earlier cases readable::

    {"cases": {"visible": {"status": "ok", "data": {...}}, ...}, "finished": true}
    {"cases": {"visible": {"status": "error", "exception": "NameError", "message": ..., "hint": ...,
                           "student_line": "cell 'fit', line 3", "student_cell": ..., "traceback": ...}}}
    {"load_error": {"message": ..., "cell_index": ..., "grade_id": ..., "lineno": ..., "line": ...}}

``skipped`` lists the load errors of cells the loader skipped (not this
exercise's own cells: the exercise is graded without them).

Only plain data crosses back (JSON, never pickle), and the parent validates it
(``autograder.grading.sandbox.validate_result``) before any judge reads it: the
student's code runs in this process and could have written anything.
``python -m autograder.grading.child SPEC.json RESULT.json`` runs it unsandboxed
(for debugging a check).
"""

from __future__ import annotations

import json
import os
import sys
import traceback
from pathlib import Path
from typing import Any


def _write(path: Path, payload: dict[str, Any]) -> None:
    tmp = path.with_suffix(".tmp")
    tmp.write_text(json.dumps(payload, allow_nan=True), encoding="utf-8")
    os.replace(tmp, path)  # atomic: the parent sees the old or the new file, never half of one


def _error_record(exc: BaseException, notebook: Path) -> dict[str, Any]:
    from course_il.exercises import NAME_ERROR_HINT, student_line

    where = student_line(exc, notebook)
    if isinstance(exc, SystemExit):
        message = f"your code called sys.exit({exc.code!r})" if exc.code is not None else "your code called sys.exit()"
    else:
        message = str(exc)
    memory = isinstance(exc, MemoryError) or "can't allocate memory" in message or "not enough memory" in message
    # In Jupyter every cell has run, here only the setup and exercise cells: a helper or an
    # import from another cell is the usual cause of a NameError that Jupyter never shows.
    hint = NAME_ERROR_HINT if isinstance(exc, NameError) else None
    # the student's frames only: the grader's own frames would only confuse
    frames = [f for f in traceback.extract_tb(exc.__traceback__) if f.filename.startswith("<cell ")]
    tb = "".join(traceback.format_list(frames)) + "".join(traceback.format_exception_only(type(exc), exc))
    return {
        "status": "error",
        "exception": type(exc).__name__,
        "message": message,
        "memory": memory,
        "hint": hint,
        "student_line": where.location if where else None,
        "student_cell": where.describe() if where else None,
        "traceback": tb,
    }


def run(spec: dict[str, Any]) -> int:
    """Load ``spec["notebook"]``, run the probes of ``spec["exercise"]`` and write ``spec["result"]``; exit code 0."""
    result_path = Path(spec["result"])
    notebook = Path(spec["notebook"])

    import warnings

    warnings.filterwarnings("ignore")
    import torch

    torch.set_num_threads(1)

    from autograder import contract
    from autograder.core import plain, set_probe_salt

    set_probe_salt(int(spec.get("salt", 0)))
    from course_il.exercises import ExerciseLoadError, ExerciseNotDone, is_stub, load

    exercise = contract.get(spec["exercise"])
    check = exercise.get_check()
    payload: dict[str, Any] = {"cases": {}, "finished": False}
    try:
        functions = load(notebook, check.functions)
    except ExerciseLoadError as exc:
        _write(result_path, {"load_error": {"message": str(exc), "cell_index": exc.cell_index, "grade_id": exc.grade_id,
                                            "lineno": exc.lineno, "line": exc.line}})
        return 0
    # cells skipped while loading (they did not compile or raised): reported, not fatal
    payload["skipped"] = [str(err) for err in functions.skipped]
    fns = tuple(functions[name] for name in check.functions)
    stubs = [name for name, fn in zip(check.functions, fns) if is_stub(fn)]
    if stubs:  # the release's stub, untouched: one sentence, as in the notebook
        payload["cases"][spec["cases"][0]] = {"status": "error", "exception": "ExerciseNotDone",
                                               "message": str(ExerciseNotDone(stubs)), "memory": False, "hint": None,
                                               "student_line": None, "student_cell": None, "traceback": ""}
        payload["finished"] = True
        _write(result_path, payload)
        return 0
    for case in spec["cases"]:
        try:
            data = plain(check.probe(*fns, hidden=case == "hidden"))
            json.dumps(data, allow_nan=True)  # fail here, not in the parent, if it is not JSON
            payload["cases"][case] = {"status": "ok", "data": data}
        except KeyboardInterrupt:
            raise
        except BaseException as exc:  # SystemExit too: sys.exit() in student code is the student's error
            payload["cases"][case] = _error_record(exc, notebook)
            _write(result_path, payload)
            break
        _write(result_path, payload)
    payload["finished"] = True
    _write(result_path, payload)
    return 0


def main(argv: list[str]) -> int:
    spec = json.loads(Path(argv[1]).read_text(encoding="utf-8"))
    return run({**spec, "result": argv[2]})


if __name__ == "__main__":
    # os._exit: skip interpreter teardown (and any atexit hook a student registered)
    code = main(sys.argv)
    sys.stdout.flush()
    sys.stderr.flush()
    os._exit(code)
