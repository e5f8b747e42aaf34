"""Reports of a grading run: the terminal table and Gradescope's ``results.json``.

Gradescope grades one *submission* at a time and reads one ``results.json`` for
it, so ``gradescope_results`` takes the result of one notebook file;
``results_file_names`` names one results file per submission when a whole class
is graded at once (``course-il grade ... --json-dir DIR``).
"""

from __future__ import annotations

import json
import os
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from autograder.core import in_terminal
from autograder.grading.runner import NotebookResult

_SUMMARY_WIDTH = 100
_FORMATS = {"points": "g", "score": "g"}


def _clip(text: str, width: int) -> str:
    return text if len(text) <= width else text[: width - 3] + "..."


def _status(r: Any) -> str:
    """The status a heading shows: ``not done`` for an exercise still the release's stub (its status is error)."""
    return "not done" if r.summary.startswith("not done") else r.status


def _summary(r: Any) -> str:
    """The table's one line: for an exercise not done yet, what is missing (where to write it follows below)."""
    return r.summary.split(": write ")[0] if r.summary.startswith("not done") else r.summary


def _text(r: Any, text: str) -> str:
    """A message as a terminal shows it: where to write an exercise not done yet, by notebook and function."""
    return in_terminal(text, r.exercise.notebook, r.exercise.functions)


def score_rows(result: NotebookResult) -> list[dict[str, Any]]:
    """One row per exercise (``exercise``, ``points``, ``score``, ``status``) and a ``total`` row,
    for ``course_il.evaluate.format_table``."""
    rows: list[dict[str, Any]] = [
        {"exercise": r.exercise.id, "points": r.max_score, "score": r.score, "status": _clip(_summary(r), _SUMMARY_WIDTH)}
        for r in result.results
    ]
    pct = 100.0 * result.score / result.max_score if result.max_score else 0.0
    rows.append({"exercise": "total", "points": result.max_score, "score": result.score,
                 "status": f"{pct:.0f} %  ({result.seconds:.1f} s)"})
    return rows


def format_result(result: NotebookResult) -> str:
    """Table (exercise, points, score, status), the total, then the full message of each miss.

    A file that could not be graded shows its error first (and, when its name says
    which assignment it is, that assignment's exercises at 0 points).
    """
    from course_il.evaluate import format_table

    salt = getattr(result, "salt", None)
    title = f"{result.path}  ({result.notebook or 'not graded'}{f', probe salt {salt}' if salt else ''})"
    if result.error is not None and not result.results:
        return "\n".join([title, f"could not be graded: {result.error}", "total  0 points"])
    table = format_table(score_rows(result), ["exercise", "points", "score", "status"], formats=_FORMATS)
    out = [title, table]
    if result.error is not None:
        out += ["", f"--- could not be graded: {result.error}"]
        return "\n".join(out)
    for r in (r for r in result.results if r.status != "passed"):
        out += ["", f"--- {r.exercise.id} ({r.exercise.function}): {_status(r)}", _text(r, r.message.rstrip() or r.summary)]
    shown = {r.message for r in result.results}
    for message in (m for m in result.skipped if m not in shown):
        out += ["", "--- note: a cell was skipped (it cost only the exercises it defines)", message.rstrip()]
    return "\n".join(out)


def gradescope_results(result: NotebookResult) -> dict[str, Any]:
    """Gradescope's results.json of one submission: top-level ``score``, ``execution_time`` (seconds of
    grading) and ``tests``.

    Each test has ``name`` (the exercise id and its function names, e.g.
    ``01.fit (fit)``), ``score``, ``max_score``, ``status`` and ``output`` (the
    feedback). A file that could not be graded gives score 0 with its error as
    the top-level ``output``.
    """
    tests = [
        {
            "name": f"{r.exercise.id} ({r.exercise.function})",
            "score": r.score,
            "max_score": r.max_score,
            "status": "passed" if r.status == "passed" else "failed",
            "output": _text(r, r.message.strip() or r.summary),
            "visibility": "visible",
        }
        for r in result.results
    ]
    if result.error is not None:
        output = f"{result.path.name} could not be graded: {result.error}"
    else:
        output = f"{result.path.name}: {result.score:g} / {result.max_score:g} points"
        if getattr(result, "salt", None):
            output += f" (probe salt {result.salt}: regrade exactly with --salt {result.salt})"
    return {"score": result.score, "execution_time": int(round(result.seconds)), "output": output,
            "visibility": "visible", "stdout_visibility": "hidden", "tests": tests}


def write_gradescope(result: NotebookResult, path: str | Path) -> Path:
    """Write ``gradescope_results(result)`` to ``path`` (creating its folder)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(gradescope_results(result), indent=1) + "\n", encoding="utf-8")
    return path


def results_file_names(paths: Sequence[str | Path]) -> dict[Path, str]:
    """One results file name per submission, from its path relative to the folder all of them share.

    ``submissions/alice/01_behavior_cloning.ipynb`` and ``submissions/bob/01_behavior_cloning.ipynb``
    give ``alice__01_behavior_cloning.json`` and ``bob__01_behavior_cloning.json``. Raises
    ``ValueError`` when two files would get the same name (the same file given twice, or
    names that already contain ``__``).
    """
    resolved = [Path(p).resolve() for p in paths]
    if not resolved:
        return {}
    common = Path(os.path.commonpath([str(p.parent) for p in resolved]))
    names: dict[Path, str] = {}
    seen: dict[str, Path] = {}
    for given, full in zip(paths, resolved):
        rel = full.relative_to(common).with_suffix("")
        name = "__".join(rel.parts) + ".json"
        if name in seen:
            raise ValueError(f"{given} and {seen[name]} would both be written to {name}: "
                             "give each submission once, in folders of their own")
        seen[name] = Path(given)
        names[Path(given)] = name
    return names
