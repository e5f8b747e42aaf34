"""ObstacleAvoid: a disk under velocity control runs a course of forks.

The stage of mode averaging. Round obstacles sit on the straight line from the
start to the goal; each can be passed on the left or on the right, and walls
funnel the two ways back together into a narrow channel before the next fork,
so that the position no longer tells which way a demonstrator went and every
fork is a fresh ambiguity (like the pipes of Flappy Bird). The mean of "go
left" and "go right" points straight at the obstacle.

World frame (the units of ``info["agent_pos"]`` and of ``draw(ax)``): ``x``
runs along the course from the start (small ``x``) to the goal (large ``x``),
``y`` is lateral with ``y = 0`` the straight line through every obstacle.
The agent travels towards +x, so **left** of the direction of travel is
**+y** (up in ``draw`` and ``render``) and right is -y.

Calibration (the defaults, measured with 200 seeded episodes per style and the
kit's MSE behavior cloning, 3 training seeds x 100 evaluation episodes): each
expert style succeeds every time; the average of the left and right experts'
actions drives into the first obstacle every time; an MLP trained with MSE on
left-only demos succeeds every time, one trained on 50/50 left/right demos
almost never (also when 4x wider). What makes it so: the channel is exactly as
wide as the agent, so every trajectory leaves it on the centre line, where the
two styles are on the same states and disagree; their swerves start at the
channel exit and pass the obstacle with little room (0.15), so a policy that
commits to a side late, as the averaging one does, clips the obstacle (with
0.01 of play in the channel, MSE escapes several times more often). Five
forks compound the rare escapes; a small actuation noise keeps each fork a
fresh draw. A policy that samples one mode (a Gaussian mixture head) passes.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import gymnasium as gym
import numpy as np
import pymunk
from gymnasium import spaces

from course_il.envs import ResetNeeded, check_max_steps, check_reset_options, warn_no_render_mode

MODES = ("left", "right", "mixed", "none")
END_REASONS = ("goal", "collision", "time_limit")
N_FORKS = 5
MAX_STEPS = 500

# collision types of the pymunk shapes
_AGENT, _OBSTACLE, _WALL = 1, 2, 3


@dataclass(frozen=True)
class Course:
    """The static geometry of a course, in world units.

    Fork ``k`` is the round obstacle at ``(fork_x[k], 0)``. Before it a
    straight channel (half-width ``channel_half_width``, by default the
    agent's radius; ``channel_length`` long) ends ``exit_distance`` ahead of
    the obstacle's centre; the walls then open steeply (over ``opening``) into a chamber of half-width
    ``chamber_half_width``, stay wide until ``plateau`` past the obstacle and
    close again, as a funnel, into the next fork's channel. Chamber ``k``
    spans ``[chamber_x[k], chamber_x[k + 1])``, boundaries halfway between
    obstacles (inside the channels). The corridor's half-width ``h(x)`` is
    piecewise linear through ``(wall_x[i], wall_h[i])``: the walls are
    ``y = +-h(x)``, plus a back wall at ``x = 0`` and an end wall at
    ``x = length``.
    """

    n_forks: int
    agent_radius: float
    obstacle_radius: float
    fork_spacing: float  # distance between consecutive obstacles
    chamber_half_width: float
    channel_half_width: float
    channel_length: float
    exit_distance: float  # channel exit -> obstacle centre, along x
    opening: float
    plateau: float
    start_x: float
    start_noise: float  # start y ~ U(-start_noise, start_noise)
    goal_x: float  # success once the agent's centre reaches x >= goal_x
    length: float
    chamber_x: tuple[float, ...]
    fork_x: tuple[float, ...]
    wall_x: tuple[float, ...]
    wall_h: tuple[float, ...]

    @property
    def half_height(self) -> float:
        """Largest corridor half-width: the y-extent of the world is [-half_height, half_height]."""
        return max(self.wall_h)

    def half_width_at(self, x: np.ndarray | float) -> np.ndarray:
        """Corridor half-width h(x) at ``x`` (any shape)."""
        return np.interp(x, self.wall_x, self.wall_h)


def make_course(
    n_forks: int = N_FORKS,
    *,
    start_noise: float = 0.3,
    agent_radius: float = 0.25,
    obstacle_radius: float = 1.0,
    fork_spacing: float = 6.0,
    chamber_half_width: float = 2.0,
    channel_half_width: float = 0.25,
    channel_length: float = 1.5,
    exit_distance: float = 1.8,
    opening: float = 0.5,
    plateau: float = 1.0,
) -> Course:
    """Lay out a course of ``n_forks`` forks (see :class:`Course`); the defaults are calibrated."""
    e, L, P = exit_distance, channel_length, fork_spacing
    if not plateau < P - e - L:
        raise ValueError(f"plateau ({plateau}) must end before the next channel: need plateau < spacing - exit - channel")
    if not opening < e - obstacle_radius:
        raise ValueError(f"opening ({opening}) must end before the obstacle: need opening < exit_distance - radius")
    if not agent_radius <= channel_half_width:
        raise ValueError(f"the agent (radius {agent_radius}) must fit the channel (half-width {channel_half_width})")
    start_half = 0.6
    start_x = 0.55
    # start area, then a funnel into the first channel
    wall_x = [0.0, 0.9, 1.7]
    wall_h = [start_half, start_half, channel_half_width]
    x0 = 1.7 + L + e
    fork_x = tuple(x0 + k * P for k in range(n_forks))
    for xk in fork_x:
        wall_x += [xk - e, xk - e + opening, xk + plateau, xk + P - e - L]
        wall_h += [channel_half_width, chamber_half_width, chamber_half_width, channel_half_width]
    # a last channel (as if to one more fork), then the goal area
    last_exit = fork_x[-1] + P - e
    goal_x = last_exit + 0.5
    length = goal_x + 1.0
    wall_x += [last_exit, last_exit + 0.3, length]
    wall_h += [channel_half_width, start_half, start_half]
    chamber_x = tuple(xk - 0.5 * P for xk in fork_x) + (fork_x[-1] + 0.5 * P,)
    return Course(
        n_forks=n_forks,
        agent_radius=agent_radius,
        obstacle_radius=obstacle_radius,
        fork_spacing=P,
        chamber_half_width=chamber_half_width,
        channel_half_width=channel_half_width,
        channel_length=L,
        exit_distance=e,
        opening=opening,
        plateau=plateau,
        start_x=start_x,
        start_noise=start_noise,
        goal_x=goal_x,
        length=length,
        chamber_x=chamber_x,
        fork_x=fork_x,
        wall_x=tuple(wall_x),
        wall_h=tuple(wall_h),
    )


class ObstacleAvoidEnv(gym.Env):
    """Reach the goal through a course of forks without touching an obstacle.

    ## Description

    A disk agent (radius 0.25) under velocity control starts at the left end
    of a corridor and must reach the goal region at the right end. On the way
    lie ``n_forks`` (5) round obstacles (radius 1.0) on the centre line
    ``y = 0``, 6 apart. Each sits in a wide chamber and can be passed on the left (+y)
    or on the right (-y). Between chambers the walls funnel into a straight
    channel exactly as wide as the agent, which puts both ways back on the
    centre line: after a channel the position says nothing about the side
    taken before it, so every fork is a new ambiguity for a learner. The
    channel ends 1.8 before the next obstacle's centre, where the walls open.
    Physics is pymunk 7: a dynamic body for the agent, static circles for
    the obstacles, static segments for the walls.

    Touching an obstacle ends the episode ("collision"). The walls are not
    fatal, they only block: the agent slides along them (frictionless),
    which is what makes them a funnel. Left and right are relative to the
    direction of travel (+x): left is +y, up in ``draw`` and ``render``.

    ## Action Space

    ``Box(-1, 1, (2,), float32)``: the desired velocity ``(vx, vy) / V_MAX``
    (``V_MAX`` = 2 world units per second). The body takes this velocity,
    plus actuation noise ``N(0, action_noise**2)`` per component, at the
    start of each step (``DT`` = 0.1 s, 5 physics substeps); a wall contact
    removes the velocity component into the wall. Out-of-range values are
    clipped to [-1, 1] per component; NaN, inf or a shape other than (2,)
    raise ``ValueError``.

    ## Observation Space

    ``Box(-1, 1, (3,), float32)``, all from the agent's position:

    | index | meaning |
    |---|---|
    | 0 | progress ``2 x / length - 1``: -1 at the back wall, +1 at the end wall |
    | 1 | lateral offset ``y / half_height``: +1 at the widest left wall (y = +2), -1 at the right |
    | 2 | phase in the current chamber, ``(x - fork_x[k]) / 3`` clipped to [-1, 1]: -1 halfway back to the previous obstacle, 0 level with obstacle ``k``, +1 halfway to the next |

    The phase makes the forks alike to a network, as pipes are in Flappy
    Bird. Position alone is Markov: the velocity is commanded every step, so
    nothing else carries over. ``pos_to_obs`` / ``obs_to_pos`` convert.

    ## Rewards

    The progress along the course each step, ``(x_new - x_old) / (goal_x -
    start_x)`` (a run to the goal collects about 1), and -1 on a collision.

    ## Starting State

    At rest at ``x = 0.55``, ``y ~ U(-start_noise, start_noise)``, drawn from
    ``self.np_random`` (as is the actuation noise).
    ``reset(options={"start_y": y})`` starts at that ``y`` instead (``|y| <=
    0.35``, inside the start area); no other option is accepted.

    ## Episode End

    * terminated, ``end_reason="collision"``: the agent touched an obstacle;
    * terminated, ``end_reason="goal"``, ``success=True``: the agent's centre
      reached ``x >= goal_x`` (the green region);
    * truncated, ``end_reason="time_limit"``: ``max_steps`` steps went by
      (the env's own horizon, equal to the registered ``max_episode_steps``).

    ``info`` on every reset and step: ``success`` (bool), ``end_reason``
    (None while running), ``agent_pos`` (world ``(x, y)``, float64 (2,)),
    ``fork_sides`` (one letter per fork passed so far, "L" or "R": the sign
    of ``y`` when the agent's centre first crosses the obstacle's ``x``, for
    any policy) and ``mode`` in ``MODES``: "left" if every fork passed so far
    was passed on the left, "right" likewise, "mixed" otherwise, "none"
    before the first.

    ## Arguments

    ``gym.make("course_il/ObstacleAvoid-v0", render_mode=None, n_forks=5,
    start_noise=0.3, action_noise=0.02, max_steps=500)``. The lecture's
    numbers are calibrated for the defaults. ``render_mode="rgb_array"``
    makes ``render()`` return an (H, W, 3) uint8 top view drawn with numpy;
    without a render mode ``render()`` warns once and returns None
    (Gymnasium's convention). ``max_steps`` is the horizon; ``gym.make``'s
    time limit stays at the registered 500, so to lengthen an episode pass
    both: ``gym.make(id, max_steps=N, max_episode_steps=N)``.

    ## Version History

    * v0: initial version.
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 10}
    MODES = MODES
    END_REASONS = END_REASONS
    RESET_OPTIONS = ("start_y",)

    V_MAX = 2.0  # world units per second at |action| = 1
    DT = 0.1  # seconds per env step
    SUBSTEPS = 5

    def __init__(
        self,
        render_mode: str | None = None,
        n_forks: int = N_FORKS,
        start_noise: float = 0.3,
        action_noise: float = 0.02,
        max_steps: int = MAX_STEPS,
    ) -> None:
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode must be None or one of {self.metadata['render_modes']}, got {render_mode!r}")
        if isinstance(n_forks, bool) or not isinstance(n_forks, (int, np.integer)) or not 1 <= n_forks <= 20:
            raise ValueError(f"n_forks must be an int in [1, 20], got {n_forks!r}")
        if not (isinstance(start_noise, (int, float)) and 0.0 <= start_noise <= 0.3):
            # beyond 0.3 the agent would not fit the start area (half-width 0.6)
            raise ValueError(f"start_noise must be a number in [0, 0.3], got {start_noise!r}")
        if not (isinstance(action_noise, (int, float)) and 0.0 <= action_noise <= 0.5):
            raise ValueError(f"action_noise must be a number in [0, 0.5] (action units), got {action_noise!r}")
        self.max_steps = check_max_steps("ObstacleAvoidEnv", max_steps)
        self.render_mode = render_mode
        self.action_noise = float(action_noise)
        self.course = make_course(int(n_forks), start_noise=float(start_noise))
        c = self.course

        self.action_space = spaces.Box(-1.0, 1.0, shape=(2,), dtype=np.float32)
        self.observation_space = spaces.Box(-1.0, 1.0, shape=(3,), dtype=np.float32)
        # obs[:2] = pos * _scale + _offset
        self._scale = np.array([2.0 / c.length, 1.0 / c.half_height])
        self._offset = np.array([-1.0, 0.0])
        self._fork_x = np.array(c.fork_x)
        self._half_spacing = 0.5 * c.fork_spacing
        # the same numbers as Python floats, for one position per step (_one_obs)
        self._scale_f, self._offset_f = tuple(map(float, self._scale)), tuple(map(float, self._offset))
        self._fork_x_f = tuple(map(float, self._fork_x))
        self._reward_scale = 1.0 / (c.goal_x - c.start_x)

        self._space, self._body = self._build_space()
        self._background: np.ndarray | None = None
        self._pos = np.array([c.start_x, 0.0])
        self._started = False
        self._over = False

    # ------------------------------------------------------------------ physics

    def _build_space(self) -> tuple[pymunk.Space, pymunk.Body]:
        c = self.course
        space = pymunk.Space()
        space.gravity = (0.0, 0.0)
        # small slop: the walls are a tight funnel, visible overlap would read as cheating
        space.collision_slop = 0.005
        static = space.static_body
        shapes: list[pymunk.Shape] = []
        wall_r = 0.0  # thin walls: the surface is exactly y = +-h(x), as drawn
        pts = list(zip(c.wall_x, c.wall_h))
        for (x0, h0), (x1, h1) in zip(pts[:-1], pts[1:]):
            shapes.append(pymunk.Segment(static, (x0, h0), (x1, h1), wall_r))
            shapes.append(pymunk.Segment(static, (x0, -h0), (x1, -h1), wall_r))
        h_first, h_last = c.wall_h[0], c.wall_h[-1]
        shapes.append(pymunk.Segment(static, (0.0, -h_first), (0.0, h_first), wall_r))
        shapes.append(pymunk.Segment(static, (c.length, -h_last), (c.length, h_last), wall_r))
        for s in shapes:
            s.collision_type = _WALL
            s.friction = 0.0
            s.elasticity = 0.0
        for xk in c.fork_x:
            obstacle = pymunk.Circle(static, c.obstacle_radius, (xk, 0.0))
            obstacle.collision_type = _OBSTACLE
            obstacle.friction = 0.0
            shapes.append(obstacle)
        body = self._make_agent((c.start_x, 0.0))
        space.add(body, *body.shapes, *shapes)
        space.on_collision(_AGENT, _OBSTACLE, begin=self._on_obstacle_contact)
        return space, body

    def _make_agent(self, position: tuple[float, float]) -> pymunk.Body:
        # infinite moment: the disk never spins, velocity control sets only its translation
        body = pymunk.Body(1.0, math.inf)
        body.position = position
        agent = pymunk.Circle(body, self.course.agent_radius)
        agent.collision_type = _AGENT
        agent.friction = 0.0
        agent.elasticity = 0.0
        return body

    def _on_obstacle_contact(self, arbiter: pymunk.Arbiter, space: pymunk.Space, data: Any) -> None:
        self._hit = True

    # --------------------------------------------------------------- conversions

    def fork_phase(self, x: np.ndarray) -> np.ndarray:
        """Phase in the current chamber (obs[2]) for world ``x`` (any shape).

        ``(x - fork_x[k]) / (fork_spacing / 2)`` clipped to [-1, 1], where ``k``
        is the chamber holding ``x`` (the first one before it, the last after).
        """
        c = self.course
        k = np.clip(np.floor((x - c.chamber_x[0]) / c.fork_spacing), 0, c.n_forks - 1).astype(int)
        return np.clip((x - self._fork_x[k]) / self._half_spacing, -1.0, 1.0)

    def pos_to_obs(self, pos: np.ndarray) -> np.ndarray:
        """World positions (..., 2) -> observations (..., 3) float32 in [-1, 1]."""
        pos = np.asarray(pos, dtype=np.float64)
        if pos.shape[-1:] != (2,):
            raise ValueError(f"positions have shape (2,) or (B, 2), got {pos.shape}")
        if pos.shape == (2,):  # one position, every step: the same float64 arithmetic on Python floats (4x faster)
            return self._one_obs(float(pos[0]), float(pos[1]))
        xy = np.clip(pos * self._scale + self._offset, -1.0, 1.0)
        phase = self.fork_phase(pos[..., 0])
        return np.concatenate([xy, phase[..., None]], axis=-1).astype(np.float32)

    def _one_obs(self, x: float, y: float) -> np.ndarray:
        c = self.course
        (sx, sy), (ox, oy) = self._scale_f, self._offset_f
        k = min(max(math.floor((x - c.chamber_x[0]) / c.fork_spacing), 0), c.n_forks - 1)
        phase = (x - self._fork_x_f[k]) / self._half_spacing
        return np.array([min(max(x * sx + ox, -1.0), 1.0), min(max(y * sy + oy, -1.0), 1.0),
                         min(max(phase, -1.0), 1.0)], dtype=np.float32)

    def obs_to_pos(self, obs: np.ndarray) -> np.ndarray:
        """Observations (..., 3) -> world positions (..., 2) float64."""
        obs = np.asarray(obs, dtype=np.float64)
        if obs.shape[-1:] != (3,):
            raise ValueError(f"ObstacleAvoid observations have shape (3,) or (B, 3), got {obs.shape}")
        return (obs[..., :2] - self._offset) / self._scale

    # ------------------------------------------------------------------- gym API

    def reset(self, *, seed: int | None = None, options: dict | None = None) -> tuple[np.ndarray, dict]:
        """Start an episode at the start area; returns ``(obs (3,) float32, info)``.

        ``seed`` reseeds ``self.np_random`` (start offset and actuation noise).
        ``options``: None, or ``{"start_y": y}`` to start at lateral ``y`` (a
        number with ``|y| <= 0.35``) instead of the random offset; any other
        key raises ValueError.
        """
        super().reset(seed=seed)
        options = check_reset_options(self, options)
        c = self.course
        y0 = float(self.np_random.uniform(-c.start_noise, c.start_noise)) if c.start_noise > 0 else 0.0
        if options.get("start_y") is not None:
            y_opt = options["start_y"]
            limit = 0.6 - c.agent_radius  # the start area's half-width less the agent's radius
            if isinstance(y_opt, bool) or not isinstance(y_opt, (int, float, np.integer, np.floating)) \
                    or not abs(float(y_opt)) <= limit:
                raise ValueError(f"ObstacleAvoidEnv.reset: options['start_y'] must be a number in "
                                 f"[-{limit}, {limit}], got {y_opt!r}")
            y0 = float(y_opt)
        # a new agent body each episode: the old one carries the contact solver's bias velocity and
        # cached contacts from the last episode into the first step, which breaks seeded determinism
        self._space.remove(self._body, *self._body.shapes)
        self._body = self._make_agent((c.start_x, y0))
        self._space.add(self._body, *self._body.shapes)
        self._hit = False
        self._steps = 0
        self._next_fork = 0
        self._fork_sides = ""
        self._mode = "none"
        self._started = True
        self._over = False
        self._pos = np.array([c.start_x, y0])
        return self._obs(), self._info(False, None)

    def step(self, action: np.ndarray) -> tuple[np.ndarray, float, bool, bool, dict]:
        """Command the velocity ``action`` (2,) = (vx, vy) / V_MAX for ``DT``; returns Gymnasium's 5-tuple.

        Out-of-range components are clipped to [-1, 1]; NaN, inf or a shape
        other than (2,) raise ValueError; a step before ``reset`` or after the
        episode ended raises RuntimeError. See the class docstring for the
        reward and the episode end.
        """
        if not self._started:
            raise RuntimeError("ObstacleAvoidEnv.step() called before reset(); call env.reset(seed=...) first")
        if self._over:
            raise RuntimeError("ObstacleAvoidEnv.step() called after the episode ended; call env.reset() first")
        a = np.asarray(action, dtype=np.float64)
        if a.shape != (2,):
            raise ValueError(f"ObstacleAvoid action must have shape (2,) (vx, vy) in [-1, 1], got shape {a.shape}: {action!r}")
        ax, ay = float(a[0]), float(a[1])
        if not (math.isfinite(ax) and math.isfinite(ay)):
            raise ValueError(f"ObstacleAvoid action must be finite, got {action!r}")
        ax = -1.0 if ax < -1.0 else (1.0 if ax > 1.0 else ax)
        ay = -1.0 if ay < -1.0 else (1.0 if ay > 1.0 else ay)

        body = self._body
        if self.action_noise > 0.0:
            nx, ny = self.np_random.normal(0.0, self.action_noise, 2)
            ax, ay = ax + nx, ay + ny
        body.velocity = (ax * self.V_MAX, ay * self.V_MAX)
        h = self.DT / self.SUBSTEPS
        for _ in range(self.SUBSTEPS):
            self._space.step(h)
            if self._hit:
                break
        x_old = self._pos[0]
        x, y = body.position
        self._pos = np.array([x, y])
        self._steps += 1

        # forks crossed this step: the side is the sign of y at the crossing
        c = self.course
        while self._next_fork < c.n_forks and x >= c.fork_x[self._next_fork]:
            self._fork_sides += "L" if y > 0.0 else "R"
            self._next_fork += 1
            s = self._fork_sides
            self._mode = "left" if "R" not in s else ("right" if "L" not in s else "mixed")

        reward = (x - x_old) * self._reward_scale
        terminated = truncated = success = False
        end_reason = None
        if self._hit:
            terminated, end_reason, reward = True, "collision", reward - 1.0
        elif x >= c.goal_x:
            terminated = success = True
            end_reason = "goal"
        elif self._steps >= self.max_steps:
            truncated, end_reason = True, "time_limit"
        self._over = terminated or truncated
        return self._obs(), float(reward), terminated, truncated, self._info(success, end_reason)

    def _obs(self) -> np.ndarray:
        # one definition of the observation: pos_to_obs (which also keeps it inside the Box
        # when the contact solver lets the disk sink a hair into a wall)
        return self.pos_to_obs(self._pos)

    def _info(self, success: bool, end_reason: str | None) -> dict:
        return {
            "success": success,
            "end_reason": end_reason,
            "agent_pos": self._pos.copy(),
            "fork_sides": self._fork_sides,
            "mode": self._mode,
        }

    # ----------------------------------------------------------------- drawing

    def draw(self, ax: Any, *, agent: bool = False) -> Any:
        """Draw the course on a matplotlib axis in world units; returns ``ax``.

        Walls (grey), obstacles (red), the start area (blue outline) and the
        goal region (green). ``agent=True`` also draws the agent where it is.
        """
        from matplotlib.patches import Circle, Rectangle

        c = self.course
        H = c.half_height + 0.3
        xs = np.array(c.wall_x)
        hs = np.array(c.wall_h)
        wall_kw = dict(color="0.55", linewidth=0)
        ax.fill_between(xs, hs, H, **wall_kw)
        ax.fill_between(xs, -H, -hs, **wall_kw)
        ax.add_patch(Rectangle((-0.3, -H), 0.3, 2 * H, **wall_kw))
        ax.add_patch(Rectangle((c.length, -H), 0.3, 2 * H, **wall_kw))
        ax.add_patch(Rectangle((c.goal_x, -hs[-1]), c.length - c.goal_x, 2 * hs[-1], color="tab:green", alpha=0.35, linewidth=0))
        ax.add_patch(
            Rectangle((c.start_x - c.agent_radius, -c.start_noise - c.agent_radius), 2 * c.agent_radius,
                      2 * (c.start_noise + c.agent_radius), fill=False, edgecolor="tab:blue", linestyle="--", linewidth=1)
        )
        for xk in c.fork_x:
            ax.add_patch(Circle((xk, 0.0), c.obstacle_radius, color="tab:red"))
        if agent and self._started:
            ax.add_patch(Circle(tuple(self._pos), c.agent_radius, color="tab:blue"))
        ax.set_xlim(-0.3, c.length + 0.3)
        ax.set_ylim(-H, H)
        ax.set_aspect("equal")
        ax.set_xlabel("x (towards the goal)")
        ax.set_ylabel("y (left +)")
        return ax

    _PX_PER_UNIT = 24

    def render(self) -> np.ndarray | None:
        """(H, W, 3) uint8 top view of the course and the agent (numpy only).

        Without a render mode: warns once and returns None (Gymnasium's
        convention). Before the first ``reset``: raises ``ResetNeeded``.
        """
        if self.render_mode is None:
            warn_no_render_mode(self)
            return None
        if not self._started:
            raise ResetNeeded("ObstacleAvoidEnv.render() called before reset(): call env.reset(seed=...) first")
        if self._background is None:
            self._background = self._draw_background()
        img = self._background.copy()
        self._stamp_disk(img, self._pos, self.course.agent_radius, (40, 90, 200))
        return img

    def _pixel_grid(self) -> tuple[np.ndarray, np.ndarray]:
        c = self.course
        s = self._PX_PER_UNIT
        W = int(math.ceil(c.length * s))
        H = int(math.ceil(2 * c.half_height * s))
        # pixel centres in world units; row 0 is the top (largest y)
        px = (np.arange(W) + 0.5) / s
        py = c.half_height - (np.arange(H) + 0.5) / s
        return px, py

    def _draw_background(self) -> np.ndarray:
        c = self.course
        px, py = self._pixel_grid()
        X, Y = np.meshgrid(px, py)
        img = np.empty(X.shape + (3,), dtype=np.uint8)
        img[:] = (245, 245, 240)
        img[np.abs(Y) > c.half_width_at(X)] = (140, 140, 140)
        img[(X >= c.goal_x) & (np.abs(Y) <= c.half_width_at(X))] = (170, 220, 170)
        for xk in c.fork_x:
            img[(X - xk) ** 2 + Y**2 <= c.obstacle_radius**2] = (210, 60, 50)
        return img

    def _stamp_disk(self, img: np.ndarray, center: np.ndarray, radius: float, color: tuple[int, int, int]) -> None:
        c = self.course
        s = self._PX_PER_UNIT
        col = (center[0] * s) - 0.5
        row = (c.half_height - center[1]) * s - 0.5
        rad = radius * s
        r0, r1 = max(int(row - rad), 0), min(int(row + rad) + 2, img.shape[0])
        c0, c1 = max(int(col - rad), 0), min(int(col + rad) + 2, img.shape[1])
        rr, cc = np.mgrid[r0:r1, c0:c1]
        mask = (rr - row) ** 2 + (cc - col) ** 2 <= rad**2
        img[r0:r1, c0:c1][mask] = color
