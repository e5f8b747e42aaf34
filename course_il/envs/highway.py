"""Highway: a three-lane road with a slower car ahead (the lecture's own example).

Some drivers stay behind the slow car, some overtake it on the left, some on the
right. All of them drive alike through a one-lane roadworks that ends a few
metres behind the slow car; there, in the same state, they part: brake and
stay, or steer out *and* accelerate. The average of their actions (no steering, some
throttle) drives into the slow car, and a policy that hesitates is too late for
every one of the three: the picture of why mean-squared-error behavior cloning
fails on multimodal demonstrations.

Calibration (the defaults; ``tests/kit/test_highway.py`` checks the mechanics). MSE
behavior cloning with notebook 01's reference ``fit`` and ``mse_bc_loss``
through ``course_il.train.train_bc`` and the full recipe
(``course_il.recipe.FULL``: 100 demonstration episodes, 3000 Adam steps, batch
256, lr 1e-3, MLP 2 x 64), each policy evaluated on 100 episodes (evaluation
seed ``100_000 + 1000 * training seed``), successes per 100:

| training seeds | one demonstrator (patient) | many (all three styles) |
|---|---|---|
| 0-4 (calibration) | 100 99 99 100 100 (99.6 %) | 62 0 4 34 20 (24 %) |
| 20-24 (fresh) | 99 100 99 100 100 (99.6 %) | 0 0 4 0 6 (2 %) |
| 10-14 (used to choose between the last two designs) | 96 100 100 100 99 (99 %) | 35 2 12 0 14 (12.6 %) |

Pooled over the 15 seeds: one 99.4 %, many 12.9 % (worst seed 62 %). Every
expert style succeeds in every episode (100/100 on the evaluation seeds of
training seeds 0 and 20, and in ``tests/kit/test_highway.py``). The
many-demonstrator policies fail by driving into the lead car, straddling a lane line or stalling; the ones that
get through mostly brake late enough to follow (seed 0: 66 of 100 passed on
the right). What made it sharp, in the order it was found: (1) a shared
approach alone is not enough: with the choice at a gap of 12 m on an open road
MSE escaped 16/11/16/99/62 % (it drifted with the crosswind and committed to
a side 30-40 m early); (2) the chute puts every policy on the lane centre at
the choice, like ObstacleAvoid's channels; (3) the approach holds the start
speed (23-27 m/s) rather than converging to one speed, and stalling fails, or
MSE braked to a standstill in the chute; (4) the end of the roadworks is a
step in ``obs[5]``: as a 200 m ramp MSE got through 18-38 % (seeds 0-4, two
layouts), as a 10 m ramp 4 % on seeds 0-4 but 40 % on seeds 10-14, braking
early and following as "patient"; (5) the choice comes 7-9 m behind the lead,
where braking at once stops under a metre short.

World units are metres and seconds. ``x`` runs along the road (driving
direction), ``y`` across it, positive to the left. Lane 0 is the right lane,
lane 1 the middle lane (where both cars start), lane 2 the left lane.
"""

from __future__ import annotations

import math
from typing import Any

import gymnasium as gym
import numpy as np
import pymunk
from gymnasium import spaces

from course_il.envs import ResetNeeded, check_max_steps, check_reset_options, warn_no_render_mode

# --- road and cars -------------------------------------------------------------
DT = 0.1  # s per step
HORIZON = 400  # steps (40 s); equals max_episode_steps in the registration
N_LANES = 3
LANE_WIDTH = 3.5  # m
LANE_CENTERS = (-LANE_WIDTH, 0.0, LANE_WIDTH)  # lane 0 right, 1 middle, 2 left
START_LANE = 1  # the ego and the lead car start in the middle lane
LEAD_Y = LANE_CENTERS[START_LANE]  # the lead car keeps its lane
ROAD_HALF_WIDTH = 0.5 * N_LANES * LANE_WIDTH  # 5.25 m: road edges at y = +-5.25
CAR_LENGTH = 4.5  # m, both cars
CAR_WIDTH = 2.0  # m, both cars
WHEELBASE = 2.7  # m; the bicycle's axles sit WHEELBASE / 2 ahead of and behind the centre
MAX_STEER = 0.1  # rad of front-wheel angle at steering action +-1
MAX_ACCEL = 5.0  # m/s^2 of throttle at acceleration action +1
MAX_BRAKE = 8.0  # m/s^2 of braking at acceleration action -1 (a car brakes harder than it speeds up)
V_MAX = 40.0  # m/s; speed is kept in [0, V_MAX] (no reversing)

