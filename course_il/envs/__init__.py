"""The kit's environments, registered with gymnasium on import.

Conventions shared by every environment (see docs/architecture.md):
float32 observations in [-1, 1], ``render_mode="rgb_array"`` without a display,
``info["success"]``, ``info["end_reason"]`` (None while running) and
``info["mode"]`` (which way the trajectory went so far, for any policy).
"""

from gymnasium.envs.registration import register, registry

ENV_IDS = (
    "course_il/GridWorld-v0",
    "course_il/ObstacleAvoid-v0",
    "course_il/Highway-v0",
)

_SPECS = {
    "course_il/GridWorld-v0": ("course_il.envs.gridworld:GridWorldEnv", 200),
    "course_il/ObstacleAvoid-v0": ("course_il.envs.obstacle:ObstacleAvoidEnv", 500),
    "course_il/Highway-v0": ("course_il.envs.highway:HighwayEnv", 400),
}

for _env_id, (_entry_point, _max_steps) in _SPECS.items():
    if _env_id not in registry:
        register(id=_env_id, entry_point=_entry_point, max_episode_steps=_max_steps)
