"""``GradeOptions``: what a grading is given, declared and parsed once for every front end.

``course-il grade``, ``course-il gradescope-bundle`` and the bundle's
``run_autograder`` (``python -m autograder.grading.gradescope run``) declare
their limits with ``add_option(parser, name)`` and read them back with
``GradeOptions.from_args(args)``, which refuses a bad value with a
``ValueError`` that names the option. ``grade_kwargs()`` is what
``grade_notebook`` (and every batch worker) takes.

Nothing here imports torch or the checks at import time: ``course-il --help``
builds every parser.
"""

from __future__ import annotations

import argparse
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Union

from autograder.limits import DEFAULT_MEMORY_MB, DEFAULT_TIMEOUT

Timeouts = Union[float, Mapping[str, float], None]
"""``grade_notebook``'s ``timeout``: None (each exercise's own ``Exercise.timeout``), seconds for every
exercise, or a mapping from exercise id to seconds (the others keep their own)."""

# the options of a grading, as add_argument takes them; a front end may reword a help text or require one
OPTIONS: dict[str, tuple[tuple[str, ...], dict[str, Any]]] = {
    "timeout": (("--timeout",), dict(
        action="append", default=None, metavar="S",
        help="wall-clock seconds per exercise: S overrides every exercise's own time limit, ID=S "
             "(e.g. 04.diffusion_integration=300) that exercise's only; may be repeated (default: "
             f"each exercise's own, shown by --list: {DEFAULT_TIMEOUT:g} s, more for the "
             "integration checks that train longer)")),
    "memory-mb": (("--memory-mb",), dict(
        type=int, default=DEFAULT_MEMORY_MB, metavar="N",
        help=f"address-space limit per exercise in MB, 0 for none (default {DEFAULT_MEMORY_MB})")),
    "exercise": (("--exercise",), dict(
        action="append", default=None, metavar="ID",
        help="grade only this exercise (e.g. 01.fit); may be repeated")),
    "jobs": (("--jobs", "-j"), dict(
        type=int, default=None, metavar="N",
        help="grade N notebooks at a time, each in a worker process (default: one at a time, in this process)")),
    # the instructor's path (autograder.grading.runner, autograder.grading.reference)
    "reference": (("--reference",), dict(
        type=Path, default=None, metavar="DIR",
        help="grade against the solution notebooks in DIR (e.g. solutions/) instead of the stored "
             "expected data: the probes' inputs are drawn from a fresh salt the submission cannot "
             "know, the reference outputs for it are computed from DIR in a process that runs no "
             "student code, and the student's code runs as an unprivileged user in an empty folder "
             "that cannot read DIR, the reference outputs or autograder/expected: replayed or forged "
             "results fail the checks judged against those outputs ('rejected: ...' or "
             "'failed: ...'). Needs root on Linux or a container where you are root (Gradescope, a "
             "JupyterHub grader pod) to switch to that user. Outside the guarantee: checks judged by "
             "thresholds alone (the integration checks), a kernel exploit "
             "(autograder/grading/reference.py)")),
    "salt": (("--salt",), dict(
        type=int, default=None, metavar="N",
        help="with --reference: the probe salt (>= 1) instead of a fresh one, to regrade exactly "
             "as a report said (the report prints the salt it used)")),
}


def add_option(parser: Any, name: str, flags: tuple[str, ...] | None = None, **changes: Any) -> Any:
    """Declare the grading option ``name`` (a key of ``OPTIONS``) on ``parser`` (an argparse parser, or a
    pytest option group: ``addoption``); ``changes`` override its keyword arguments (another help text,
    ``type=float`` for one timeout for all, ``required=True``), ``flags`` its flags (pytest's ``--grade-timeout``)."""
    default_flags, kwargs = OPTIONS[name]
    add = getattr(parser, "add_argument", None) or parser.addoption
    return add(*(flags or default_flags), **{**kwargs, **changes})


