"""PushT: push a T-shaped block onto its goal pose with a disk (the diffusion-policy benchmark).

The task of Chi et al., *Diffusion Policy* (2023), rebuilt on pymunk 7 with
the benchmark's geometry and dynamics and with no pygame, opencv or shapely:

* workspace 512 x 512 (pixels = world units; ``y`` points **down**, as in the
  benchmark's images), walls along x, y = 5 and 506 (segments of radius 2);
* the agent: a kinematic disk of radius 15 whose velocity a PD controller
  drives towards the commanded target, ``v += (k_p (target - p) - k_v v) dt``
  with ``k_p = 100``, ``k_v = 20``, ``dt = 0.01`` s, 10 substeps per action
  (actions at 10 Hz);
* the block: a T of two boxes in its body frame, the bar ``[-60, 60] x [0, 30]``
  (120 x 30) and the stem ``[-15, 15] x [30, 120]`` (30 x 90, so the T is
  120 wide and 120 tall), mass 1, the benchmark's moment of inertia (twice
  the bar's about the body origin: 3000) and centre of gravity ``(0, 45)``
  (the mean of the two boxes' centroids, as in the benchmark);
* no friction anywhere and no damping term: pymunk's ``damping = 0`` zeroes
  every velocity at each substep, so the block moves only while it is pushed
  (quasi-static pushing);
* the agent is kinematic (infinite mass): the block cannot stop it, the walls do
  not hold it, and it can squeeze the block into (even partly through) a wall,
  as in the benchmark;
* the goal pose ``(256, 256, pi/4)``; coverage = area(block T inside goal T) /
  area(goal T), computed exactly (:func:`coverage`);
* reward ``clip(coverage / 0.95, 0, 1)``, success (and termination) at
  coverage >= 0.95.

Coverage is exact, not rasterised: the T is the union of two convex boxes
with disjoint interiors, so area(B ∩ G) = sum over the four pairs of
area(B_i ∩ G_j) (inclusion-exclusion whose overlap terms all have zero area),
and each convex-convex intersection is a Sutherland-Hodgman clip. The result
agrees with gym-pusht's shapely to rounding (differences below 1e-14 on
every step of the parity check, ``benchmarks/pusht.py``).
"""

from __future__ import annotations

import math
from typing import Any

import gymnasium as gym
import numpy as np
import pymunk
from gymnasium import spaces

from course_il.envs import ResetNeeded, check_max_steps, check_reset_options, warn_no_render_mode

# --- the benchmark's constants -------------------------------------------------------------
WORKSPACE = 512.0
WALL_LO, WALL_HI, WALL_RADIUS = 5.0, 506.0, 2.0
AGENT_RADIUS = 15.0
K_P, K_V = 100.0, 20.0
DT = 0.01  # s per physics substep
SUBSTEPS = 10  # physics substeps per action (10 Hz control)
BLOCK_MASS = 1.0
GOAL_POSE = (256.0, 256.0, math.pi / 4)  # x, y, angle of the goal T's body origin
SUCCESS_COVERAGE = 0.95
MAX_STEPS = 300  # the horizon LeRobot and the Diffusion Policy paper evaluate PushT with

# the T in its body frame: (bar, stem), each a box as (x0, x1, y0, y1)
BAR = (-60.0, 60.0, 0.0, 30.0)
STEM = (-15.0, 15.0, 30.0, 120.0)
BLOCK_COG = (0.0, 45.0)  # mean of the box centroids (0, 15) and (0, 75), as the benchmark sets it
# the outline of the T, clockwise on screen (y down) from the bar's top-left corner: the 8 keypoints
#   0-----------1
#   7---6   3---2
#       |   |
#       5---4
T_OUTLINE = (
    (-60.0, 0.0), (60.0, 0.0), (60.0, 30.0), (15.0, 30.0),
    (15.0, 120.0), (-15.0, 120.0), (-15.0, 30.0), (-60.0, 30.0),
)
T_AREA = 120.0 * 30.0 + 30.0 * 90.0  # 6300

