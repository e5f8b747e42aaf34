"""What is graded: one checks module per notebook (``checks_NN``), the exercise
contract (``contract``), and the reference data the judges compare with
(``expected/*.json``, generated from ``solutions/`` by ``course-il assign``).

Nothing in this package contains an answer: a student who installs it can read
every check. ``python -m autograder --submission PATH`` (or, in a checkout, ``pytest autograder --submission PATH``)
grades a notebook; ``grading/`` is the machinery that runs the checks (sandbox, verdicts,
reports, the nbgrader release); ``commands/`` holds ``course-il grade``, ``assign`` and
``gradescope-bundle``, and ``cli`` is the ``course-il`` script, which mounts them beside the
library's commands. ``limits`` holds the defaults and errors both the checks and ``grading/`` need.
"""
