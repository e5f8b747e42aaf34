"""``course-il``: the kit's command line.

Each subcommand lives in ``course_il/commands/<name>.py`` and provides
``HELP`` (one line), ``DESCRIPTION``, ``add_arguments(parser)`` and
``run(args) -> int``. Command modules import heavy libraries inside ``run`` so
that ``course-il --help`` stays fast.
"""

from __future__ import annotations

import argparse
import importlib
import sys

# order = order in --help
COMMANDS = ("collect", "show", "assign", "grade", "gradescope-bundle", "reproduce")


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="course-il",
        description="Imitation-learning course kit: collect expert demonstrations, render rollouts, "
        "release notebooks to students, grade submissions, reproduce the lecture's claims.",
        epilog="Run 'course-il COMMAND --help' for the options of one command.",
    )
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name in COMMANDS:
        module = importlib.import_module(f"course_il.commands.{name.split('-')[0]}")  # gradescope-bundle: gradescope.py
        p = sub.add_parser(
            name,
            help=module.HELP,
            description=getattr(module, "DESCRIPTION", module.HELP),
            formatter_class=argparse.RawDescriptionHelpFormatter,
        )
        module.add_arguments(p)
        p.set_defaults(_run=module.run)
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if getattr(args, "_run", None) is None:
        parser.print_help()
        return 2
    try:
        return int(args._run(args) or 0)
    except KeyboardInterrupt:
        print("interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
