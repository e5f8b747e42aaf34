"""Scripted drivers for Highway: patient, overtake left, overtake right.

Every style is one feedback controller with a different plan, so each one
recovers from any state a learner reaches and ``label`` is a pure function of
the observation (no per-episode state; ``act == label``).

**The approach is shared.** In the roadworks (one lane, until
``ROADWORKS_END``) every style drives the same way: hold the lane and the start
speed (braking only in an emergency, time to collision under ``EMERGENCY_TTC``,
which their own episodes never meet). So every style reaches the end of the
roadworks in the same state (for a given seed, bit for bit): on the lane centre,
7-9 m behind a car 7-9 m/s slower. There they part:

* ``patient``: keep the lane and brake at once, then follow the lead car at a
  short time gap (``MIN_GAP + TIME_GAP * v``).
* ``overtake_left`` / ``overtake_right``: steer into the left / right lane *and*
  accelerate to ``V_FAST``; once the lead car is ``RETURN_GAP`` behind the ego's
  rear, return to the middle lane and keep ``V_FAST``.

The choice is late on purpose: braking at once stops under a metre short of
the lead car, and the overtakers clear its corner with little room. The average
of the three (steering ~0, some throttle) drives into the lead car, and a
policy that hesitates a few steps before it commits to one of them is too late
for any (``tests/kit/test_highway.py`` measures both).

Control, in detail:

* **lateral**: pick a target lane (the plan), ask for a lateral speed
  proportional to the distance from its centre (``K_LAT``, capped at
  ``V_LAT_MAX``), turn that into a desired heading, and steer the heading
  towards it (``K_PSI``) through the exact inverse of the env's kinematic
  bicycle (``steer_to``). The crosswind is corrected by feedback (steady
  offset ``wind / K_LAT``, under 0.3 m).
* **longitudinal**: past the roadworks track a desired speed (``K_V``); the
  patient driver also follows the lead car whenever it is in the way
  (adaptive cruise control, ``K_GAP``, ``K_DV``).
* Nobody moves into or across the lead car's lane unless there is room: a
  bumper gap behind the lead of ``SIDE_GAP`` plus ``MERGE_TIME`` seconds of the
  closing speed, or the lead ``RETURN_GAP`` behind the ego's rear. Until then it
  holds its lane, and the patient driver slows to ``DROP_BEHIND`` below the
  lead's speed to fall in behind it (a state only a learner leads it to).

Hence the multimodal, correlated joint action at the decision states, for
several steps: (0, brake), (+steer, +accelerate), (-steer, +accelerate).

Mixes: ``"one"`` (patient only), ``"two"`` (patient and overtake left, half
each: two modes), ``"many"`` (all three styles, a third each).
"""

from __future__ import annotations

import numpy as np

from course_il.envs.highway import (
    CAR_LENGTH,
    CAR_WIDTH,
    DV_SCALE,
    DX_SCALE,
    LANE_CENTERS,
    LANE_WIDTH,
    LEAD_Y,
    MAX_ACCEL,
    MAX_BRAKE,
    MAX_STEER,
    N_LANES,
    OBS_DIM,
    PSI_SCALE,
    ROAD_HALF_WIDTH,
    ROADWORKS_SPEED,
    RW_SCALE,
    START_LANE,
    V_HALF,
    WHEELBASE,
    HighwayEnv,
)

STYLES = ("patient", "overtake_left", "overtake_right")
MIXES = {
    "one": {"patient": 1.0},
    "two": {"patient": 0.5, "overtake_left": 0.5},
    "many": {"patient": 1 / 3, "overtake_left": 1 / 3, "overtake_right": 1 / 3},
}

