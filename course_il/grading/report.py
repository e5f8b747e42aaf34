"""Reports of a grading run: the terminal table and Gradescope's ``results.json``."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from course_il.grading.runner import NotebookResult

_SUMMARY_WIDTH = 100


def _clip(text: str, width: int) -> str:
    return text if len(text) <= width else text[: width - 3] + "..."


def format_result(result: NotebookResult) -> str:
    """Table (exercise, points, score, status), the total, then the full message of each miss."""
    rows = [(r.exercise.id, f"{r.max_score:g}", f"{r.score:g}", _clip(r.summary, _SUMMARY_WIDTH)) for r in result.results]
    head = ("exercise", "points", "score", "status")
    widths = [max(len(row[i]) for row in [head, *rows]) for i in range(3)]

    def line(row: tuple[str, ...]) -> str:
        return f"{row[0]:<{widths[0]}}  {row[1]:>{widths[1]}}  {row[2]:>{widths[2]}}  {row[3]}".rstrip()

    pct = 100.0 * result.score / result.max_score if result.max_score else 0.0
    out = [f"{result.path}  ({result.notebook})", line(head), line(tuple("-" * w for w in [*widths, 6])),
           *map(line, rows),
           line(("total", f"{result.max_score:g}", f"{result.score:g}", f"{pct:.0f} %  ({result.seconds:.1f} s)"))]
    misses = [r for r in result.results if r.status != "passed"]
    for r in misses:
        out += ["", f"--- {r.exercise.id} ({r.exercise.function}): {r.status}", r.message.rstrip() or r.summary]
    return "\n".join(out)


def gradescope_results(results: list[NotebookResult]) -> dict[str, Any]:
    """Gradescope's results.json: top-level ``score`` and ``tests`` (name, score, max_score, output).

    Each test's ``name`` holds the exercise id and its function name(s); with
    several notebooks the file name comes first.
    """
    many = len(results) > 1
    tests = []
    for nb in results:
        for r in nb.results:
            name = f"{r.exercise.id} ({r.exercise.function})"
            tests.append({
                "name": f"{nb.path.name}: {name}" if many else name,
                "score": r.score,
                "max_score": r.max_score,
                "status": "passed" if r.status == "passed" else "failed",
                "output": r.message.strip() or r.summary,
                "visibility": "visible",
            })
    total = sum(nb.score for nb in results)
    lines = [f"{nb.path.name}: {nb.score:g} / {nb.max_score:g}" for nb in results]
    return {"score": total, "output": "\n".join(lines), "visibility": "visible", "stdout_visibility": "hidden",
            "tests": tests}


def write_gradescope(results: list[NotebookResult], path: str | Path) -> Path:
    """Write ``gradescope_results`` to ``path`` (creating its folder)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(gradescope_results(results), indent=1) + "\n", encoding="utf-8")
    return path