# --- episode end ----------------------------------------------------------------
# "Between lanes": the car's centre is more than BETWEEN_LANES_OFFSET from every
# lane centre (its body then covers a lane line by at least 0.25 m) for
# BETWEEN_LANES_STEPS consecutive steps (1.5 s). A clean lane change crosses that
# band in about 0.5 s; a policy that averages two lanes sits on the line.
BETWEEN_LANES_OFFSET = 1.0  # m
BETWEEN_LANES_STEPS = 15  # steps = 1.5 s
V_MIN = 10.0  # m/s: slower than this is a failure ("stalled"): a highway has a minimum speed
FAILURE_REWARD = -10.0  # reward of a step that ends in collision / off_road / between_lanes

# --- disturbance: a slowly varying crosswind (Ornstein-Uhlenbeck lateral drift) --
# Without feedback a car steered straight drifts several metres in an episode,
# so lane keeping needs closed-loop corrections and small policy errors compound.
WIND_STD = 0.25  # m/s, stationary standard deviation of the lateral drift
WIND_TAU = 5.0  # s, correlation time
WIND_MAX = 0.6  # m/s, the drift is clipped to +-WIND_MAX

# --- roadworks: one lane until ROADWORKS_END, then three; the starting state -----------
# Before x = ROADWORKS_END only the middle lane is open, between concrete barriers
# exactly as wide as the car (a chute, like ObstacleAvoid's channels): they hold
# the ego on the lane centre, aligned with the road (its lateral position and
# heading are reset to 0 each step), whatever it steers. Where they end, the side
# lanes open: the moment of choice, reached on the lane centre by every policy.
ROADWORKS_END = 150.0  # m along the road
ROADWORKS_SPEED = 25.0  # m/s: the middle of the ego's start speeds
EGO_SPEED_RANGE = (23.0, 27.0)  # m/s at the start
RW_SCALE = 0.5  # m: obs[5] = (ROADWORKS_END - x) / RW_SCALE, clipped: in effect +1 in the roadworks, -1 past them
CLOSING_SPEED_RANGE = (7.0, 9.0)  # m/s: the lead is this much slower than the ego's start speed
# the lead's start is set so that an ego holding its start speed reaches the end of
# the roadworks with this bumper gap to it (uniform range):
OPENING_GAP_RANGE = (7.0, 9.0)  # m

# --- observation scaling: obs = clip(quantity / scale, -1, 1) ---------------------
OBS_DIM = 6
PSI_SCALE = 0.5  # rad
DX_SCALE = 100.0  # m
DV_SCALE = 20.0  # m/s
V_HALF = 0.5 * V_MAX  # speed obs = v / V_HALF - 1

MODES = ("patient", "overtake_left", "overtake_right", "none")
END_REASONS = ("collision", "off_road", "between_lanes", "stalled", "completed")

# collision types of the pymunk shapes
_EGO, _CAR = 1, 2
# matplotlib / render colours
_ROAD_RGB = (96, 96, 100)
_GRASS_RGB = (74, 128, 66)
_LINE_RGB = (235, 235, 235)
_EGO_RGB = (40, 110, 220)
_LEAD_RGB = (210, 50, 45)
_BARRIER_RGB = (190, 150, 60)
DRAW_X_RANGE = (-20.0, 1300.0)  # m: default extent of draw(); an overtaker covers ~1250 m


def _clip1(value: float) -> float:
    return -1.0 if value < -1.0 else (1.0 if value > 1.0 else value)


def lead_start(opening_gap: float, ego_speed: float, lead_speed: float) -> float:
    """The lead's start ``x`` (m, centre) for which an ego holding ``ego_speed`` from x = 0 reaches
    ``ROADWORKS_END`` with bumper gap ``opening_gap`` to a lead at ``lead_speed``."""
    t_end = ROADWORKS_END / ego_speed
    return ROADWORKS_END + CAR_LENGTH + opening_gap - lead_speed * t_end


