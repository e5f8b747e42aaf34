"""``course-il``: the console script, which mounts the library's commands and the grader's from the top.

The library (``course_il.cli``) owns ``collect``, ``show`` and ``reproduce`` and
the parser; the grader owns ``assign``, ``grade`` and ``gradescope-bundle``
(``autograder/commands/``, thin front ends over ``autograder.grading``). The
library never imports this floor; this module imports both.
``python -m autograder.cli`` is the same as ``course-il``.
"""

from __future__ import annotations

import sys

from course_il import cli as library

GRADING_COMMANDS: dict[str, str] = {
    "assign": "autograder.commands.assign",
    "grade": "autograder.commands.grade",
    "gradescope-bundle": "autograder.commands.gradescope",
}
# order = order in --help
COMMANDS = ("collect", "show", "assign", "grade", "gradescope-bundle", "reproduce")
DESCRIPTION = ("Imitation-learning course kit: collect expert demonstrations, render rollouts, release notebooks to "
               "students, grade submissions, reproduce the lecture's claims.")


def build_parser():
    modules = {**library.LIBRARY_COMMANDS, **GRADING_COMMANDS}
    return library.build_parser({name: modules[name] for name in COMMANDS}, description=DESCRIPTION)


def main(argv: list[str] | None = None) -> int:
    return library.run(build_parser(), argv)


if __name__ == "__main__":
    sys.exit(main())