# on the approach (in the roadworks), everybody brakes only in an emergency: time to collision under this
EMERGENCY_TTC = 0.8  # s
# lateral control
K_LAT = 2.0  # 1/s: desired lateral speed per metre from the target lane centre
V_LAT_MAX = 4.0  # m/s
PSI_MAX = 0.3  # rad: cap of the desired heading (matters only at low speed)
K_PSI = 6.0  # 1/s: yaw rate per rad of heading error
# longitudinal control
V_CRUISE = ROADWORKS_SPEED  # 25 m/s: everybody's speed on the approach, and the patient driver's free speed
V_FAST = 32.0  # m/s: the overtakers' speed
K_V = 0.6  # 1/s: acceleration per m/s of speed error
TIME_GAP = 0.3  # s: the patient driver's following time gap ...
MIN_GAP = 3.0  # m: ... plus this bumper gap
K_GAP = 0.3  # 1/s^2 per m of gap error
K_DV = 1.0  # 1/s per m/s of relative speed
DROP_BEHIND = 4.0  # m/s below the lead's speed while waiting to merge behind it
# lane-change plan
RETURN_GAP = 10.0  # m between the ego's rear and the lead's front before an overtaker returns
SIDE_GAP = 5.0  # m: bumper gap behind the lead needed to move into its lane ...
MERGE_TIME = 1.0  # s: ... plus this many seconds of the closing speed
LAT_OVERLAP = CAR_WIDTH + 0.4  # m: lateral distance under which the lead is "in the way"

_LANE_Y = np.array(LANE_CENTERS)  # (N_LANES,)
_LEAD_LANE = START_LANE
_L_R = 0.5 * WHEELBASE


def decoded(obs: np.ndarray) -> dict[str, np.ndarray]:
    """World quantities of observations (..., 6): y, psi, v, dx (centre to centre), dv (lead - ego),
    gap (bumper to bumper), to_open (m to the end of the roadworks; <= 0 past it)."""
    o = np.asarray(obs, dtype=np.float64)
    dx = o[..., 3] * DX_SCALE
    return {"y": o[..., 0] * ROAD_HALF_WIDTH, "psi": o[..., 1] * PSI_SCALE, "v": (o[..., 2] + 1.0) * V_HALF,
            "dx": dx, "dv": o[..., 4] * DV_SCALE, "gap": dx - CAR_LENGTH, "to_open": o[..., 5] * RW_SCALE}


def at_decision(obs: np.ndarray) -> np.ndarray:
    """Whether observations (..., 6) are past the moment of choice: the end of the roadworks.

    Before it (False) every style gives the same action; on the first such step of an
    expert's episode all styles are in the same state.
    """
    return decoded(obs)["to_open"] <= 0.0


def _steer_to(y: np.ndarray, psi: np.ndarray, v_eff: np.ndarray, y_target: np.ndarray | float) -> np.ndarray:
    """Lateral control: distance to ``y_target`` -> lateral speed -> heading -> yaw rate -> steering action."""
    u_des = np.clip(-K_LAT * (y - y_target), -V_LAT_MAX, V_LAT_MAX)
    psi_des = np.arcsin(np.clip(u_des / v_eff, -np.sin(PSI_MAX), np.sin(PSI_MAX)))
    yaw_rate = K_PSI * (psi_des - psi)
    # invert the bicycle: yaw_rate = v sin(beta) / l_r, tan(beta) = (l_r / L) tan(delta)
    sin_beta = np.clip(yaw_rate * _L_R / v_eff, -0.5, 0.5)
    delta = np.arctan(np.tan(np.arcsin(sin_beta)) * WHEELBASE / _L_R)
    return np.clip(delta / MAX_STEER, -1.0, 1.0)


def steer_to(obs: np.ndarray, y_target: float) -> np.ndarray:
    """The experts' lateral controller aimed at any lateral position ``y_target`` (m): obs (..., 6) -> steering (...).

    E.g. ``steer_to(obs, 1.75)`` holds the car on the lane line between the middle and the left lane.
    """
    q = decoded(obs)
    return _steer_to(q["y"], q["psi"], np.maximum(q["v"], 1.0), y_target).astype(np.float32)