def _lead_start_range() -> tuple[float, float]:
    lo_ratio = 1.0 - CLOSING_SPEED_RANGE[1] / EGO_SPEED_RANGE[0]  # slowest lead relative to the ego
    hi_ratio = 1.0 - CLOSING_SPEED_RANGE[0] / EGO_SPEED_RANGE[1]
    return (lead_start(OPENING_GAP_RANGE[0], 1.0, hi_ratio), lead_start(OPENING_GAP_RANGE[1], 1.0, lo_ratio))


LEAD_START_RANGE = _lead_start_range()  # m: where the lead car's centre starts (about 50-72 m)


def nearest_lane(y: float) -> int:
    """Index (0 right, 1 middle, 2 left) of the lane whose centre is nearest to ``y`` (m)."""
    lane = int(round(y / LANE_WIDTH)) + 1
    return 0 if lane < 0 else (N_LANES - 1 if lane >= N_LANES else lane)


class HighwayEnv(gym.Env):
    """A three-lane highway with a slower car ahead: stay behind it or overtake.

    ## Description

    The ego car starts in the middle lane of a straight three-lane road behind a
    slower lead car that keeps the middle lane at constant speed. For the first
    150 m (``ROADWORKS_END``) the road is under roadworks: only the middle lane
    is open, between barriers exactly as wide as the car, which hold it on the
    lane centre and aligned with the road whatever it steers (a chute, like
    ObstacleAvoid's channels; no collision, they just hold). The ego is a
    kinematic bicycle model (referenced at its centre, axles 1.35 m ahead and
    behind) integrated with explicit Euler steps of ``DT = 0.1`` s; a slowly varying crosswind (an Ornstein-Uhlenbeck
    lateral drift, std 0.25 m/s, correlation time 5 s) pushes it sideways, so
    keeping a lane needs feedback. Both cars are pymunk 7 boxes (4.5 m x 2 m);
    contact is detected by pymunk (``Space.on_collision``). Drivers differ in
    what they do about the lead car: stay behind it ("patient"), or pass it on
    the left or the right; ``info["mode"]`` tells which, for any policy.

    **The moment of choice.** The lead car is 7-9 m/s slower than the ego's
    start speed and placed so that an ego holding its speed leaves the
    roadworks 7-9 m (bumper to bumper) behind it. Every scripted driver
    (``course_il.experts.highway``) holds its lane and speed in the roadworks,
    so all of them reach the end of the roadworks in the same state, on the
    lane centre, and must part there, at once: the patient driver brakes (it
    stops closing under a metre short), the overtakers steer out *and* accelerate (and
    clear the lead's corner with little room). Hesitating costs the episode:
    a driver that averages the three for 0.8-1 s past the roadworks crashes
    whichever style it then follows. The average itself (no steering, some
    throttle) drives into the lead car.

    ## Action Space

    ``Box(-1, 1, (2,), float32)``:

    | index | action | -1 | +1 |
    |---|---|---|---|
    | 0 | steering: front-wheel angle ``steer * MAX_STEER`` (0.1 rad) | full right | full left |
    | 1 | acceleration: ``accel * MAX_ACCEL`` (5 m/s^2) of throttle for ``accel > 0``, ``accel * MAX_BRAKE`` (8 m/s^2) of braking for ``accel < 0`` | full brake | full throttle |

    Values outside [-1, 1] are clipped to it. NaN or infinite values, or an
    action that is not two numbers, raise ``ValueError``. Speed stays in
    [0, 40] m/s (no reversing).

    ## Observation Space

    ``Box(-1, 1, (6,), float32)``, each entry clipped to [-1, 1]:

    | index | observation | scaling |
    |---|---|---|
    | 0 | ego lateral position ``y`` (0 = middle-lane centre, + left) | ``y / 5.25 m`` (+-1 = road edge) |
    | 1 | ego heading relative to the road, + left | ``psi / 0.5 rad`` |
    | 2 | ego speed ``v`` | ``v / 20 m/s - 1`` (-1 = standing, +1 = 40 m/s) |
    | 3 | lead car's position ahead of the ego, centre to centre | ``dx / 100 m`` (negative once passed) |
    | 4 | lead car's speed minus the ego's | ``dv / 20 m/s`` |
    | 5 | the roadworks: +1 in them, -1 past their end | ``(150 m - x) / 0.5 m`` (a step at the end of the roadworks) |

    The lead car is always in the middle lane, so ``-obs[0] * 5.25`` is also
    its lateral position relative to the ego. The crosswind is not observed.

    ## Rewards

    ``v / V_MAX`` per step (progress, in [0, 1]); a step that ends the episode
    in a collision, off the road, between lanes or stalled gives
    ``FAILURE_REWARD = -10`` instead.

    ## Starting State

    Drawn from ``self.np_random``: ego at ``x = 0`` on the lane centre, heading
    0, speed U(23, 27) m/s; lead car in the middle lane, U(7, 9) m/s slower,
    placed (``lead_start``) so that an ego holding its speed reaches the end of
    the roadworks with a bumper gap U(7, 9) m (the lead starts 50-72 m
    ahead, centre to centre); crosswind from its stationary distribution (it
    acts once the roadworks end).

    ## Episode End

    Terminated (``success=False``) when

    - ``"collision"``: the ego's box touches the lead car's box;
    - ``"off_road"``: the ego's centre is beyond a road edge (``|y| > 5.25`` m);
    - ``"between_lanes"``: the ego's centre has been more than 1.0 m from every
      lane centre for 15 consecutive steps (1.5 s), i.e. it straddles a lane
      line (or the road edge line) instead of driving in a lane;
    - ``"stalled"``: the ego's speed dropped below ``V_MIN = 10`` m/s (a highway's
      minimum speed; without it, stopping in the roadworks would be a way out).

    Truncated with ``end_reason="completed"`` and ``success=True`` after
    ``max_steps`` (default ``HORIZON = 400``) steps (40 s) without any of those. A failure on the last
    step counts as the failure.

    ``info`` on every reset and step: ``success`` (bool), ``end_reason``
    (None while running, else one of ``END_REASONS``), ``agent_pos`` (ego
    centre ``(x, y)`` in m, the units of ``draw``), ``lead_pos`` (lead centre),
    ``lane`` (index of the lane nearest to the ego's centre), ``lane_offset``
    (m from that lane's centre), ``ttc`` (time to collision with the lead in s:
    bumper gap / closing speed while the lead is ahead, laterally overlapping
    and slower, else ``inf``), and ``mode``, one of ``MODES``:

    - ``"overtake_left"`` / ``"overtake_right"``: the ego has passed the lead
      car (its centre got ``CAR_LENGTH`` ahead of the lead's, i.e. its rear
      cleared the lead's front) while its centre was left / right of the
      lead's. The first pass decides; the mode then stays.
    - ``"patient"``: not passed, and the ego's centre is in the lead car's lane.
    - ``"none"``: not passed and not in the lead's lane (changing lanes,
      driving beside it, or stranded on a lane line).

    ## Arguments

    ``gym.make("course_il/Highway-v0", render_mode=None, wind_std=0.25, max_steps=400)``:
    ``render_mode`` ``"rgb_array"`` for ``render()`` (without one, ``render()``
    warns once and returns None, Gymnasium's convention); ``wind_std`` the
    crosswind's standard deviation in m/s (0 for a calm day); ``max_steps`` the
    horizon (``gym.make``'s time limit stays at the registered 400, so to
    lengthen an episode pass both ``max_steps=N, max_episode_steps=N``).
    ``reset`` takes no options (``options`` must be None or empty).

    ## Version History

    - v0: initial version (course_il 0.1).
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": int(round(1.0 / DT))}
    MODES = MODES
    END_REASONS = END_REASONS
    RESET_OPTIONS: tuple[str, ...] = ()

    # render(): a top-down view that follows the ego (numpy only)
    RENDER_PX_PER_M = 8.0
    RENDER_SIZE = (128, 640)  # (H, W) pixels: 16 m across, 80 m along the road
    RENDER_BEHIND = 20.0  # m of road shown behind the ego's centre

    def __init__(self, render_mode: str | None = None, wind_std: float = WIND_STD, max_steps: int = HORIZON) -> None:
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"HighwayEnv: render_mode must be None or 'rgb_array', got {render_mode!r}")
        is_number = isinstance(wind_std, (int, float, np.integer, np.floating)) and not isinstance(wind_std, bool)
        if not (is_number and math.isfinite(wind_std) and wind_std >= 0):
            raise ValueError(f"HighwayEnv: wind_std must be a finite number >= 0 (m/s), got {wind_std!r}")
        self.max_steps = check_max_steps("HighwayEnv", max_steps)
        self.render_mode = render_mode
        self.wind_std = float(wind_std)
        self.action_space = spaces.Box(-1.0, 1.0, shape=(2,), dtype=np.float32)
        self.observation_space = spaces.Box(-1.0, 1.0, shape=(OBS_DIM,), dtype=np.float32)

        # One pymunk space for the env's lifetime; reset() only moves the bodies.
        # Both bodies are kinematic (positions are set from the bicycle model),
        # and the ego's shape is a sensor: pymunk reports the contact, no impulse.
        self._space = pymunk.Space()
        self._ego_body = pymunk.Body(body_type=pymunk.Body.KINEMATIC)
        self._lead_body = pymunk.Body(body_type=pymunk.Body.KINEMATIC)
        ego_shape = pymunk.Poly.create_box(self._ego_body, (CAR_LENGTH, CAR_WIDTH))
        lead_shape = pymunk.Poly.create_box(self._lead_body, (CAR_LENGTH, CAR_WIDTH))
        ego_shape.collision_type, lead_shape.collision_type = _EGO, _CAR
        ego_shape.sensor = True
        self._space.add(self._ego_body, ego_shape, self._lead_body, lead_shape)
        self._space.on_collision(_EGO, _CAR, begin=self._on_collision)

        # OU discretisation: w' = a w + b n, n ~ N(0, 1) keeps std wind_std
        self._wind_decay = math.exp(-DT / WIND_TAU)
        self._wind_kick = self.wind_std * math.sqrt(1.0 - self._wind_decay**2)
        self._ended = True  # step() before reset() is an error
        self._started = False  # render() before reset() is an error

    # --- gymnasium API -------------------------------------------------------------

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None) -> tuple[np.ndarray, dict]:
        """Start an episode; returns ``(obs (5,) float32, info)``.

        ``seed`` reseeds ``self.np_random``, which draws the starting state and
        the crosswind. ``options`` must be None or empty (no option is
        accepted; an unknown key raises ValueError).
        """
        super().reset(seed=seed)
        check_reset_options(self, options)
        rng = self.np_random
        u = rng.random(3)
        self._x = 0.0
        self._y = LEAD_Y  # in the roadworks' chute
        self._psi = 0.0
        self._v = EGO_SPEED_RANGE[0] + (EGO_SPEED_RANGE[1] - EGO_SPEED_RANGE[0]) * u[0]
        self._vl = self._v - (CLOSING_SPEED_RANGE[0] + (CLOSING_SPEED_RANGE[1] - CLOSING_SPEED_RANGE[0]) * u[1])
        opening_gap = OPENING_GAP_RANGE[0] + (OPENING_GAP_RANGE[1] - OPENING_GAP_RANGE[0]) * u[2]
        self._xl = lead_start(opening_gap, self._v, self._vl)
        # one draw per episode: the wind's whole noise sequence (keeps step() lean)
        noise = rng.standard_normal(self.max_steps + 1)
        self._wind = min(max(self.wind_std * float(noise[0]), -WIND_MAX), WIND_MAX)
        self._noise = (self._wind_kick * noise[1:]).tolist()
        self._started = True
        self._t = 0
        self._between = 0
        self._collided = False
        self._passed_mode: str | None = None
        self._ended = False
        self._ego_body.position = (self._x, self._y)
        self._ego_body.angle = self._psi
        self._lead_body.position = (self._xl, LEAD_Y)
        return self._obs(), self._info(None, False)

    def step(self, action: np.ndarray) -> tuple[np.ndarray, float, bool, bool, dict]:
        """Advance ``DT`` with ``action`` (2,) = (steering, acceleration); returns Gymnasium's 5-tuple.

        Out-of-range values are clipped to [-1, 1]; NaN, inf or a shape other
        than (2,) raise ValueError; a step before ``reset`` or after the episode
        ended raises RuntimeError. Reward and episode end: see the class docstring.
        """
        if self._ended:
            raise RuntimeError("HighwayEnv.step() called before reset() or after the episode ended: call reset()")
        steer, accel = self._check_action(action)

        # kinematic bicycle, rear-axle reference at the car's centre line
        v, psi = self._v, self._psi
        beta = math.atan(0.5 * math.tan(steer * MAX_STEER))  # slip angle, l_r = WHEELBASE / 2
        self._x += v * math.cos(psi + beta) * DT
        self._y += (v * math.sin(psi + beta) + self._wind) * DT
        psi += v * math.sin(beta) / (0.5 * WHEELBASE) * DT
        if psi > math.pi or psi < -math.pi:
            psi = (psi + math.pi) % (2.0 * math.pi) - math.pi
        if self._x < ROADWORKS_END:  # the barriers hold the car on the lane centre
            self._y, psi = LEAD_Y, 0.0
        self._psi = psi
        v += accel * (MAX_ACCEL if accel > 0.0 else MAX_BRAKE) * DT
        self._v = 0.0 if v < 0.0 else (V_MAX if v > V_MAX else v)
        wind = self._wind * self._wind_decay + self._noise[self._t]
        self._wind = -WIND_MAX if wind < -WIND_MAX else (WIND_MAX if wind > WIND_MAX else wind)
        self._xl += self._vl * DT
        self._t += 1

        # contact detection only: the space moves nothing itself
        self._ego_body.position = (self._x, self._y)
        self._ego_body.angle = psi
        self._lead_body.position = (self._xl, LEAD_Y)
        self._space.step(DT)

        y = self._y
        lane = nearest_lane(y)
        self._between = self._between + 1 if abs(y - LANE_CENTERS[lane]) > BETWEEN_LANES_OFFSET else 0
        if self._passed_mode is None and self._x - self._xl >= CAR_LENGTH:
            self._passed_mode = "overtake_left" if y > LEAD_Y else "overtake_right"

        terminated = truncated = False
        reason = None
        if self._collided:
            reason = "collision"
        elif abs(y) > ROAD_HALF_WIDTH:
            reason = "off_road"
        elif self._between >= BETWEEN_LANES_STEPS:
            reason = "between_lanes"
        elif self._v < V_MIN:
            reason = "stalled"
        if reason is not None:
            terminated = True
            reward = FAILURE_REWARD
        else:
            reward = self._v / V_MAX
            if self._t >= self.max_steps:
                truncated = True
                reason = "completed"
        self._ended = terminated or truncated
        return self._obs(), reward, terminated, truncated, self._info(reason, truncated)

    def _check_action(self, action: Any) -> tuple[float, float]:
        try:
            a = np.asarray(action, dtype=np.float64)
        except (TypeError, ValueError):
            raise ValueError(
                f"HighwayEnv action must be two numbers (steering, acceleration), got {action!r}"
            ) from None
        if a.shape != (2,):
            raise ValueError(
                f"HighwayEnv action must have shape (2,) = (steering, acceleration), got shape {a.shape}: {action!r}"
            )
        steer, accel = float(a[0]), float(a[1])
        if not (math.isfinite(steer) and math.isfinite(accel)):
            raise ValueError(f"HighwayEnv action must be finite, got {action!r}: check the policy for NaN/inf")
        return _clip1(steer), _clip1(accel)

    def _on_collision(self, arbiter: pymunk.Arbiter, space: pymunk.Space, data: Any) -> None:
        self._collided = True

    def _obs(self) -> np.ndarray:
        return np.array(
            (
                _clip1(self._y / ROAD_HALF_WIDTH),
                _clip1(self._psi / PSI_SCALE),
                _clip1(self._v / V_HALF - 1.0),
                _clip1((self._xl - self._x) / DX_SCALE),
                _clip1((self._vl - self._v) / DV_SCALE),
                _clip1((ROADWORKS_END - self._x) / RW_SCALE),
            ),
            dtype=np.float32,
        )

    def _info(self, reason: str | None, success: bool) -> dict:
        y = self._y
        lane = nearest_lane(y)
        if self._passed_mode is not None:
            mode = self._passed_mode
        else:
            mode = "patient" if abs(y - LEAD_Y) < 0.5 * LANE_WIDTH else "none"
        dx = self._xl - self._x
        closing = self._v - self._vl
        if dx > 0.0 and closing > 0.0 and abs(y - LEAD_Y) < CAR_WIDTH:
            ttc = max(dx - CAR_LENGTH, 0.0) / closing
        else:
            ttc = math.inf
        return {
            "success": success,
            "end_reason": reason,
            "agent_pos": np.array((self._x, y)),
            "lead_pos": np.array((self._xl, LEAD_Y)),
            "lane": lane,
            "lane_offset": y - LANE_CENTERS[lane],
            "ttc": ttc,
            "mode": mode,
        }

    # --- pictures ------------------------------------------------------------------

    def draw(self, ax: Any, x_range: tuple[float, float] | None = None) -> Any:
        """Draw the road on a matplotlib axis, in the world units of ``info["agent_pos"]``; returns ``ax``.

        Road, lane lines, the roadworks (hatched: the side lanes are closed
        until ``ROADWORKS_END``, a dashed line marks the end), the zone where
        the lead car starts (``LEAD_START_RANGE`` of its centre; the box covers
        the car's length too) and its path along the middle lane. The same for
        every episode.
        ``x_range`` (m) defaults to ``DRAW_X_RANGE``, enough for a whole
        episode, and sets the axis limits; the road is long and narrow, so the
        aspect is left free ("auto").
        """
        from matplotlib.patches import Rectangle

        x0, x1 = DRAW_X_RANGE if x_range is None else x_range
        if not x1 > x0:
            raise ValueError(f"draw: x_range must be (x_min, x_max) with x_max > x_min, got {x_range!r}")
        grass, road, lead = (tuple(ch / 255 for ch in c) for c in (_GRASS_RGB, _ROAD_RGB, _LEAD_RGB))
        margin = 1.5
        ax.add_patch(Rectangle((x0, -ROAD_HALF_WIDTH - margin), x1 - x0, 2 * (ROAD_HALF_WIDTH + margin),
                               facecolor=grass, alpha=0.35, edgecolor="none", zorder=0))
        ax.add_patch(Rectangle((x0, -ROAD_HALF_WIDTH), x1 - x0, 2 * ROAD_HALF_WIDTH,
                               facecolor=road, alpha=0.35, edgecolor="none", zorder=0))
        for edge in (-ROAD_HALF_WIDTH, ROAD_HALF_WIDTH):
            ax.plot([x0, x1], [edge, edge], color="0.2", lw=1.5, zorder=1)
        for k in range(1, N_LANES):
            y_line = -ROAD_HALF_WIDTH + k * LANE_WIDTH
            ax.plot([x0, x1], [y_line, y_line], color="0.35", lw=1.0, ls=(0, (6, 6)), zorder=1)
        rw0, rw1 = max(x0, -CAR_LENGTH), min(x1, ROADWORKS_END)
        if rw1 > rw0:
            for y_lo in (-ROAD_HALF_WIDTH, LEAD_Y + 0.5 * LANE_WIDTH):
                ax.add_patch(Rectangle((rw0, y_lo), rw1 - rw0, LANE_WIDTH, facecolor="0.75", edgecolor="0.45",
                                       hatch="///", lw=0.0, zorder=1))
        if x0 <= ROADWORKS_END <= x1:
            ax.plot([ROADWORKS_END] * 2, [-ROAD_HALF_WIDTH, ROAD_HALF_WIDTH], color="0.2", lw=1.0, ls="--", zorder=2)
        start_lo = LEAD_START_RANGE[0] - CAR_LENGTH / 2
        start_hi = LEAD_START_RANGE[1] + CAR_LENGTH / 2
        ax.add_patch(Rectangle((start_lo, LEAD_Y - CAR_WIDTH / 2), start_hi - start_lo, CAR_WIDTH,
                               facecolor=lead, alpha=0.45, edgecolor=lead, lw=1.0, zorder=2))
        ax.plot([start_hi, max(x1, start_hi)], [LEAD_Y, LEAD_Y], color=lead, lw=1.0, ls=":", zorder=1)
        ax.text(0.5 * (start_lo + start_hi), LEAD_Y + CAR_WIDTH / 2 + 0.2, "lead car", color=lead,
                ha="center", va="bottom", fontsize=8, zorder=2, clip_on=True)
        ax.set_xlim(x0, x1)
        ax.set_ylim(-ROAD_HALF_WIDTH - margin, ROAD_HALF_WIDTH + margin)
        ax.set_xlabel("x along the road (m)")
        ax.set_ylabel("y across (m), + left")
        return ax

    def render(self) -> np.ndarray | None:
        """A top-down view following the ego: (128, 640, 3) uint8, 8 px per m, road to the right.

        Without a render mode: warns once and returns None (Gymnasium's
        convention). Before the first ``reset``: raises ``ResetNeeded``.
        """
        if self.render_mode is None:
            warn_no_render_mode(self)
            return None
        if not self._started:
            raise ResetNeeded("HighwayEnv.render() called before reset(): call env.reset(seed=...) first")
        h, w = self.RENDER_SIZE
        ppm = self.RENDER_PX_PER_M
        x_left = self._x - self.RENDER_BEHIND
        # world coordinates of the pixel centres: rows go from +y (top) to -y
        xs = x_left + (np.arange(w) + 0.5) / ppm  # (W,)
        ys = 0.5 * h / ppm - (np.arange(h) + 0.5) / ppm  # (H,)
        img = np.empty((h, w, 3), dtype=np.uint8)
        img[:] = _GRASS_RGB
        on_road = np.abs(ys) <= ROAD_HALF_WIDTH
        img[on_road] = _ROAD_RGB
        half_px = 0.6 / ppm  # lines ~1.2 px wide, at least one row
        for k in range(N_LANES + 1):
            y_line = -ROAD_HALF_WIDTH + k * LANE_WIDTH
            rows = np.abs(ys - y_line) <= max(half_px, 0.075)
            if not rows.any():
                rows[np.argmin(np.abs(ys - y_line))] = True
            if k in (0, N_LANES):
                img[rows] = _LINE_RGB
            else:  # 3 m dashes every 12 m, fixed to the road so they scroll
                dash = np.mod(xs, 12.0) < 3.0
                img[np.ix_(rows, dash)] = _LINE_RGB
        # the roadworks: the side lanes are closed (barrier grey) until ROADWORKS_END
        closed = np.abs(ys - LEAD_Y) > 0.5 * LANE_WIDTH
        works = xs < ROADWORKS_END
        if works.any():
            img[np.ix_(closed & on_road, works)] = _BARRIER_RGB
        self._paint_car(img, xs, ys, self._xl, LEAD_Y, 0.0, _LEAD_RGB)
        self._paint_car(img, xs, ys, self._x, self._y, self._psi, _EGO_RGB)
        return img

    @staticmethod
    def _paint_car(img: np.ndarray, xs: np.ndarray, ys: np.ndarray, cx: float, cy: float, psi: float,
                   rgb: tuple[int, int, int]) -> None:
        reach = 0.5 * math.hypot(CAR_LENGTH, CAR_WIDTH)
        cols = np.nonzero(np.abs(xs - cx) <= reach)[0]
        rows = np.nonzero(np.abs(ys - cy) <= reach)[0]
        if cols.size == 0 or rows.size == 0:
            return
        dx = xs[cols][None, :] - cx  # (h, w) offsets in the car's bounding box
        dy = ys[rows][:, None] - cy
        c, s = math.cos(psi), math.sin(psi)
        along = dx * c + dy * s
        across = -dx * s + dy * c
        inside = (np.abs(along) <= CAR_LENGTH / 2) & (np.abs(across) <= CAR_WIDTH / 2)
        block = img[rows[0]:rows[-1] + 1, cols[0]:cols[-1] + 1]
        block[inside] = rgb
        # a dark windscreen shows which way the car points
        block[inside & (along > 0.15 * CAR_LENGTH) & (along < 0.3 * CAR_LENGTH)] = (30, 30, 30)
