"""The grader can fail: every typical wrong answer is rejected by the check meant for it, in every notebook.

Each corpus (``tests/wrong/corpus_*.py``, whose common names ``tests/wrong/__init__.py`` lists) edits one
mistake into one solution cell of a copy of its ``solutions/`` notebook. The check for that exercise must fail,
visible and hidden, with a message that names the mistake (its ``says``) and has expected and hint lines; where
the corpus says so (``NEIGHBOURS``) the other exercises' checks still pass on the same notebook, so each check
tests its own function, not its neighbour. Correct answers written another way (``RIGHT``) pass, and so does the
reference. Test ids read ``<corpus>-<check>-<wrong answer>-<case>``, e.g. ``01-mse_bc_loss-sum_over_batch-visible``.

The checks' other behaviour (front ends, random state, the references they judge with) is tested per checks
module, in ``tests/checks/test_checks_NN.py`` (``autograder/checks_NN.py``), and what they do alike in
``tests/checks/test_checks_common.py``.
"""

from __future__ import annotations

import importlib
from pathlib import Path
from types import ModuleType

import pytest

from course_il.exercises import load
from wrong.build import Wrong, judge, replace_cells, solution_path

CASES = ("visible", "hidden")
CORPORA: dict[str, ModuleType] = {
    key: importlib.import_module(f"wrong.corpus_{key}") for key in ("01", "02", "03", "04", "05", "06", "07", "07_flow")
}


def _functions(corpus: ModuleType) -> list[str]:
    """The notebook functions the corpus's checks take, in order, each once."""
    return list(dict.fromkeys(f for unit in corpus.UNITS for f in corpus.CHECKS[unit].functions))


def _needs(corpus: ModuleType) -> pytest.MarkDecorator:
    return pytest.mark.requires_solutions(corpus.NOTEBOOK)  # every case edits or runs the reference notebook


WRONG = [pytest.param(key, wrong, case, marks=_needs(corpus), id=f"{key}-{wrong.check}-{wrong.name}-{case}")
         for key, corpus in CORPORA.items() for wrong in corpus.CORPUS for case in CASES]
RIGHT = [pytest.param(key, name, case, marks=_needs(corpus), id=f"{key}-{name}-{case}")
         for key, corpus in CORPORA.items() for name in corpus.RIGHT for case in CASES]
REFERENCE = [pytest.param(key, case, marks=_needs(corpus), id=f"{key}-{case}")
             for key, corpus in CORPORA.items() for case in CASES]


@pytest.mark.parametrize("key", list(CORPORA))
def test_corpus_has_the_common_names_its_minimum_per_exercise_and_unique_names(key: str) -> None:
    corpus = CORPORA[key]
    # the one corpus format (tests/wrong/__init__.py): the same names, of the same kinds, in every corpus
    assert corpus.SOLUTION == solution_path(corpus.NOTEBOOK)
    assert corpus.CHECKS is importlib.import_module(f"autograder.checks_{key}").CHECKS
    assert set(corpus.UNITS) <= set(corpus.CHECKS), sorted(set(corpus.UNITS) - set(corpus.CHECKS))
    assert isinstance(corpus.MINIMUM, int) and corpus.MINIMUM >= 1 and isinstance(corpus.NEIGHBOURS, bool)
    assert isinstance(corpus.CORPUS, tuple) and all(isinstance(w, Wrong) for w in corpus.CORPUS)
    assert all(isinstance(cells, dict) and cells for cells in corpus.RIGHT.values()), key
    for name in corpus.UNITS:
        assert sum(w.check == name for w in corpus.CORPUS) >= corpus.MINIMUM, name
    assert all(w.check in corpus.UNITS for w in corpus.CORPUS), [
        w.name for w in corpus.CORPUS if w.check not in corpus.UNITS]
    assert len({w.name for w in corpus.CORPUS}) == len(corpus.CORPUS)


@pytest.mark.parametrize(("key", "wrong", "case"), WRONG)
def test_wrong_answer_is_rejected_by_its_check(key: str, wrong: Wrong, case: str, tmp_path: Path) -> None:
    corpus = CORPORA[key]
    nb = replace_cells(corpus.SOLUTION, tmp_path / f"{corpus.NOTEBOOK}.ipynb", {wrong.cell: wrong.source})
    ex = load(nb, _functions(corpus))
    with pytest.raises(AssertionError) as exc:
        judge(corpus, wrong.check, ex, case)
    message = str(exc.value)
    assert wrong.says.lower() in message.lower(), message
    assert "expected:" in message and "hint:" in message, message  # what was expected, what came back, a hint
    if corpus.NEIGHBOURS:
        for other in corpus.UNITS:
            if other != wrong.check:
                judge(corpus, other, ex, case)  # the neighbouring exercises are untouched and pass


@pytest.mark.parametrize(("key", "name", "case"), RIGHT)
def test_correct_answer_written_differently_passes(key: str, name: str, case: str, tmp_path: Path) -> None:
    corpus = CORPORA[key]
    cells = corpus.RIGHT[name]
    ex = load(replace_cells(corpus.SOLUTION, tmp_path / f"{corpus.NOTEBOOK}.ipynb", cells), _functions(corpus))
    judged = [unit for unit in corpus.UNITS if set(cells) & set(corpus.CHECKS[unit].functions)]
    assert judged, f"{name}: no check in UNITS takes {sorted(cells)}"
    for unit in judged:
        judge(corpus, unit, ex, case)


@pytest.mark.parametrize(("key", "case"), REFERENCE)
def test_reference_passes_its_own_checks(key: str, case: str) -> None:
    corpus = CORPORA[key]
    ex = load(corpus.SOLUTION, _functions(corpus))
    for name in corpus.UNITS:
        judge(corpus, name, ex, case)
