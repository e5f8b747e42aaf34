"""The wrong-answer corpora: typical mistakes each check must reject, each with a phrase its message must say.

One module per corpus (``corpus_01`` ... ``corpus_07``, ``corpus_07_flow``), all in one format: the same names,
which ``tests/checks/test_wrong_answers.py`` reads (and checks every corpus defines, of these kinds):

- ``NOTEBOOK``: the notebook's name; ``SOLUTION``: ``solutions/<NOTEBOOK>.ipynb``, the copy each entry edits;
- ``CHECKS``: the ``CHECKS`` of the corpus's checks module; ``UNITS``: the checks the corpus covers;
- ``CORPUS``: the ``Wrong`` entries (``wrong.build.Wrong``), at least ``MINIMUM`` per check in ``UNITS``, each name
  once. An entry replaces one cell (``cell``: its grade_id) of a copy of ``SOLUTION``; ``check`` must reject it
  with a message that contains ``says`` (case-insensitive), so an answer rejected for the wrong reason fails. Its
  code is written out whole (``wrong.build.written``), or is the reference cell with (old, new) edits that must
  each match (``wrong.build.edited``: read inside a test, never at import);
- ``NEIGHBOURS``: whether a wrong answer must leave the other checks in ``UNITS`` passing;
- ``RIGHT``: correct answers written another way, ``name -> {cell: code}``, which the checks must accept.
"""
