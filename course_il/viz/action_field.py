"""What a learned continuous policy does: its action field over the demonstrations."""

from __future__ import annotations

import gymnasium as gym
import numpy as np

def _env(env_or_id: gym.Env | str) -> gym.Env:
    return gym.make(env_or_id).unwrapped if isinstance(env_or_id, str) else env_or_id.unwrapped


def plot_action_field(env_or_id: gym.Env | str, policy, demos=None, ax=None, nx: int = 60, ny: int = 15):
    """Arrows of ``policy``'s action at a grid of positions, over the demonstrations.

    ``policy`` maps obs (B, O) -> act (B, 2) (a torch module, or any callable on
    float32 tensors). The environment must map positions to observations
    (``pos_to_obs``), as ObstacleAvoid does. Demonstration states (``demos``, a
    Dataset) are drawn as faint dots coloured by the style of their episode.
    """
    import matplotlib.pyplot as plt
    import torch

    env = _env(env_or_id)
    if not hasattr(env, "pos_to_obs"):
        raise ValueError(f"{type(env).__name__} has no pos_to_obs(): an action field needs positions as observations")
    ax = ax if ax is not None else plt.gca()
    env.draw(ax)
    if demos is not None:
        styles = demos.metadata.get("styles") or ["?"] * demos.n_episodes
        palette = {s: c for s, c in zip(sorted(set(styles)), ["tab:blue", "tab:orange", "tab:purple", "tab:olive"])}
        start = 0
        for i, end in enumerate(np.asarray(demos.episode_ends)):
            pos = env.obs_to_pos(np.asarray(demos.obs[start:end]))
            ax.plot(pos[:, 0], pos[:, 1], ".", ms=1.5, color=palette[styles[i]], alpha=0.25,
                    label=f"demos: {styles[i]}" if styles.index(styles[i]) == i else None)
            start = end
    course = getattr(env, "course", None)
    x0, x1 = ax.get_xlim()
    y0, y1 = ax.get_ylim()
    xs, ys = np.meshgrid(np.linspace(x0 + 0.3, x1 - 0.3, nx), np.linspace(y0 + 0.2, y1 - 0.2, ny))
    pos = np.stack([xs.ravel(), ys.ravel()], axis=-1)
    if course is not None:  # only inside the corridor, clear of the walls
        inside = np.abs(pos[:, 1]) < course.half_width_at(pos[:, 0]) - course.agent_radius
        pos = pos[inside]
    obs = torch.as_tensor(env.pos_to_obs(pos), dtype=torch.float32)
    with torch.no_grad():
        act = policy(obs).numpy()  # (B, 2)
    ax.quiver(pos[:, 0], pos[:, 1], act[:, 0], act[:, 1], angles="xy", color="black", width=0.0022,
              scale=28, alpha=0.85)
    if demos is not None:
        ax.legend(loc="upper left", fontsize=7, markerscale=6, framealpha=0.8)
    return ax
