"""course_il: an imitation-learning course kit.

Importing the package registers its gymnasium environments
(``course_il/GridWorld-v0``, ``course_il/ObstacleAvoid-v0``, ``course_il/Highway-v0``).
"""

from course_il import envs as _envs  # noqa: F401  (registers the environments)

__version__ = "0.1.0"
ENV_IDS = _envs.ENV_IDS
