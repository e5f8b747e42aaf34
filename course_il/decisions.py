"""Decision states: where the demonstrators part, what each style does there, and what a policy does there.

Multimodal demonstrations split at a few states; the notebooks look at a policy exactly there.

- ObstacleAvoid (notebook 02): :func:`decision_obs`, the state at the exit of the channel in front of a
  fork, and :func:`nearby_actions`, the demonstrated actions at states near it;
  :func:`weight_on_modes` says where a mixture's weight sits there.
- Highway (notebooks 02 and 03): :func:`highway_decision`, the first state of a demonstration at which the
  styles' actions differ, and :func:`decision_states`, in every demonstration episode the first step at which
  the demonstrators disagree (asked at that very state, ``expert.label``, the styles' actions differ by more
  than ``DISAGREE`` in some dimension; before it they all do the same), with each style's action there and
  the one they all took a step earlier (:class:`DecisionStates`).
- :func:`inconsistent_rate`: the share of a head's sampled joint actions at the decision states that belong
  to no style. A sampled action *belongs to a style* if it is within ``STYLE_TOL`` of that style's action in
  every dimension (max-norm, :func:`style_of`); the styles include the action all of them took one step
  earlier (``"before"``: the state one step earlier is all but identical, so a smooth network blends the two;
  that action was demonstrated, it is no invented combination). The rate is over ``N_SAMPLES`` samples at
  each decision state.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
import torch

OBSTACLE = "course_il/ObstacleAvoid-v0"
HIGHWAY = "course_il/Highway-v0"

DISAGREE = 0.5
"""the styles disagree at a state when their actions differ by more than this in some dimension"""
STYLE_TOL = 0.35
"""a sampled action belongs to a style when it is within this of the style's action in every dimension"""
N_SAMPLES = 20
"""joint actions sampled per decision state"""


# ------------------------------------------------------------------ ObstacleAvoid: in front of a fork


def decision_obs(env_id: str = OBSTACLE, fork: int = 1, d: float | None = None, y: float = 0.0) -> np.ndarray:
    """The observation (O,) at the exit of the channel in front of fork ``fork``: where the demonstrators split.

    ``d`` is the distance to the obstacle's centre along the course (default: 0.06 past the exit of the
    channel, ``-exit_distance + 0.06``, the first step of every demonstration after the channel),
    ``y`` the lateral offset (0: the centre line, where every channel ends).
    """
    import gymnasium as gym

    env = gym.make(env_id).unwrapped
    c = env.course
    d = -c.exit_distance + 0.06 if d is None else d
    return np.asarray(env.pos_to_obs(np.array([[c.fork_x[fork] + d, y]])), dtype=np.float32)[0]


def nearby_actions(demos, obs: np.ndarray, radius: float = 0.005) -> np.ndarray:
    """The demonstrated actions (M, D) at states within ``radius`` (max-norm, observation units) of ``obs``.

    On ObstacleAvoid only the lateral offset and the phase count (not the progress), so the states in
    front of every fork are pooled: 0.005 is 0.01 world units sideways and 0.015 along the course.
    """
    o = np.asarray(demos.obs)
    dims = slice(1, None) if demos.env_id == OBSTACLE else slice(None)
    near = np.abs(o[:, dims] - np.asarray(obs)[None, dims]).max(axis=1) <= radius
    return np.asarray(demos.act)[near]


def weight_on_modes(policy, obs: np.ndarray, demo_actions: np.ndarray, axis: int = 1) -> dict[str, float]:
    """Where the mixture's weight sits at ``obs``: on the demonstrated modes or between them.

    The demonstrated actions at nearby states are split into two modes by the sign of action ``axis``
    (ObstacleAvoid's lateral speed: one way round or the other); a component whose mean lies within half
    the distance between the modes' centres of one of them is on that mode. Returns ``{"on_modes",
    "between", "modes_found"}``: summed weights, and how many modes hold a component of weight >= 0.1."""
    demo_actions = np.asarray(demo_actions, dtype=np.float64)
    upper, lower = demo_actions[demo_actions[:, axis] > 0], demo_actions[demo_actions[:, axis] <= 0]
    if not len(upper) or not len(lower):
        raise ValueError("weight_on_modes needs demonstrated actions on both sides (both ways round)")
    centres = np.stack([upper.mean(0), lower.mean(0)])
    radius = 0.5 * float(np.linalg.norm(centres[0] - centres[1]))
    with torch.no_grad():
        logits, means, _ = policy(torch.as_tensor(obs, dtype=torch.float32).reshape(1, -1))
    w, m = torch.softmax(logits, -1)[0].numpy(), means[0].numpy()
    dist = np.linalg.norm(m[:, None, :] - centres[None, :, :], axis=-1)  # (K, 2)
    near = dist.min(1) <= radius
    held = [bool(np.any((dist[:, j] <= radius) & (dist[:, j] == dist.min(1)) & (w >= 0.1))) for j in range(2)]
    return {"on_modes": float(w[near].sum()), "between": float(w[~near].sum()), "modes_found": int(sum(held))}


# ------------------------------------------------------------------ Highway: where the styles part