MODES = ("cw", "ccw", "none")
END_REASONS = ("goal", "time_limit")
TURN_MODE = math.pi / 6  # net block rotation that names a mode (30 degrees)

_RGB = {
    "background": (255, 255, 255),
    "wall": (211, 211, 211),
    "goal": (144, 238, 144),
    "block": (119, 136, 153),
    "agent": (65, 105, 225),
    "target": (220, 40, 40),
}


# --- exact coverage by polygon clipping --------------------------------------------------------


def _box_corners(box: tuple[float, float, float, float]) -> tuple[tuple[float, float], ...]:
    x0, x1, y0, y1 = box
    # counter-clockwise in standard axes (clockwise on a y-down screen); the orientation only matters
    # for the sign of the half-planes below, which _half_planes works out from the corners
    return ((x0, y0), (x1, y0), (x1, y1), (x0, y1))


def t_boxes(pose: tuple[float, float, float] | np.ndarray) -> list[list[tuple[float, float]]]:
    """The T at ``pose`` = (x, y, angle) of its body origin: its two boxes as world corner lists."""
    x, y, a = (float(v) for v in pose)
    c, s = math.cos(a), math.sin(a)
    return [[(x + c * u - s * v, y + s * u + c * v) for u, v in _box_corners(box)] for box in (BAR, STEM)]


def polygon_area(poly: list[tuple[float, float]] | np.ndarray) -> float:
    """Area of a simple polygon (shoelace formula), whatever its orientation."""
    n = len(poly)
    if n < 3:
        return 0.0
    total = 0.0
    x_prev, y_prev = poly[-1]
    for x, y in poly:
        total += x_prev * y - x * y_prev
        x_prev, y_prev = x, y
    return abs(0.5 * total)


def _half_planes(convex: list[tuple[float, float]]) -> list[tuple[float, float, float]]:
    """Half-planes (nx, ny, c) with n . p <= c inside, one per edge of a convex polygon."""
    sign = 1.0 if _signed_area(convex) > 0 else -1.0
    planes = []
    n = len(convex)
    for i in range(n):
        (x0, y0), (x1, y1) = convex[i], convex[(i + 1) % n]
        # outward normal of edge i: the edge direction turned clockwise for a positive orientation
        nx, ny = sign * (y1 - y0), sign * (x0 - x1)
        planes.append((nx, ny, nx * x0 + ny * y0))
    return planes


def _signed_area(poly: list[tuple[float, float]]) -> float:
    total = 0.0
    x_prev, y_prev = poly[-1]
    for x, y in poly:
        total += x_prev * y - x * y_prev
        x_prev, y_prev = x, y
    return 0.5 * total


def clip_convex(subject: list[tuple[float, float]], clip: list[tuple[float, float]]) -> list[tuple[float, float]]:
    """Sutherland-Hodgman: ``subject`` (any simple polygon) clipped to the convex polygon ``clip``.

    Returns the vertices of the intersection ([] when they do not overlap).
    """
    return _clip_planes(list(subject), _half_planes(list(clip)))


def _clip_planes(poly: list[tuple[float, float]], planes: list[tuple[float, float, float]]) -> list[tuple[float, float]]:
    for nx, ny, c in planes:
        if not poly:
            break
        out = []
        px, py = poly[-1]
        dp = nx * px + ny * py - c
        for qx, qy in poly:
            dq = nx * qx + ny * qy - c
            if dq <= 0.0:
                if dp > 0.0:  # entering: the crossing point, then q
                    t = dp / (dp - dq)
                    out.append((px + t * (qx - px), py + t * (qy - py)))
                out.append((qx, qy))
            elif dp <= 0.0:  # leaving: only the crossing point
                t = dp / (dp - dq)
                out.append((px + t * (qx - px), py + t * (qy - py)))
            px, py, dp = qx, qy, dq
        poly = out
    return poly