def parse_timeouts(values: Sequence[str] | None) -> float | dict[str, float] | None:
    """``--timeout`` as ``grade_notebook`` takes it: None (each exercise's own), seconds for every exercise
    (``S``), or ``{id: seconds}`` (``ID=S``; with a plain ``S`` too, every exercise is in it). ``ValueError``
    with the option's problem."""
    from autograder import contract

    if not values:
        return None
    every: float | None = None
    each: dict[str, float] = {}
    known = [ex.id for ex in contract.exercises()]
    for value in values:
        name, sep, text = str(value).rpartition("=")
        try:
            seconds = float(text)
        except ValueError:
            raise ValueError(f"--timeout {value}: give seconds (--timeout 120) or an exercise and its seconds "
                             "(--timeout 04.diffusion_integration=300)") from None
        if not seconds > 0 or seconds == float("inf"):
            raise ValueError(f"--timeout must be > 0 seconds, got {text}")
        if not sep:
            every = seconds
        elif name not in known:
            raise ValueError(f"--timeout {value}: unknown exercise {name}; see course-il grade --list")
        else:
            each[name] = seconds
    if not each:
        return every
    return {**({ex: every for ex in known} if every is not None else {}), **each}


@dataclass(frozen=True)
class GradeOptions:
    """The limits and choices of one grading, whatever front end parsed them.

    ``timeout``: see ``Timeouts``. ``memory_mb``: the address-space limit per exercise, 0 for none.
    ``exercise_ids``: only these exercises (None: all). ``jobs``: worker processes (None: grade in this
    process). ``reference`` / ``salt``: the instructor's path (``salt`` None draws a fresh one).
    """

    timeout: Timeouts = None
    memory_mb: int = DEFAULT_MEMORY_MB
    exercise_ids: tuple[str, ...] | None = None
    jobs: int | None = None
    reference: Path | None = None
    salt: int | None = None

    @classmethod
    def from_args(cls, args: argparse.Namespace) -> GradeOptions:
        """The options a front end's parser read (those it does not declare keep their defaults); a
        ``ValueError`` for the first bad one, in the order ``course-il grade`` checks them."""
        timeout = getattr(args, "timeout", None)
        if timeout is None or isinstance(timeout, (list, tuple)):
            timeout = parse_timeouts(timeout)  # S or ID=S, repeated; one number for all is the parser's own type
        memory_mb = int(getattr(args, "memory_mb", DEFAULT_MEMORY_MB))
        if memory_mb < 0:
            raise ValueError(f"--memory-mb must be >= 0 (0: no limit), got {memory_mb}")
        exercise_ids = getattr(args, "exercise", None)
        if exercise_ids:
            from autograder import contract

            known = {ex.id for ex in contract.exercises()}
            unknown = [e for e in exercise_ids if e not in known]
            if unknown:
                raise ValueError(f"unknown exercise {', '.join(unknown)}; see course-il grade --list")
        jobs = getattr(args, "jobs", None)
        if jobs is not None and jobs < 1:
            raise ValueError(f"--jobs must be >= 1, got {jobs}")
        return cls(timeout=timeout, memory_mb=memory_mb, exercise_ids=tuple(exercise_ids) if exercise_ids else None,
                   jobs=jobs, reference=getattr(args, "reference", None), salt=getattr(args, "salt", None))

    def check_reference(self) -> None:
        """``ValueError`` unless ``reference`` and ``salt`` go together: a salt needs the reference path, which
        must be a folder, and a salt given must be >= 1."""
        if self.salt is not None and self.reference is None:
            raise ValueError("--salt goes with --reference DIR (the stored expected data are those of the unsalted "
                             "probes)")
        if self.reference is not None:
            if not Path(self.reference).is_dir():
                raise ValueError(f"--reference {self.reference}: no such folder (give the solutions folder, e.g. "
                                 "solutions/)")
            if self.salt is not None and self.salt < 1:
                raise ValueError(f"--salt must be >= 1 (0 is the stored cases, which a submission can know), got "
                                 f"{self.salt}")

    def grade_kwargs(self, salt: int | None = None) -> dict[str, Any]:
        """``grade_notebook``'s keyword arguments, the same for every file (and every worker); ``salt``: the
        probe salt of the instructor's path, drawn once for the batch."""
        kwargs: dict[str, Any] = {"timeout": self.timeout, "memory_mb": self.memory_mb or None,
                                  "exercise_ids": list(self.exercise_ids) if self.exercise_ids else None}
        if self.reference is not None:
            kwargs.update(reference=self.reference, salt=self.salt if salt is None else salt)
        return kwargs
