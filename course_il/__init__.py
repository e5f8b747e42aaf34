"""course_il: an imitation-learning course kit.

Importing the package registers its gymnasium environments
(``course_il/GridWorld-v0``, ``course_il/ObstacleAvoid-v0``, ``course_il/Highway-v0``).
"""

from course_il import envs as _envs  # noqa: F401  (registers the environments)

__version__ = "0.1.0"
ENV_IDS = _envs.ENV_IDS


def fast_mode() -> bool:
    """True under ``COURSE_IL_FAST`` (any value but "", "0", "false", "no") or nbgrader's execution.

    Notebooks, the tour and ``course-il reproduce`` all read it here: fast mode
    shrinks data, training and evaluation so a notebook runs in well under a minute.
    """
    import os

    value = os.environ.get("COURSE_IL_FAST", "").strip().lower()
    return value not in ("", "0", "false", "no") or bool(os.environ.get("NBGRADER_EXECUTION"))