class _GoalClipper:
    """Coverage against one fixed goal pose, with the goal's half-planes and bounding circles precomputed."""

    def __init__(self, goal_pose: tuple[float, float, float]) -> None:
        self.boxes = t_boxes(goal_pose)
        self.planes = [_half_planes(b) for b in self.boxes]
        self.centres = [(sum(p[0] for p in b) / 4, sum(p[1] for p in b) / 4) for b in self.boxes]
        self.radii = [math.hypot(b[0][0] - c[0], b[0][1] - c[1]) for b, c in zip(self.boxes, self.centres)]
        self.area = sum(polygon_area(b) for b in self.boxes)

    def coverage(self, pose: tuple[float, float, float]) -> float:
        total = 0.0
        for box, r_box in zip(t_boxes(pose), self.radii):
            cx = 0.25 * (box[0][0] + box[1][0] + box[2][0] + box[3][0])
            cy = 0.25 * (box[0][1] + box[1][1] + box[2][1] + box[3][1])
            for planes, (gx, gy), r_goal in zip(self.planes, self.centres, self.radii):
                # boxes whose bounding circles are apart cannot overlap (the usual case far from the goal)
                if (cx - gx) ** 2 + (cy - gy) ** 2 >= (r_box + r_goal) ** 2:
                    continue
                total += polygon_area(_clip_planes(box, planes))
        return total / self.area


_GOAL_CLIPPER = _GoalClipper(GOAL_POSE)


def coverage(pose: tuple[float, float, float] | np.ndarray,
             goal_pose: tuple[float, float, float] | np.ndarray = GOAL_POSE) -> float:
    """Fraction of the goal T's area that the T at ``pose`` covers, exactly (in [0, 1]).

    Poses are (x, y, angle) of the T's body origin (the middle of the bar's
    outer edge), in world units and radians.
    """
    goal = tuple(float(v) for v in goal_pose)
    clipper = _GOAL_CLIPPER if goal == GOAL_POSE else _GoalClipper(goal)
    return clipper.coverage(tuple(float(v) for v in pose))


def keypoints(pose: tuple[float, float, float] | np.ndarray) -> np.ndarray:
    """World positions (8, 2) of the T's outline vertices ``T_OUTLINE`` at ``pose``; batched: (B, 3) -> (B, 8, 2)."""
    pose = np.asarray(pose, dtype=np.float64)
    local = np.array(T_OUTLINE)  # (8, 2)
    c, s = np.cos(pose[..., 2])[..., None], np.sin(pose[..., 2])[..., None]  # (..., 1)
    x = pose[..., 0:1] + c * local[:, 0] - s * local[:, 1]
    y = pose[..., 1:2] + s * local[:, 0] + c * local[:, 1]
    return np.stack([x, y], axis=-1)


