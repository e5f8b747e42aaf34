"""What a learned continuous policy does: its action field over the demonstrations."""

from __future__ import annotations

import gymnasium as gym
import numpy as np


def _env(env_or_id: gym.Env | str) -> gym.Env:
    return gym.make(env_or_id).unwrapped if isinstance(env_or_id, str) else env_or_id.unwrapped


def _free_positions(env: gym.Env, pos: np.ndarray) -> np.ndarray:
    """The positions (N, 2) where the agent can be: inside the corridor, clear of walls and
    obstacles, before the goal (where episodes end and the policy was never trained)."""
    course = getattr(env, "course", None)
    if course is None:
        return pos
    r = course.agent_radius
    keep = np.abs(pos[:, 1]) < course.half_width_at(pos[:, 0]) - r
    for xk in course.fork_x:
        keep &= np.hypot(pos[:, 0] - xk, pos[:, 1]) > course.obstacle_radius + r
    keep &= (pos[:, 0] > course.start_x - r) & (pos[:, 0] < course.goal_x - 0.3)
    return pos[keep]


def plot_action_field(env_or_id: gym.Env | str, policy, demos=None, ax=None, nx: int = 50, ny: int = 13):
    """Arrows of ``policy``'s action at a grid of positions, over the demonstrations.

    ``policy`` maps obs (B, O) -> act (B, 2) (a torch module, or any callable on
    float32 tensors). The environment must map positions to observations
    (``pos_to_obs``), as ObstacleAvoid does. Arrows are drawn only where the agent
    can be (not inside walls or obstacles, not past the goal). Demonstrations
    (``demos``, a Dataset) are drawn as thin lines coloured by their episode's
    style, in the colours of ``plot_trajectories``.
    """
    import matplotlib.pyplot as plt
    import torch
    from matplotlib.lines import Line2D

    from course_il.viz.plots import below_axis, color_map, draw_map

    env = _env(env_or_id)
    if not hasattr(env, "pos_to_obs"):
        raise ValueError(f"{type(env).__name__} has no pos_to_obs(): an action field needs positions as observations")
    ax = ax if ax is not None else plt.gca()
    draw_map(env, ax)
    handles = []
    if demos is not None:
        styles = [str(s) for s in (demos.metadata.get("styles") or ["demos"] * demos.n_episodes)]
        colors = color_map(styles, order=getattr(env, "MODES", ()))
        start = 0
        for i, end in enumerate(np.asarray(demos.episode_ends)):
            pos = env.obs_to_pos(np.asarray(demos.obs[start:end]))
            ax.plot(pos[:, 0], pos[:, 1], "-", lw=0.8, color=colors[styles[i]], alpha=0.35, zorder=2)
            start = end
        counts = {s: styles.count(s) for s in colors}
        handles = [Line2D([], [], color=c, lw=2, label=f"demos: {s} ({counts[s]})") for s, c in colors.items()]
    x0, x1 = ax.get_xlim()
    y0, y1 = ax.get_ylim()
    xs, ys = np.meshgrid(np.linspace(x0 + 0.3, x1 - 0.3, nx), np.linspace(y0 + 0.2, y1 - 0.2, ny))
    pos = _free_positions(env, np.stack([xs.ravel(), ys.ravel()], axis=-1))
    obs = torch.as_tensor(env.pos_to_obs(pos), dtype=torch.float32)
    with torch.no_grad():
        act = np.asarray(policy(obs), dtype=np.float64)  # (B, 2)
    ax.quiver(pos[:, 0], pos[:, 1], act[:, 0], act[:, 1], angles="xy", color="black", width=0.0022,
              scale=28, alpha=0.85, zorder=4)
    if handles:
        handles.append(Line2D([], [], color="black", marker=r"$\rightarrow$", ls="", ms=10, label="policy's action"))
        below_axis(ax, handles)
    return ax
