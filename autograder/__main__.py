"""The pytest front end of the grader, wherever the kit is installed:
``python -m autograder --submission PATH [pytest options]``.

It runs pytest on the installed ``autograder`` folder (``test_submissions.py``, one
test per exercise, graded by the sandboxed runner of ``course-il grade``), so
it works from any folder, with the kit installed from a wheel as well as in a
checkout (where ``pytest autograder --submission PATH`` does the same). A
relative ``--submission`` is taken from the current folder.
"""

from __future__ import annotations

import sys
from pathlib import Path


def main(argv: list[str] | None = None) -> int:
    import pytest

    argv = list(sys.argv[1:] if argv is None else argv)
    if not any(a == "--submission" or a.startswith("--submission=") for a in argv) and "--help" not in argv:
        print("usage: python -m autograder --submission NOTEBOOK_OR_FOLDER [pytest options]\n"
              "  e.g. python -m autograder --submission 01_behavior_cloning.ipynb", file=sys.stderr)
        return 2
    here = str(Path(__file__).resolve().parent)
    # the folder as a path (not --pyargs), so that pytest loads its conftest.py and the --submission option;
    # no cache folder inside an installed package
    return int(pytest.main([here, "-p", "no:cacheprovider", "--rootdir", here, *argv]))


if __name__ == "__main__":
    sys.exit(main())
