"""The library's command line: ``collect``, ``show``, ``reproduce``, and the parser every ``course-il`` uses.

Each subcommand lives in a module (``course_il/commands/<name>.py`` here) that
provides ``HELP`` (one line), ``DESCRIPTION``, ``add_arguments(parser)`` and
``run(args) -> int``. Command modules import heavy libraries inside ``run`` so
that ``course-il --help`` stays fast.

The ``course-il`` console script is ``autograder.cli``: it mounts these commands
and the grader's (``assign``, ``grade``, ``gradescope-bundle``, in
``autograder/commands/``) with ``build_parser`` and ``run``; the library never
imports the grader. ``python -m course_il`` runs the library's commands alone.
"""

from __future__ import annotations

import argparse
import importlib
import sys
from collections.abc import Mapping, Sequence

# name -> module; order = order in --help
LIBRARY_COMMANDS: dict[str, str] = {
    "collect": "course_il.commands.collect",
    "show": "course_il.commands.show",
    "reproduce": "course_il.commands.reproduce",
}
COMMANDS = tuple(LIBRARY_COMMANDS)
DESCRIPTION = ("Imitation-learning course kit: collect expert demonstrations, render rollouts, reproduce the "
               "lecture's claims.")
EPILOG = "Run 'course-il COMMAND --help' for the options of one command."


def build_parser(commands: Mapping[str, str] = LIBRARY_COMMANDS, description: str = DESCRIPTION) -> argparse.ArgumentParser:
    """The ``course-il`` parser with one subcommand per entry of ``commands`` (name -> module), in that order."""
    parser = argparse.ArgumentParser(prog="course-il", description=description, epilog=EPILOG)
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name, module_name in commands.items():
        module = importlib.import_module(module_name)
        p = sub.add_parser(
            name,
            help=module.HELP,
            description=getattr(module, "DESCRIPTION", module.HELP),
            formatter_class=argparse.RawDescriptionHelpFormatter,
        )
        module.add_arguments(p)
        p.set_defaults(_run=module.run)
    return parser


def run(parser: argparse.ArgumentParser, argv: Sequence[str] | None = None) -> int:
    """Parse ``argv`` and run its command; with no command, the help and exit status 2."""
    args = parser.parse_args(argv)
    if getattr(args, "_run", None) is None:
        parser.print_help()
        return 2
    try:
        return int(args._run(args) or 0)
    except KeyboardInterrupt:
        print("interrupted", file=sys.stderr)
        return 130


def main(argv: list[str] | None = None) -> int:
    return run(build_parser(), argv)


if __name__ == "__main__":
    sys.exit(main())