class PushTEnv(gym.Env):
    """Push the T-shaped block onto the green goal T with a disk.

    ## Description

    The benchmark of Diffusion Policy (Chi et al., 2023) on pymunk 7; the
    module docstring lists the geometry and the dynamics. The agent is a disk
    (radius 15) that follows the commanded target position under a PD
    controller; it is kinematic, so the block cannot stop it and the walls
    do not hold it. The block (a T, 120 wide and 120 tall) slides without
    friction and stops the moment it is no longer pushed. Coordinates are
    pixels of the 512 x 512 workspace with ``y`` pointing down (as rendered):
    a growing block angle turns the T **clockwise** on screen.

    ## Action Space

    ``Box(-1, 1, (2,), float32)``: the target position of the agent,
    ``target = (action + 1) * 256`` (so -1 is the workspace's left/top edge,
    +1 its right/bottom edge). Out-of-range components are clipped to
    [-1, 1]; NaN, inf or a shape other than (2,) raise ``ValueError``.

    ## Observation Space

    ``obs_type="state"`` (default): ``Box(-1, 1, (5,), float32)``

    | index | meaning |
    |---|---|
    | 0, 1 | agent position ``p / 256 - 1`` |
    | 2, 3 | block position (its body origin, the middle of the bar's outer edge) ``/ 256 - 1`` |
    | 4 | block angle ``(angle mod 2 pi) / pi - 1`` (wraps from +1 to -1 at angle 0) |

    ``obs_type="keypoints"``: ``Box(-1, 1, (18,), float32)``: the agent
    position and the 8 outline vertices of the T (``T_OUTLINE``, in that
    order), each ``/ 256 - 1``; continuous in the block's pose, the better
    input for a network. ``state_to_obs`` / ``obs_to_state`` convert between
    observations and the pixel state ``(agent x, agent y, block x, block y,
    angle)``.

    ## Rewards

    ``clip(coverage / 0.95, 0, 1)`` every step, where coverage is the
    fraction of the goal T covered by the block (exact, see :func:`coverage`).

    ## Starting State

    As gym-pusht: agent position and block position integers drawn
    uniformly from [50, 450) and [100, 400) (``self.np_random.integers``, in
    the order agent x, agent y, block x, block y), angle ``U(-pi, pi)``. The
    block's position is set before its angle, and the angle turns the T about
    its centre of gravity (as in the benchmark, so the body origin moves);
    one physics substep then separates an agent that starts inside the block.
    The draws are gym-pusht 0.1.8's, in its order, so a seed gives the same
    start in both envs (and, replayed with the same actions, the same
    trajectory to the last bit: ``benchmarks/pusht.py``).
    ``reset(options={"state": [ax, ay, bx, by, angle]})`` starts from that
    pixel state instead, with the same procedure (gym-pusht's
    ``reset_to_state``).

    ## Episode End

    * terminated, ``end_reason="goal"``, ``success=True``: coverage >= 0.95;
    * truncated, ``end_reason="time_limit"``: ``max_steps`` (300) steps went by.

    ``info`` on every reset and step: ``success``, ``end_reason`` (None while
    running), ``coverage`` and ``max_coverage`` (the largest coverage of the
    episode so far: the benchmark's score is its mean over episodes),
    ``agent_pos`` (float64 (2,)), ``block_pose`` (float64 (3,): x, y, angle
    unwrapped), ``turn`` (the block's net rotation since the start, radians,
    positive clockwise on screen) and ``mode`` in ``MODES``: "cw" once the
    net rotation exceeds +30 degrees, "ccw" below -30 degrees, else "none".

    ## Arguments

    ``gym.make("course_il/PushT-v0", render_mode=None, obs_type="state",
    max_steps=300)``. ``render_mode="rgb_array"`` makes ``render()`` return
    a (512, 512, 3) uint8 top view (numpy only: walls, goal, block, agent
    and the last commanded target); without a render mode ``render()`` warns
    once and returns None. ``max_steps`` is the horizon; ``gym.make``'s time
    limit stays at the registered 300, so to lengthen an episode pass both:
    ``gym.make(id, max_steps=N, max_episode_steps=N)``.

    ## Version History

    * v0: initial version (gym-pusht's geometry, dynamics and reset
      distribution; normalised observations and actions).
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 10}
    MODES = MODES
    END_REASONS = END_REASONS
    RESET_OPTIONS = ("state",)
    OBS_TYPES = ("state", "keypoints")

    def __init__(self, render_mode: str | None = None, obs_type: str = "state", max_steps: int = MAX_STEPS) -> None:
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode must be None or one of {self.metadata['render_modes']}, got {render_mode!r}")
        if obs_type not in self.OBS_TYPES:
            raise ValueError(f"obs_type must be one of {self.OBS_TYPES}, got {obs_type!r}")
        self.render_mode = render_mode
        self.obs_type = obs_type
        self.max_steps = check_max_steps("PushTEnv", max_steps)
        self.action_space = spaces.Box(-1.0, 1.0, shape=(2,), dtype=np.float32)
        dim = 5 if obs_type == "state" else 18
        self.observation_space = spaces.Box(-1.0, 1.0, shape=(dim,), dtype=np.float32)
        self.goal_pose = np.array(GOAL_POSE)
        self._started = False
        self._over = False
        self._background: np.ndarray | None = None
        self._target: tuple[float, float] | None = None
        self._space: pymunk.Space | None = None

    # ------------------------------------------------------------------ physics

    def _build_space(self) -> None:
        # a fresh space each episode, as the benchmark does: no contact cache or solver bias carries over
        space = pymunk.Space()
        space.gravity = (0.0, 0.0)
        space.damping = 0.0  # velocities are zeroed every substep: quasi-static pushing
        lo, hi = WALL_LO, WALL_HI
        walls = [pymunk.Segment(space.static_body, a, b, WALL_RADIUS)
                 for a, b in (((lo, hi), (lo, lo)), ((lo, lo), (hi, lo)), ((hi, lo), (hi, hi)), ((lo, hi), (hi, hi)))]
        space.add(*walls)

        agent = pymunk.Body(body_type=pymunk.Body.KINEMATIC)
        agent.position = (256.0, 400.0)
        space.add(agent, pymunk.Circle(agent, AGENT_RADIUS))

        bar = _box_corners(BAR)
        moment = 2.0 * pymunk.moment_for_poly(BLOCK_MASS, bar)  # the benchmark's value (3000)
        block = pymunk.Body(BLOCK_MASS, moment)
        shapes = [pymunk.Poly(block, _box_corners(box)) for box in (BAR, STEM)]
        block.center_of_gravity = BLOCK_COG
        block.position = (256.0, 300.0)
        space.add(block, *shapes)
        self._space, self._agent, self._block = space, agent, block

    def _set_state(self, state: np.ndarray) -> None:
        self._agent.position = (float(state[0]), float(state[1]))
        self._agent.velocity = (0.0, 0.0)
        # position first, then angle (turning about the centre of gravity): the benchmark's order
        self._block.position = (float(state[2]), float(state[3]))
        self._block.angle = float(state[4])
        self._space.step(DT)

    # --------------------------------------------------------------- conversions

    @staticmethod
    def state_to_obs(state: np.ndarray, obs_type: str = "state") -> np.ndarray:
        """Pixel states (..., 5) = (agent x, agent y, block x, block y, angle) -> observations float32."""
        state = np.asarray(state, dtype=np.float64)
        if state.shape[-1:] != (5,):
            raise ValueError(f"PushT states have shape (5,) or (B, 5), got {state.shape}")
        if obs_type == "state":
            angle = np.mod(state[..., 4:5], 2 * np.pi) / np.pi - 1.0
            obs = np.concatenate([state[..., :4] / 256.0 - 1.0, angle], axis=-1)
        elif obs_type == "keypoints":
            kp = keypoints(state[..., 2:5]).reshape(state.shape[:-1] + (16,))
            obs = np.concatenate([state[..., :2], kp], axis=-1) / 256.0 - 1.0
        else:
            raise ValueError(f"obs_type must be one of {PushTEnv.OBS_TYPES}, got {obs_type!r}")
        return np.clip(obs, -1.0, 1.0).astype(np.float32)

    @staticmethod
    def obs_to_state(obs: np.ndarray) -> np.ndarray:
        """Observations (..., 5) or (..., 18) -> pixel states (..., 5) float64, angle in [0, 2 pi)."""
        obs = np.asarray(obs, dtype=np.float64)
        if obs.shape[-1:] == (5,):
            pos = (obs[..., :4] + 1.0) * 256.0
            angle = (obs[..., 4:5] + 1.0) * np.pi
            return np.concatenate([pos, angle], axis=-1)
        if obs.shape[-1:] == (18,):
            pts = (obs + 1.0) * 256.0
            kp0, kp1 = pts[..., 2:4], pts[..., 4:6]  # the bar's outer corners (-60, 0) and (60, 0)
            origin = 0.5 * (kp0 + kp1)
            d = kp1 - kp0
            angle = np.mod(np.arctan2(d[..., 1], d[..., 0]), 2 * np.pi)[..., None]
            return np.concatenate([pts[..., :2], origin, angle], axis=-1)
        raise ValueError(f"PushT observations have shape (5,) (state) or (18,) (keypoints), or (B, ...), got {obs.shape}")

    @staticmethod
    def target_to_action(target: np.ndarray) -> np.ndarray:
        """Pixel target positions (..., 2) -> actions (..., 2) float32 (clipped to [-1, 1])."""
        return np.clip(np.asarray(target, dtype=np.float64) / 256.0 - 1.0, -1.0, 1.0).astype(np.float32)

    # ------------------------------------------------------------------- gym API

    def reset(self, *, seed: int | None = None, options: dict | None = None) -> tuple[np.ndarray, dict]:
        """Start an episode; returns ``(obs float32 (5,) or (18,), info)``.

        ``seed`` reseeds ``self.np_random``, the only source of the start
        state (see the class docstring). ``options``: None, or
        ``{"state": [agent x, agent y, block x, block y, angle]}`` (pixels,
        radians; agent and block inside the walls) to start there; any other
        key raises ValueError.
        """
        super().reset(seed=seed)
        options = check_reset_options(self, options)
        rng = self.np_random
        state = np.array([rng.integers(50, 450), rng.integers(50, 450), rng.integers(100, 400),
                          rng.integers(100, 400), rng.uniform(-np.pi, np.pi)], dtype=np.float64)
        if options.get("state") is not None:
            state = self._check_state(options["state"])
        self._build_space()
        self._set_state(state)
        self._steps = 0
        self._turn = 0.0
        self._mode = "none"
        self._target = None
        self._started = True
        self._over = False
        self._read_state()
        self._coverage = _GOAL_CLIPPER.coverage(self._pose)
        self._max_coverage = self._coverage
        return self._obs(), self._info(False, None)

    @staticmethod
    def _check_state(value: Any) -> np.ndarray:
        try:
            state = np.asarray(value, dtype=np.float64)
        except (TypeError, ValueError):
            state = None
        margin = WALL_LO + WALL_RADIUS
        if state is None or state.shape != (5,) or not np.all(np.isfinite(state)) \
                or not np.all((state[:4] >= margin) & (state[:4] <= WORKSPACE - margin)):
            raise ValueError("PushTEnv.reset: options['state'] must be 5 finite numbers [agent x, agent y, block x, "
                             f"block y, angle] with positions inside the walls ({margin}..{WORKSPACE - margin}), got {value!r}")
        return state

    def step(self, action: np.ndarray) -> tuple[np.ndarray, float, bool, bool, dict]:
        """Move the agent towards the target ``action`` (2,) for 0.1 s; returns Gymnasium's 5-tuple.

        Out-of-range components are clipped to [-1, 1]; NaN, inf or a shape
        other than (2,) raise ValueError; a step before ``reset`` or after the
        episode ended raises RuntimeError.
        """
        if not self._started:
            raise RuntimeError("PushTEnv.step() called before reset(); call env.reset(seed=...) first")
        if self._over:
            raise RuntimeError("PushTEnv.step() called after the episode ended; call env.reset() first")
        a = np.asarray(action, dtype=np.float64)
        if a.shape != (2,):
            raise ValueError(f"PushT action must have shape (2,) (target x, y in [-1, 1]), got shape {a.shape}: {action!r}")
        ax, ay = float(a[0]), float(a[1])
        if not (math.isfinite(ax) and math.isfinite(ay)):
            raise ValueError(f"PushT action must be finite, got {action!r}")
        ax = -1.0 if ax < -1.0 else (1.0 if ax > 1.0 else ax)
        ay = -1.0 if ay < -1.0 else (1.0 if ay > 1.0 else ay)
        tx, ty = (ax + 1.0) * 256.0, (ay + 1.0) * 256.0
        self._target = (tx, ty)

        agent, space = self._agent, self._space
        for _ in range(SUBSTEPS):
            px, py = agent.position
            vx, vy = agent.velocity
            agent.velocity = (vx + (K_P * (tx - px) - K_V * vx) * DT, vy + (K_P * (ty - py) - K_V * vy) * DT)
            space.step(DT)

        old_angle = self._pose[2]
        self._read_state()
        self._steps += 1
        self._turn += self._pose[2] - old_angle
        if self._turn > TURN_MODE:
            self._mode = "cw"
        elif self._turn < -TURN_MODE:
            self._mode = "ccw"
        cov = self._coverage = _GOAL_CLIPPER.coverage(self._pose)
        if cov > self._max_coverage:
            self._max_coverage = cov
        reward = min(cov / SUCCESS_COVERAGE, 1.0)
        terminated = success = cov >= SUCCESS_COVERAGE
        truncated = not terminated and self._steps >= self.max_steps
        end_reason = "goal" if terminated else ("time_limit" if truncated else None)
        self._over = terminated or truncated
        return self._obs(), float(reward), terminated, truncated, self._info(success, end_reason)

    def _read_state(self) -> None:
        ax, ay = self._agent.position
        bx, by = self._block.position
        self._agent_xy = (ax, ay)
        self._pose = (bx, by, self._block.angle)

    @property
    def state(self) -> np.ndarray:
        """The pixel state (5,) float64: agent x, y, block x, y, angle (unwrapped)."""
        return np.array([*self._agent_xy, *self._pose])

    def _obs(self) -> np.ndarray:
        ax, ay = self._agent_xy
        bx, by, angle = self._pose
        if self.obs_type == "state":
            obs = np.array([ax, ay, bx, by, (angle % (2 * math.pi)) * (256.0 / math.pi)], dtype=np.float32)
        else:
            kp = keypoints(self._pose)
            obs = np.empty(18, dtype=np.float32)
            obs[0], obs[1] = ax, ay
            obs[2:] = kp.ravel()
        obs *= 1.0 / 256.0
        obs -= 1.0
        # the PD target may overshoot the edge a little and the solver lets the block sink into a wall a hair
        return np.clip(obs, -1.0, 1.0, out=obs)

    def _info(self, success: bool, end_reason: str | None) -> dict:
        return {
            "success": success,
            "end_reason": end_reason,
            "coverage": self._coverage,
            "max_coverage": self._max_coverage,
            "agent_pos": np.array(self._agent_xy),
            "block_pose": np.array(self._pose),
            "turn": self._turn,
            "mode": self._mode,
        }

    # ----------------------------------------------------------------- drawing

    def draw(self, ax: Any, *, agent: bool = False) -> Any:
        """Draw the workspace on a matplotlib axis in pixels, ``y`` down as in ``render``; returns ``ax``.

        Walls (grey), the goal T (green); ``agent=True`` also draws the block
        and the agent where they are. Trajectories of ``info["agent_pos"]``
        plotted on top land where the agent was.
        """
        from matplotlib.patches import Circle, Polygon, Rectangle

        def rgb(name: str) -> tuple[float, ...]:
            return tuple(v / 255 for v in _RGB[name])

        lo, hi = WALL_LO + WALL_RADIUS, WALL_HI - WALL_RADIUS
        for xy, w, h in (((0, 0), WORKSPACE, lo), ((0, hi), WORKSPACE, WORKSPACE - hi),
                         ((0, 0), lo, WORKSPACE), ((hi, 0), WORKSPACE - hi, WORKSPACE)):
            ax.add_patch(Rectangle(xy, w, h, color=rgb("wall"), linewidth=0))
        for box in t_boxes(GOAL_POSE):
            ax.add_patch(Polygon(box, closed=True, color=rgb("goal"), linewidth=0))
        if agent and self._started:
            for box in t_boxes(self._pose):
                ax.add_patch(Polygon(box, closed=True, color=rgb("block"), linewidth=0, alpha=0.8))
            ax.add_patch(Circle(self._agent_xy, AGENT_RADIUS, color=rgb("agent")))
        ax.set_xlim(0, WORKSPACE)
        ax.set_ylim(WORKSPACE, 0)  # y down, as the image
        ax.set_aspect("equal")
        ax.set_xlabel("x (px)")
        ax.set_ylabel("y (px, down)")
        return ax

    def render(self) -> np.ndarray | None:
        """(512, 512, 3) uint8 top view drawn with numpy (row = y, as the benchmark's images).

        Walls grey, goal T green, block grey-blue, agent blue, the last target a
        red cross. Without a render mode: warns once and returns None
        (Gymnasium's convention). Before the first ``reset``: raises ``ResetNeeded``.
        """
        if self.render_mode is None:
            warn_no_render_mode(self)
            return None
        if not self._started:
            raise ResetNeeded("PushTEnv.render() called before reset(): call env.reset(seed=...) first")
        if self._background is None:
            self._background = self._draw_background()
        img = self._background.copy()
        for box in t_boxes(self._pose):
            _fill_convex(img, box, _RGB["block"])
        _fill_disk(img, self._agent_xy, AGENT_RADIUS, _RGB["agent"])
        if self._target is not None:
            tx, ty = int(round(self._target[0])), int(round(self._target[1]))
            for d in range(-6, 7):
                for r, c in ((ty + d, tx), (ty, tx + d)):
                    if 0 <= r < img.shape[0] and 0 <= c < img.shape[1]:
                        img[r, c] = _RGB["target"]
        return img

    def _draw_background(self) -> np.ndarray:
        n = int(WORKSPACE)
        img = np.empty((n, n, 3), dtype=np.uint8)
        img[:] = _RGB["background"]
        centre = np.arange(n) + 0.5
        lo, hi = WALL_LO + WALL_RADIUS, WALL_HI - WALL_RADIUS
        outside = (centre < lo) | (centre > hi)
        img[outside, :] = _RGB["wall"]
        img[:, outside] = _RGB["wall"]
        for box in t_boxes(GOAL_POSE):
            _fill_convex(img, box, _RGB["goal"])
        return img


def _fill_convex(img: np.ndarray, poly: list[tuple[float, float]], rgb: tuple[int, int, int]) -> None:
    """Paint the pixels whose centres lie inside the convex polygon ``poly`` (x = column, y = row)."""
    xs = [p[0] for p in poly]
    ys = [p[1] for p in poly]
    c0, c1 = max(int(min(xs)), 0), min(int(max(xs)) + 1, img.shape[1])
    r0, r1 = max(int(min(ys)), 0), min(int(max(ys)) + 1, img.shape[0])
    if c0 >= c1 or r0 >= r1:
        return
    X, Y = np.meshgrid(np.arange(c0, c1) + 0.5, np.arange(r0, r1) + 0.5)
    inside = np.ones(X.shape, dtype=bool)
    for nx, ny, c in _half_planes(poly):
        inside &= nx * X + ny * Y <= c
    img[r0:r1, c0:c1][inside] = rgb


def _fill_disk(img: np.ndarray, centre: tuple[float, float], radius: float, rgb: tuple[int, int, int]) -> None:
    x, y = centre
    c0, c1 = max(int(x - radius), 0), min(int(x + radius) + 2, img.shape[1])
    r0, r1 = max(int(y - radius), 0), min(int(y + radius) + 2, img.shape[0])
    if c0 >= c1 or r0 >= r1:
        return
    X, Y = np.meshgrid(np.arange(c0, c1) + 0.5, np.arange(r0, r1) + 0.5)
    img[r0:r1, c0:c1][(X - x) ** 2 + (Y - y) ** 2 <= radius**2] = rgb
