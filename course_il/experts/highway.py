"""Scripted drivers for Highway: patient, overtake left, overtake right.

Every style is the same feedback controller with a different plan, so each one
recovers from any state a learner reaches and ``label`` is a pure function of
the observation (no per-episode state; ``act == label``):

* **lateral**: pick a target lane (the plan below), ask for a lateral speed
  proportional to the distance from its centre (``K_LAT``, capped at
  ``V_LAT_MAX``), turn that into a desired heading, and steer the heading
  towards it (``K_PSI``) through the exact inverse of the env's kinematic
  bicycle. The crosswind is corrected by feedback (steady offset
  ``wind / K_LAT``, under 0.4 m).
* **longitudinal**: track a desired speed (``K_V``); the patient driver also
  follows the lead car at a time gap (``TIME_GAP``) whenever it is ahead; the
  overtakers brake only in an emergency (the deceleration needed to avoid the
  lead car would exceed ``EMERGENCY_DECEL``), which never happens in their own
  episodes.

Plans:

* ``patient``: keep (or return to) the lead car's lane, brake to follow it.
* ``overtake_left`` / ``overtake_right``: steer into the left / right lane *and*
  accelerate to ``V_FAST``; once the lead car is ``RETURN_GAP`` behind the
  ego's rear, return to the lead's (the original) lane and keep ``V_FAST``.
* Nobody moves into or across the lead car's lane unless there is room: a
  bumper gap behind the lead of ``SIDE_GAP`` plus ``MERGE_TIME`` seconds of
  the closing speed, or the lead ``RETURN_GAP`` behind the ego's rear.
  Until then it holds its lane, and the patient driver slows to
  ``DROP_BEHIND`` below the lead's speed to fall in behind it.

Hence the multimodal, correlated joint action at the start of an episode:
(0, brake), (+steer, +accelerate), (-steer, +accelerate). Its average steers
to the lane line, half in the lead car's lane.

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
    MAX_STEER,
    N_LANES,
    OBS_DIM,
    PSI_SCALE,
    ROAD_HALF_WIDTH,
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

# lateral control
K_LAT = 1.5  # 1/s: desired lateral speed per metre from the target lane centre
V_LAT_MAX = 3.0  # m/s: lane changes cross the 1.5 m "between lanes" band in ~0.5 s
PSI_MAX = 0.3  # rad: cap of the desired heading (matters only at low speed)
K_PSI = 4.0  # 1/s: yaw rate per rad of heading error (with K_LAT: damping ~0.8)
# longitudinal control
V_CRUISE = 25.0  # m/s: the patient driver's free speed
V_FAST = 31.0  # m/s: the overtakers' speed
K_V = 0.6  # 1/s: acceleration per m/s of speed error
TIME_GAP = 1.5  # s: the patient driver's following time gap
MIN_GAP = 4.0  # m: bumper gap at standstill
K_GAP = 0.2  # 1/s^2 per m of gap error
K_DV = 0.8  # 1/s per m/s of relative speed
DROP_BEHIND = 4.0  # m/s below the lead's speed while waiting to merge behind it
EMERGENCY_DECEL = 4.0  # m/s^2: overtakers brake when avoiding the lead needs more than this
# lane-change plan
RETURN_GAP = 10.0  # m between the ego's rear and the lead's front before an overtaker returns
SIDE_GAP = 5.0  # m: bumper gap behind the lead needed to move into its lane ...
MERGE_TIME = 1.0  # s: ... plus this many seconds of the closing speed
LAT_OVERLAP = CAR_WIDTH + 0.4  # m: lateral distance under which the lead is "in the way"

_LANE_Y = np.array(LANE_CENTERS)  # (N_LANES,)
_LEAD_LANE = START_LANE
_L_R = 0.5 * WHEELBASE


class HighwayExpert:
    """A scripted Highway driver of one style (see the module docstring).

    ``HighwayExpert(env.unwrapped, "overtake_left")``; ``act(obs)`` and
    ``label(obs)`` return (steering, acceleration) in [-1, 1], float32.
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
        # decode the observation into world units, each (B,)
        y = o[:, 0] * ROAD_HALF_WIDTH
        psi = o[:, 1] * PSI_SCALE
        v = (o[:, 2] + 1.0) * V_HALF
        dx = o[:, 3] * DX_SCALE  # lead ahead of the ego, centre to centre
        dv = o[:, 4] * DV_SCALE  # lead speed minus ego speed
        v_lead = v + dv
        v_eff = np.maximum(v, 1.0)  # the bicycle cannot turn when standing; avoid /0
        ego_lane = np.clip(np.rint(y / LANE_WIDTH).astype(np.int64) + START_LANE, 0, N_LANES - 1)

        # --- plan: target lane --------------------------------------------------------
        if self.style == "patient":
            target = np.full(y.shape, _LEAD_LANE)
        else:
            side = 1 if self.style == "overtake_left" else -1
            not_passed = dx > -(CAR_LENGTH + RETURN_GAP)
            target = np.where(not_passed, np.clip(_LEAD_LANE + side, 0, N_LANES - 1), _LEAD_LANE)
        # the lead's lane is free to enter behind the lead (gap grows with the closing
        # speed) or well ahead of it; otherwise moving into or across it waits
        gap = dx - CAR_LENGTH  # bumper to bumper
        free = (gap > SIDE_GAP + MERGE_TIME * np.maximum(-dv, 0.0)) | (dx < -(CAR_LENGTH + RETURN_GAP))
        into_lead_lane = (ego_lane != _LEAD_LANE) & ((target - _LEAD_LANE) * (ego_lane - _LEAD_LANE) <= 0)
        blocked = ~free & into_lead_lane & (target != ego_lane)
        target = np.where(blocked, ego_lane, target)

        # --- lateral: lane centre -> lateral speed -> heading -> yaw rate -> steering ------
        u_des = np.clip(-K_LAT * (y - _LANE_Y[target]), -V_LAT_MAX, V_LAT_MAX)
        psi_des = np.arcsin(np.clip(u_des / v_eff, -np.sin(PSI_MAX), np.sin(PSI_MAX)))
        yaw_rate = K_PSI * (psi_des - psi)
        # invert the bicycle: yaw_rate = v sin(beta) / l_r, tan(beta) = (l_r / L) tan(delta)
        sin_beta = np.clip(yaw_rate * _L_R / v_eff, -0.5, 0.5)
        delta = np.arctan(np.tan(np.arcsin(sin_beta)) * WHEELBASE / _L_R)
        steer = np.clip(delta / MAX_STEER, -1.0, 1.0)

        # --- longitudinal -------------------------------------------------------------
        lead_ahead = dx > 0.0
        if self.style == "patient":
            v_des = np.where(blocked, np.minimum(V_CRUISE, v_lead - DROP_BEHIND), V_CRUISE)
            a = K_V * (v_des - v)
            a_follow = K_GAP * (gap - (MIN_GAP + TIME_GAP * v)) + K_DV * dv
            a = np.where(lead_ahead, np.minimum(a, a_follow), a)
        else:
            a = K_V * (V_FAST - v)
            in_the_way = lead_ahead & (np.abs(y - LEAD_Y) < LAT_OVERLAP) & (dv < 0.0)
            needed = dv**2 / (2.0 * np.maximum(gap - 1.0, 0.5))  # decel that stops closing 1 m short
            a = np.where(in_the_way & (needed > EMERGENCY_DECEL), -1.5 * needed, a)
        accel = np.clip(a / MAX_ACCEL, -1.0, 1.0)
        return np.stack([steer, accel], axis=1).astype(np.float32)

