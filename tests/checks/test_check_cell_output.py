"""A failing check cell shows its message in a few lines, and nothing of the grader, as Jupyter renders it.

One notebook, executed in a real kernel (nbclient), holds for each graded
notebook 01-07 its setup cell, its solution cells with one typical wrong answer
in place (the first of that notebook's corpus, ``tests/wrong/corpus_NN.py``)
and the visible part of the solution's check cell for it; and a cell whose student code raises an error no
check explains. Each check cell must still end with an error (nbgrader gives it
0 points), and what Jupyter shows (streams and the error's rendered traceback)
must hold the corpus message in about a dozen lines, without a frame of
``autograder/`` or of the kit.
"""

from __future__ import annotations

import importlib
import json
import os
import re
from pathlib import Path

import pytest

from wrong.build import ROOT, solution_sources

nbformat = pytest.importorskip("nbformat")
nbclient = pytest.importorskip("nbclient")

NOTEBOOKS = ("01_behavior_cloning", "02_gaussian_mixtures", "03_autoregressive", "04_diffusion",
             "05_covariate_shift", "06_dagger", "07_pusht")
MAX_LINES = 12
ANSI = re.compile(r"\x1b\[[0-9;]*m")

# student code that raises where no probe expects it: the student's frames and the message, no grader frame
RAISING = '''import torch

def q_sample(x0, t, noise, alphas_cumprod):
    ab = alphas_cumprod[t].unsqueeze(-1)
    return ab.sqrt() * x0 + (1 - ab).sqrt() * noise.numpy().tolist()
'''


def _cells(notebook: str) -> tuple[str, dict[str, str]]:
    nb = json.loads((ROOT / "solutions" / f"{notebook}.ipynb").read_text(encoding="utf-8"))
    setup = next("".join(c["source"]) for c in nb["cells"] if "setup" in (c["metadata"].get("tags") or []))
    tests = {}
    for c in nb["cells"]:
        nbg = c["metadata"].get("nbgrader", {})
        if nbg.get("grade") and c["cell_type"] == "code":
            tests[nbg["grade_id"]] = "".join(c["source"]).split("### BEGIN HIDDEN TESTS")[0].rstrip()
    return setup, tests


def _shown(cell) -> list[str]:
    """The lines Jupyter shows under a cell: its streams, then the error's rendered traceback."""
    lines: list[str] = []
    for out in cell.outputs:
        if out.output_type == "stream":
            lines += out.text.rstrip("\n").splitlines()
        elif out.output_type == "error":
            lines += ANSI.sub("", "\n".join(out.traceback)).splitlines()
    return [line for line in lines if line.strip()]


@pytest.fixture(scope="module")
def executed(tmp_path_factory):
    """The executed notebook and, per check cell index, (notebook, the corpus message or None)."""
    nb = nbformat.v4.new_notebook()
    nb.metadata["kernelspec"] = {"name": "python3", "display_name": "Python 3", "language": "python"}
    checks: dict[int, tuple[str, str | None]] = {}
    for notebook in NOTEBOOKS:
        corpus = importlib.import_module(f"wrong.corpus_{notebook[:2]}").CORPUS
        wrong = corpus[0]
        setup, tests = _cells(notebook)
        answers = {**solution_sources(ROOT / "solutions" / f"{notebook}.ipynb"), wrong.cell: wrong.source}
        nb.cells += [nbformat.v4.new_code_cell(setup), *(nbformat.v4.new_code_cell(a) for a in answers.values())]
        checks[len(nb.cells)] = (notebook, wrong.says)
        nb.cells.append(nbformat.v4.new_code_cell(tests[f"test_{wrong.check}"]))
    nb.cells.append(nbformat.v4.new_code_cell(RAISING))
    checks[len(nb.cells)] = ("04_diffusion", None)
    nb.cells.append(nbformat.v4.new_code_cell(_cells("04_diffusion")[1]["test_q_sample"]))
    env = {**os.environ, "COURSE_IL_FAST": "1", "OMP_NUM_THREADS": "1", "MPLBACKEND": "Agg"}
    work = tmp_path_factory.mktemp("cells")
    client = nbclient.NotebookClient(nb, timeout=600, kernel_name="python3", allow_errors=True,
                                     resources={"metadata": {"path": str(work)}})
    old = dict(os.environ)
    os.environ.update(env)  # the kernel inherits the environment of this process
    try:
        client.execute()
    finally:
        os.environ.clear()
        os.environ.update(old)
    return nb, checks


@pytest.mark.slow
@pytest.mark.parametrize("notebook", NOTEBOOKS + ("raising",))
def test_a_failing_check_cell_is_short_and_says_what_is_wrong(executed, notebook: str) -> None:
    nb, checks = executed
    if notebook == "raising":
        index, (_, says) = next((i, v) for i, v in checks.items() if v[1] is None)
    else:
        index, (_, says) = next((i, v) for i, v in checks.items() if v[0] == notebook and v[1] is not None)
    cell = nb.cells[index]
    errors = [out for out in cell.outputs if out.output_type == "error"]
    assert errors, f"the check cell of {notebook} did not fail: nbgrader would give it points\n{cell.outputs}"
    shown = _shown(cell)
    text = "\n".join(shown)
    assert len(shown) <= MAX_LINES, f"{len(shown)} lines under the check cell of {notebook}:\n{text}"
    assert not re.search(r"autograder[/\\]|checks_0\d\.py|core\.py|site-packages|course_il[/\\]", text), text
    if says is not None:
        assert says.lower() in text.lower(), text
        assert "expected:" in text and "hint:" in text, text
    else:  # the student's own frame and the error
        assert "Your code raised" in text and "Cell In[" in text and "noise.numpy().tolist()" in text, text
        assert "TypeError" in text, text