def highway_decision(demos) -> tuple[np.ndarray, dict[str, np.ndarray], np.ndarray]:
    """The first state of a demonstration at which the three styles' actions differ by > 0.5 in some dimension:
    (obs (O,), {style: its action there}, the demonstrated actions at the first decision state of every episode)."""
    import gymnasium as gym

    from course_il.experts import make_expert, styles

    env = gym.make(HIGHWAY)
    names = styles(HIGHWAY)
    experts = {s: make_expert(env, s) for s in names}
    labels = np.stack([np.asarray(experts[s].label(demos.obs), dtype=np.float32) for s in names], axis=1)  # (N, S, D)
    env.close()
    spread = (labels.max(1) - labels.min(1)).max(1)
    starts = np.concatenate([[0], demos.episode_ends[:-1]])
    rows = [s + int(np.argmax(spread[s:e] > 0.5)) for s, e in zip(starts, demos.episode_ends) if np.any(spread[s:e] > 0.5)]
    i = rows[0]
    return (np.asarray(demos.obs[i], dtype=np.float32), {s: labels[i, j] for j, s in enumerate(names)},
            np.asarray(demos.act)[rows])


@dataclass
class DecisionStates:
    """The states where the demonstrators part, with what each style does there."""

    obs: np.ndarray
    """(M, O) one state per demonstration episode"""
    style_actions: np.ndarray
    """(M, S + 1, D): each of the S styles' action at each state, then the action all of them took one step
    earlier (``"before"``: the common trunk every style drove until this state)"""
    styles: tuple[str, ...]
    """the S style names, then ``"before"``"""
    steps: np.ndarray
    """(M,) the step of its episode at which each state occurs"""
    demo_act: np.ndarray
    """(M, D) what the demonstrator of each episode did there"""


def decision_states(demos, disagree: float = DISAGREE) -> DecisionStates:
    """In each demonstration episode, the first state at which the styles' actions differ (see the module doc)."""
    import gymnasium as gym

    from course_il.experts import make_expert, styles

    env = gym.make(demos.env_id)
    names = tuple(styles(demos.env_id))
    experts = [make_expert(env, s) for s in names]
    labels = np.stack([np.asarray(e.label(demos.obs), dtype=np.float32) for e in experts], axis=1)  # (N, S, D)
    env.close()
    spread = (labels.max(axis=1) - labels.min(axis=1)).max(axis=1)  # (N,)
    starts = np.concatenate([[0], demos.episode_ends[:-1]])
    rows, steps = [], []
    for s, e in zip(starts, demos.episode_ends):
        hit = np.nonzero(spread[s:e] > disagree)[0]
        if hit.size and hit[0] > 0:
            rows.append(s + hit[0])
            steps.append(hit[0])
    rows = np.asarray(rows, dtype=np.int64)
    before = labels[rows - 1].mean(axis=1, keepdims=True)  # (M, 1, D): the styles agree there
    return DecisionStates(demos.obs[rows], np.concatenate([labels[rows], before], axis=1), names + ("before",),
                          np.asarray(steps, dtype=np.int64), demos.act[rows])


def style_of(actions: np.ndarray, style_actions: np.ndarray, tol: float = STYLE_TOL) -> np.ndarray:
    """actions (M, K, D), style_actions (M, S, D) -> (M, K) index of the style each action belongs to, -1 for none."""
    dist = np.abs(actions[:, :, None, :] - style_actions[:, None, :, :]).max(axis=-1)  # (M, K, S)
    nearest = dist.argmin(axis=-1)
    return np.where(dist.min(axis=-1) <= tol, nearest, -1)


def sample_at(policy, obs: np.ndarray, n_samples: int = N_SAMPLES, seed: int = 0, temperature: float | None = None) -> np.ndarray:
    """``n_samples`` sampled actions of a head at each state: (M, K, D)."""
    from course_il.policies.autoregressive import BinnedRecipe

    temperature = BinnedRecipe.temperature if temperature is None else temperature
    g = torch.Generator().manual_seed(seed)
    x = torch.as_tensor(np.repeat(obs, n_samples, axis=0), dtype=torch.float32)
    with torch.no_grad():
        act = policy.act(x, generator=g, temperature=temperature).numpy()
    return act.reshape(len(obs), n_samples, -1)


def inconsistent_rate(policy, ds: DecisionStates, n_samples: int = N_SAMPLES, seed: int = 0,
                      temperature: float | None = None) -> dict[str, Any]:
    """The head's inconsistent-action rate at the decision states (sampled at the acting temperature, by
    default the recipe's), and the share of each style among its samples."""
    acts = sample_at(policy, ds.obs, n_samples, seed, temperature)
    which = style_of(acts, ds.style_actions)
    n = which.size
    out = {"rate": float(np.mean(which < 0)), "inconsistent": int(np.sum(which < 0)), "samples": int(n),
           "states": len(ds.obs)}
    out["style_share"] = {s: float(np.mean(which == i)) for i, s in enumerate(ds.styles)}
    return out


def demo_inconsistent_rate(ds: DecisionStates, demo_actions: np.ndarray) -> float:
    """The same rate for the demonstrated actions themselves (0 by construction of the styles)."""
    return float(np.mean(style_of(demo_actions[:, None, :], ds.style_actions) < 0))


__all__ = ["DISAGREE", "N_SAMPLES", "STYLE_TOL", "DecisionStates", "decision_obs", "decision_states",
           "demo_inconsistent_rate", "highway_decision", "inconsistent_rate", "nearby_actions", "sample_at",
           "style_of", "weight_on_modes"]
