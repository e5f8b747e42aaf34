"""The wrong-implementation corpus: typical mistakes each check must reject.

One module per corpus (``corpus_01`` ... ``corpus_07``, ``corpus_07_flow``), each with the same names, which
``tests/checks/test_wrong_answers.py`` reads:

- ``NOTEBOOK``: the notebook's name; ``SOLUTION``: ``solutions/<NOTEBOOK>.ipynb``, the copy each entry edits;
- ``CHECKS``: the ``CHECKS`` of the notebook's checks module; ``UNITS``: the checks the corpus covers;
- ``CORPUS``: the ``Wrong`` entries (``wrong.build.Wrong``), at least ``MINIMUM`` per check in ``UNITS``;
- ``NEIGHBOURS``: whether a wrong answer must leave the other checks in ``UNITS`` passing;
- ``RIGHT``: correct answers written another way, ``name -> {cell: code}``, which the checks must accept.
"""
