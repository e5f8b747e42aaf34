"""The scripted expert of ObstacleAvoid: a path-tracking controller with a side per fork.

Each style follows a reference path ``y*(x)``: the centre line through every
channel, a raised-cosine swerve that starts at the channel exit and reaches
``y = +-pass_y`` (left = +y, right = -y) alongside the obstacle, and a
raised-cosine way back onto the centre line through the funnel. The command
is a feedforward along the path's slope plus a proportional pull onto it:

    vx = SPEED * slow(|y* - y|),   vy = vx * dy*/dx + GAIN * (y* - y)

so ``label`` is a smooth function of the position (the observation), defined
for any state, not only those on the path. Two guards make it a sensible
oracle off the path: it slows down when far off its path (to have room for
the lateral correction), and once level with an obstacle (or past it) clearly
on the *other* side, it keeps to that side rather than cut through.

Why the swerve is late and the clearance small: both styles are on the same
states until the channel exit, and there they disagree. An MSE-trained policy
averages them there, and it escapes only if it commits to one side early
enough; a late swerve with little room to spare (``PASS_CLEARANCE``) is what
makes a late commitment fatal. The expert itself is exact, so it has no
trouble with a small clearance (0.11 at the closest, in every seeded episode).
"""

from __future__ import annotations

import numpy as np

from course_il.envs.obstacle import ObstacleAvoidEnv


class ObstacleAvoidExpert:
    """Demonstrator and oracle for ``course_il/ObstacleAvoid-v0``.

    Styles: ``"left"`` passes every obstacle on the left (+y), ``"right"`` on
    the right, ``"coin"`` flips a fair coin for each fork, drawn in
    ``reset(seed)`` from its own generator (``coins``: +1 left / -1 right per
    fork; ``fork_sides`` spells them, e.g. "LRRL"). ``act`` and ``label`` are
    the same deterministic function of the observation; for ``"coin"`` it
    follows the coins of the current episode.

    Args:
        env: the ObstacleAvoid env (or a wrapper of it) whose course to follow.
        style: one of ``STYLES``.
    """

    STYLES = ("left", "right", "coin")
    MIXES = {
        "one": {"left": 1.0},
        "many": {"left": 0.5, "right": 0.5},
        "coin": {"coin": 1.0},
    }

    SPEED = 0.45  # forward speed on the path (action units, i.e. a fraction of V_MAX)
    GAIN = 1.5  # lateral pull onto the path, action units per world unit of error
    PASS_CLEARANCE = 0.15  # gap between agent and obstacle along the plateau (world units)
    PLATEAU = 0.6  # the path stays at +-pass_y for |x - x_fork| <= PLATEAU

    def __init__(self, env: ObstacleAvoidEnv, style: str) -> None:
        env = getattr(env, "unwrapped", env)
        if not isinstance(env, ObstacleAvoidEnv):
            raise TypeError(f"ObstacleAvoidExpert needs an ObstacleAvoidEnv (or a wrapper of one), got {type(env).__name__}")
        if style not in self.STYLES:
            raise ValueError(f"ObstacleAvoid has no demonstrator style {style!r}; styles: {', '.join(self.STYLES)}")
        self.env = env
        self.style = style
        c = env.course
        self.course = c
        self.pass_y = c.obstacle_radius + c.agent_radius + self.PASS_CLEARANCE
        self._fork_x = np.array(c.fork_x)
        # swerve out from the channel exit; back on the centre line where the next channel begins
        self._swerve_in = c.exit_distance - self.PLATEAU
        self._swerve_out = c.fork_spacing - c.exit_distance - c.channel_length - self.PLATEAU
        # level with the obstacle (or past it), an agent this far on the other side keeps that side
        self._commit_d = -(c.obstacle_radius + c.agent_radius + 0.2)
        self._commit_y = 0.2
        self.coins = np.full(c.n_forks, -1.0 if style == "right" else 1.0)
        self.reset(None)

    def reset(self, seed: int | None = None) -> None:
        """Start an episode; the "coin" style draws one coin per fork from ``seed``."""
        if self.style == "coin":
            rng = np.random.default_rng(seed)
            self.coins = np.where(rng.random(self.course.n_forks) < 0.5, 1.0, -1.0)

    @property
    def fork_sides(self) -> str:
        """The sides this expert takes, one letter per fork ("L" or "R"), e.g. "LRRL"."""
        return "".join("L" if s > 0 else "R" for s in self.coins)

    def act(self, obs: np.ndarray) -> np.ndarray:
        """The action (2,) float32 of this demonstrator at ``obs`` (3,)."""
        return self.label(obs)

    def label(self, obs: np.ndarray) -> np.ndarray:
        """Oracle actions: obs (3,) -> (2,) or (B, 3) -> (B, 2), float32 in [-1, 1]."""
        obs = np.asarray(obs)
        if obs.ndim not in (1, 2) or obs.shape[-1] != 3:
            raise ValueError(f"ObstacleAvoid observations have shape (3,) or (B, 3), got {obs.shape}")
        if not np.all(np.isfinite(obs)):
            raise ValueError("ObstacleAvoidExpert.label got a non-finite observation")
        pos = self.env.obs_to_pos(obs.reshape(-1, 3))
        act = self._command(pos[:, 0], pos[:, 1])
        return act.reshape(obs.shape[:-1] + (2,)).astype(np.float32)

    # ------------------------------------------------------------------ control

    def _command(self, x: np.ndarray, y: np.ndarray) -> np.ndarray:
        """World positions x, y (B,) -> actions (B, 2)."""
        c = self.course
        # the chamber that holds x (-1 before the first, n_forks after the last: centre line there)
        k = np.floor((x - c.chamber_x[0]) / c.fork_spacing).astype(int)
        inside = (k >= 0) & (k < c.n_forks)
        k = np.clip(k, 0, c.n_forks - 1)
        d = x - self._fork_x[k]  # signed distance past the obstacle
        side = self.coins[k]
        committed = (d > self._commit_d) & (side * y < -self._commit_y)
        side = np.where(committed, np.sign(y), side)

        # flat at pass_y along the plateau, raised-cosine ramps to 0 at the channel ends
        ramp = np.where(d < 0.0, self._swerve_in, self._swerve_out)
        u = np.clip((np.abs(d) - self.PLATEAU) / ramp, 0.0, 1.0)
        shape = 0.5 * (1.0 + np.cos(np.pi * u))
        dshape = -0.5 * np.pi * np.sin(np.pi * u) / ramp * np.sign(d)  # d shape / dx
        y_ref = np.where(inside, side * self.pass_y * shape, 0.0)
        slope = np.where(inside, side * self.pass_y * dshape, 0.0)

        err = y_ref - y
        # far off the path (> 0.5): slow down, down to half speed, to make room for the correction
        vx = self.SPEED * np.clip(1.25 - 0.5 * np.abs(err), 0.5, 1.0)
        vy = vx * slope + self.GAIN * err
        return np.clip(np.stack([vx, vy], axis=-1), -1.0, 1.0)