class HighwayExpert:
    """A scripted Highway driver of one style (see the module docstring).

    ``HighwayExpert(env, "overtake_left")`` (the env or a wrapper of it);
    ``act(obs)`` and ``label(obs)`` return (steering, acceleration) in [-1, 1],
    float32.
    """

    STYLES = STYLES
    MIXES = MIXES

    def __init__(self, env: HighwayEnv, style: str) -> None:
        env = getattr(env, "unwrapped", env)
        if not isinstance(env, HighwayEnv):
            raise TypeError(f"HighwayExpert needs a HighwayEnv (or a wrapper of one), got {type(env).__name__}")
        if style not in STYLES:
            raise ValueError(f"HighwayExpert has no style {style!r}; styles: {', '.join(STYLES)}")
        self.env = env
        self.style = style

    def reset(self, seed: int | None = None) -> None:
        """Nothing to draw: every style is deterministic."""

    def act(self, obs: np.ndarray) -> np.ndarray:
        """The action (2,) of this driver at ``obs`` (5,) in its own rollout (= ``label``)."""
        return self.label(obs)

    def label(self, obs: np.ndarray) -> np.ndarray:
        """Oracle action(s): obs (5,) -> (2,), or (B, 5) -> (B, 2); float32 in [-1, 1]."""
        o = np.asarray(obs, dtype=np.float64)
        if o.ndim not in (1, 2) or o.shape[-1] != OBS_DIM:
            raise ValueError(f"HighwayExpert.label: obs must have shape ({OBS_DIM},) or (B, {OBS_DIM}), got {o.shape}")
        if not np.isfinite(o).all():
            raise ValueError("HighwayExpert.label: obs contains NaN or inf")
        if o.ndim == 1:
            return self._control(o[None])[0]
        return self._control(o)

    def _control(self, o: np.ndarray) -> np.ndarray:
        """The controller (the only one: ``act`` and ``label`` use it): o (B, 5) -> (B, 2) float32."""
        q = decoded(o)
        y, psi, v, dx, dv, gap = q["y"], q["psi"], q["v"], q["dx"], q["dv"], q["gap"]
        # before the end of the roadworks: everybody keeps the (only) lane and cruises
        v_lead = v + dv
        v_eff = np.maximum(v, 1.0)  # the bicycle cannot turn when standing; avoid /0
        ego_lane = np.clip(np.rint(y / LANE_WIDTH).astype(np.int64) + START_LANE, 0, N_LANES - 1)
        decided = at_decision(o)
        passed = dx < -(CAR_LENGTH + RETURN_GAP)  # the lead is RETURN_GAP behind the ego's rear
        lead_ahead = dx > 0.0

        # --- plan: target lane --------------------------------------------------------
        if self.style == "patient":
            target = np.full(y.shape, _LEAD_LANE)
        else:
            side = 1 if self.style == "overtake_left" else -1
            target = np.where(decided & ~passed, np.clip(_LEAD_LANE + side, 0, N_LANES - 1), _LEAD_LANE)
        # the lead's lane is free to enter behind the lead (gap grows with the closing
        # speed) or well ahead of it; otherwise moving into or across it waits
        free = (gap > SIDE_GAP + MERGE_TIME * np.maximum(-dv, 0.0)) | passed
        into_lead_lane = (ego_lane != _LEAD_LANE) & ((target - _LEAD_LANE) * (ego_lane - _LEAD_LANE) <= 0)
        blocked = ~free & into_lead_lane & (target != ego_lane)
        target = np.where(blocked, ego_lane, target)

        steer = _steer_to(y, psi, v_eff, _LANE_Y[target])

        # --- longitudinal -------------------------------------------------------------
        in_the_way = lead_ahead & (np.abs(y - LEAD_Y) < LAT_OVERLAP)
        a_follow = K_GAP * (gap - (MIN_GAP + TIME_GAP * v)) + K_DV * dv
        closing = np.maximum(-dv, 1e-6)
        emergency = in_the_way & (np.maximum(gap, 0.0) / closing < EMERGENCY_TTC)
        if self.style == "patient":
            v_des = np.where(blocked, np.minimum(V_CRUISE, v_lead - DROP_BEHIND), V_CRUISE)
            a = np.where(decided, K_V * (v_des - v), 0.0)  # in the roadworks everybody holds its speed
            # past the roadworks: follow the lead car whenever it is in the way (adaptive cruise control)
            a = np.where((decided & in_the_way) | emergency, np.minimum(a, a_follow), a)
        else:
            a = np.where(decided, K_V * (V_FAST - v), 0.0)
            # in the roadworks (where nobody can pass) the overtakers too brake in an emergency
            a = np.where(~decided & emergency, np.minimum(a, a_follow), a)
        accel = np.clip(np.where(a > 0.0, a / MAX_ACCEL, a / MAX_BRAKE), -1.0, 1.0)
        return np.stack([steer, accel], axis=1).astype(np.float32)
