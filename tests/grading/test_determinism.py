"""The same submission graded five times gets the same scores and the same messages.

In the self-grading path and in the instructor's path with a fixed salt
(``grade_notebook(..., reference=solutions/, salt=N)``, ``course-il grade
--reference solutions/ --salt N``). Two submissions of notebook 01, graded on
its two unit exercises: a correct one, and one whose loss is summed over the
batch (``01.mse_bc_loss`` fails, ``01.fit`` passes). The messages must not
carry timings or temporary paths, which would differ from run to run.
"""

from __future__ import annotations

import re
from pathlib import Path

import pytest

from autograder.grading.runner import grade_notebook
from wrong.build import ROOT, replace_cells, solved_release

pytestmark = [pytest.mark.requires_solutions, pytest.mark.slow]

UNIT = ["01.mse_bc_loss", "01.fit"]
RUNS = 5
SALT = 987_654
SUMMED = "import torch\n\ndef mse_bc_loss(policy, obs, act):\n    return ((policy(obs) - act) ** 2).sum()\n"


@pytest.fixture(scope="module")
def submissions(tmp_path_factory) -> dict[str, Path]:
    tmp = tmp_path_factory.mktemp("determinism")
    correct = solved_release(tmp / "correct" / "01_behavior_cloning.ipynb")
    partly = replace_cells(correct, tmp / "partly" / "01_behavior_cloning.ipynb", {"mse_bc_loss": SUMMED})
    return {"correct": correct, "partly wrong": partly}


def _verdicts(path: Path, **kwargs) -> list[tuple[str, float, str, str, str]]:
    result = grade_notebook(path, exercise_ids=UNIT, **kwargs)
    return [(r.exercise.id, r.score, r.status, r.summary, r.message) for r in result.results]


@pytest.mark.parametrize("grading", ["self", "reference"])
def test_five_gradings_give_identical_scores_and_messages(grading: str, submissions: dict[str, Path]) -> None:
    kwargs = {"reference": ROOT / "solutions", "salt": SALT} if grading == "reference" else {}
    for name, path in submissions.items():
        runs = [_verdicts(path, **kwargs) for _ in range(RUNS)]
        assert all(run == runs[0] for run in runs[1:]), (name, [r for r in runs if r != runs[0]][:1], runs[0])
        scores = [score for _, score, *_ in runs[0]]
        assert scores == ([3.0, 4.0] if name == "correct" else [0.0, 4.0]), (name, runs[0])
        for _, _, _, summary, message in runs[0]:
            text = summary + "\n" + message
            assert "/tmp" not in text and "course_il_grade_" not in text and "course_il_reference_" not in text, text
            assert not re.search(r"\d+\.\d+ ?s\b", text), text  # no timings
