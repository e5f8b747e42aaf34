"""The scripted expert of PushT: greedy quasi-static pushes, turning the T one way or the other.

The block of PushT moves only while it is pushed (no damping term: velocities
are zeroed every substep) and every contact is frictionless, so a push is
fully described by where the disk touches the T and the face's normal ``n``:
the block takes an impulse along ``d = -n`` at the contact point. Per unit
of travel of the contact point along ``d``, the block's centre of gravity
moves by ``d / (1 + L^2 / I)`` and it turns by ``(L / I) / (1 + L^2 / I)``,
where ``L = r x d`` is the lever of the contact about the centre of gravity
and ``I`` the moment of inertia (mass 1).

The expert scores a fixed set of candidate contacts on the T's outline by how
much a push there decreases the pose error ``|e_p|^2 + w^2 e_theta^2``
(``e_p`` the centre of gravity's offset from the goal's, ``e_theta`` the angle
still to turn, ``w`` = 60 px per radian, which weighs both as coverage does:
a 1 px shift and a 1/60 rad turn each cost about 2 % of coverage), and
pushes at the best one by the travel that minimises the error along that
push, scaled by 0.8 so that model errors do not overshoot.

It is written to be imitated: its command is a function of the state with
few, well-separated discontinuities, because a network fitted to it blurs
every jump (the average of "push here" and "go there" holds the disk still).

* The choice of contact depends on the block's pose alone, except that the
  contacts next to the disk count ``BONUS`` = 2.5 times: the disk keeps
  pushing where it is until a contact elsewhere is clearly better, and once
  it has left, the choice no longer changes while it walks (an earlier
  version weighed every contact by the disk's distance to it, so the choice
  flipped back and forth as the disk walked past other faces).
* The walk is in polar coordinates about the centre of gravity: round the T
  the short way on a circle that clears it, moving in to the entry's radius
  as its bearing comes near; the target moves continuously with the disk,
  except opposite the entry, where the short way round flips.
* The final approach comes in along the face's normal, and the push grows
  continuously from 0 to its full travel over the last ``RAMP`` px; the walk
  hands over to it over ``BLEND`` px across the normal.

Carried round a still T at 130 px, the disk's target moves about 1 px per
0.5 degree and jumps once (the earlier version: 3 to 11 jumps of up to 190 px,
``tests/kit/test_pusht.py``).

Styles differ in the way they turn the T (on screen, where a growing angle is
clockwise):

* ``"short"`` turns the short way round (|e_theta| <= pi);
* ``"cw"`` turns clockwise, unless counter-clockwise is less than 60 degrees;
* ``"ccw"`` the mirror image.

So for a start whose angle is off by more than 60 degrees the ``cw`` and
``ccw`` demonstrators disagree in the very same state (one turns the T up to
300 degrees one way, the other the other way): the multimodal demonstrations
of the lecture. Their average turns it neither way. ``label`` is a
deterministic function of the observation (state or keypoints), batched.

Measured (500 episodes per style from the standard reset distribution,
seeds 10000-10499, horizon 300; success with its 95 % Wilson interval):
``short`` 99.8 % [98.9, 100.0], mean length 156 steps; ``cw`` 98.6 %
[97.1, 99.3], 180 steps; ``ccw`` 97.6 % [95.9, 98.6], 183 steps. The
average of the ``cw`` and ``ccw`` actions succeeds in 28 % of 60 episodes
(those that start within 60 degrees of the goal angle, where both agree).

How imitable (behaviour cloning of ``short`` with the MSE loss, keypoint
observations, a 3 x 256 MLP trained by ``course_il.train.train_loop``,
evaluated on 100 episodes from seed 50000, one training seed; mean maximum
coverage over an episode with its 95 % interval, training on one CPU
thread): 100 demonstrations and 3,000 steps 0.33 +- 0.05; 300 and 6,000
steps 0.42 +- 0.07; 1,000 and 6,000 steps 0.52 +- 0.06 (0.51 +- 0.06 with
DART-style noise of 0.03 on the executed actions, so the states are not
what is missing); 1,000 and 15,000 steps (62-185 s) 0.71 +- 0.06, final
coverage 0.69, success 33 % [25, 43] (``benchmarks/pusht_imitation.py``).
The earlier version (contacts weighed by the disk's distance, a walk that
switched between a straight line and a circle), cloned the same way from 1,000 demonstrations in 15,000 steps: 0.44 +- 0.07, final coverage
0.40, success 11 % [6, 19], training loss 0.0051 against 0.0014. The cloned
policies fail mostly by stalling next to the T (rendered), not by leaving the
demonstrated states.
"""

from __future__ import annotations

import math

import numpy as np

from course_il.envs.pusht import AGENT_RADIUS, BLOCK_COG, BLOCK_MASS, GOAL_POSE, PushTEnv

# candidate contacts on the T outline, in the body frame: (face start, face end, outward normal)
_FACES = (
    ((-55.0, 0.0), (55.0, 0.0), (0.0, -1.0)),  # the bar's outer edge
    ((60.0, 5.0), (60.0, 25.0), (1.0, 0.0)),  # the bar's ends
    ((-60.0, 5.0), (-60.0, 25.0), (-1.0, 0.0)),
    ((34.0, 30.0), (55.0, 30.0), (0.0, 1.0)),  # the bar's underside, beside the stem (the disk clears it by 4)
    ((-55.0, 30.0), (-34.0, 30.0), (0.0, 1.0)),
    ((15.0, 47.0), (15.0, 115.0), (1.0, 0.0)),  # the stem's sides
    ((-15.0, 47.0), (-15.0, 115.0), (-1.0, 0.0)),
    ((-10.0, 120.0), (10.0, 120.0), (0.0, 1.0)),  # the stem's end
)
_SPACING = 6.0  # px between candidate contacts along a face


def _candidates() -> tuple[np.ndarray, np.ndarray]:
    points, normals = [], []
    for (x0, y0), (x1, y1), n in _FACES:
        k = max(int(round(math.hypot(x1 - x0, y1 - y0) / _SPACING)), 1)
        for t in np.linspace(0.0, 1.0, k + 1):
            points.append((x0 + t * (x1 - x0), y0 + t * (y1 - y0)))
            normals.append(n)
    return np.array(points), np.array(normals)


class PushTExpert:
    """Demonstrator and oracle for ``course_il/PushT-v0``.

    Styles: ``"short"``, ``"cw"``, ``"ccw"`` (the way the T is turned; see the
    module docstring). ``act`` and ``label`` are the same deterministic
    function of the observation.

    Args:
        env: the PushT env (or a wrapper of it); its ``obs_type`` is read from
            the observation's length, so either kind works.
        style: one of ``STYLES``.
    """

    STYLES = ("short", "cw", "ccw")
    MIXES = {
        "one": {"short": 1.0},
        "many": {"cw": 0.5, "ccw": 0.5},
    }

    W = 60.0  # px per radian in the pose error
    LONG_WAY_LIMIT = math.pi / 3  # cw / ccw turn the other way only when it is shorter than this
    MAX_PUSH = 20.0  # px of contact travel commanded per step at most
    RELAX = 0.8  # push this fraction of the way to the error's minimum: model errors do not overshoot
    GAP = 4.0  # px between disk and face when coming in
    APPROACH = 45.0  # px out along the normal where the approach corridor starts
    CLEARANCE = 100.0  # radius of the circle (about the centre of gravity) to walk around the T on
    ORBIT_STEP = 0.3  # radians along that circle per command
    RAMP = 10.0  # px over which the push grows as the disk comes in to the face
    BLEND = 20.0  # px across the normal over which the walk hands over to the final approach
    BONUS = 2.5  # the contacts next to the disk count this many times (keep pushing where it is)
    NEAR = 12.0  # px: a contact is next to the disk when the disk's touching position is this close

    def __init__(self, env: PushTEnv, style: str) -> None:
        env = getattr(env, "unwrapped", env)
        if not isinstance(env, PushTEnv):
            raise TypeError(f"PushTExpert needs a PushTEnv (or a wrapper of one), got {type(env).__name__}")
        if style not in self.STYLES:
            raise ValueError(f"PushT has no demonstrator style {style!r}; styles: {', '.join(self.STYLES)}")
        self.env = env
        self.style = style
        self._points, self._normals = _candidates()  # (N, 2) each, body frame
        bar = np.array([(-60.0, 0.0), (60.0, 0.0), (60.0, 30.0), (-60.0, 30.0)])
        self._moment = 2.0 * _poly_moment(BLOCK_MASS, bar)
        self._cog = np.array(BLOCK_COG)
        gx, gy, ga = GOAL_POSE
        self._goal_cog = np.array([gx, gy]) + _rot(np.array(ga)) @ self._cog
        self._goal_angle = ga

    def reset(self, seed: int | None = None) -> None:
        """Nothing to draw: every style is deterministic."""

    def act(self, obs: np.ndarray) -> np.ndarray:
        """The action (2,) float32 of this demonstrator at ``obs`` (5,) or (18,)."""
        return self.label(obs)

    def label(self, obs: np.ndarray) -> np.ndarray:
        """Oracle actions: obs (O,) -> (2,) or (B, O) -> (B, 2), float32 in [-1, 1]; O = 5 or 18."""
        obs = np.asarray(obs)
        if obs.ndim not in (1, 2) or obs.shape[-1] not in (5, 18):
            raise ValueError(f"PushT observations have shape (5,) or (18,), or (B, 5) / (B, 18), got {obs.shape}")
        if not np.all(np.isfinite(obs)):
            raise ValueError("PushTExpert.label got a non-finite observation")
        state = PushTEnv.obs_to_state(obs.reshape(-1, obs.shape[-1]))
        target = self._targets(state)
        return PushTEnv.target_to_action(target).reshape(obs.shape[:-1] + (2,))

    # ------------------------------------------------------------------ planning

    def angle_error(self, angle: np.ndarray) -> np.ndarray:
        """The turn (B,) this style still has to make, radians (positive: clockwise on screen)."""
        e = np.mod(self._goal_angle - angle + math.pi, 2 * math.pi) - math.pi  # short way, in [-pi, pi)
        if self.style == "cw":
            e = np.where(e < -self.LONG_WAY_LIMIT, e + 2 * math.pi, e)
        elif self.style == "ccw":
            e = np.where(e > self.LONG_WAY_LIMIT, e - 2 * math.pi, e)
        return e

    def _targets(self, state: np.ndarray) -> np.ndarray:
        """Pixel states (B, 5) -> pixel targets (B, 2)."""
        B = len(state)
        agent, origin, angle = state[:, 0:2], state[:, 2:4], state[:, 4]
        R = _rot(angle)  # (B, 2, 2)
        cog = origin + R @ self._cog  # (B, 2)
        e_p = self._goal_cog - cog  # (B, 2)
        e_t = self.angle_error(angle)  # (B,)

        # every candidate contact in the world: points p (B, N, 2), outward normals n, push direction d = -n
        p = origin[:, None, :] + np.einsum("bij,nj->bni", R, self._points)
        n = np.einsum("bij,nj->bni", R, self._normals)
        d = -n
        r = p - cog[:, None, :]
        lever = r[..., 0] * d[..., 1] - r[..., 1] * d[..., 0]  # (B, N)
        scale = 1.0 / (1.0 + lever**2 / self._moment)
        dp = d * scale[..., None]  # centre of gravity's motion per unit contact travel (B, N, 2)
        dt = lever / self._moment * scale  # turn per unit contact travel (B, N)
        w2 = self.W**2
        gain = np.einsum("bni,bi->bn", dp, e_p) + w2 * dt * e_t[:, None]  # error decrease rate
        curvature = np.einsum("bni,bni->bn", dp, dp) + w2 * dt**2

        contact = p + AGENT_RADIUS * n  # where the disk's centre is when it touches candidate i
        hover = contact + self.GAP * n
        entry = contact + self.APPROACH * n
        reachable = np.all((entry > 0.0) & (entry < 512.0), axis=-1) & np.all((hover > 2.0) & (hover < 510.0), axis=-1)
        gain = np.where(reachable, gain, -1.0)

        # score: the error decrease a push there achieves (gain^2 / curvature), a function of the block's
        # pose alone, except that the contacts next to the disk count BONUS times: the disk keeps pushing
        # where it is until a contact elsewhere is clearly better, and once it has left, the choice no
        # longer depends on where the disk is (it does not change its mind while it walks)
        travel_all = np.clip(gain / np.maximum(curvature, 1e-9), 0.0, self.MAX_PUSH)
        value = np.maximum(gain, 0.0) * travel_all
        near = np.linalg.norm(contact - agent[:, None, :], axis=-1) < self.NEAR  # (B, N)
        score = np.where(reachable & (gain > 0), value * np.where(near, self.BONUS, 1.0), -1.0)
        rows = np.arange(B)
        i = np.argmax(score, axis=1)  # (B,)
        gi, ci = gain[rows, i], curvature[rows, i]
        travel = self.RELAX * np.clip(gi / np.maximum(ci, 1e-9), 0.0, self.MAX_PUSH)  # towards the error's minimum along this push
        di, ni = d[rows, i], n[rows, i]
        contact_i, hover_i, entry_i = contact[rows, i], hover[rows, i], entry[rows, i]

        # the final approach, continuous in the disk's position: along the face's normal from the
        # corridor's entry to the hover point, the push growing from 0 to `travel` past the touching point
        # over the last RAMP px
        rel = agent - contact_i
        along = np.einsum("bi,bi->b", rel, ni)  # how far out along the normal
        across = np.abs(rel[:, 0] * ni[:, 1] - rel[:, 1] * ni[:, 0])
        ramp = np.clip((self.GAP + self.RAMP + 2.0 - along) / self.RAMP, 0.0, 1.0)[:, None]
        corridor = hover_i + di * (self.GAP + travel)[:, None] * ramp

        # the walk, in polar coordinates about the centre of gravity: round the T the short way on the
        # clearing circle, moving in to the entry's radius as its bearing comes near, and straight to the
        # entry once it is within ORBIT_STEP (continuous in the disk's position, except opposite the entry)
        rel_a, rel_g = agent - cog, entry_i - cog
        phi_a = np.arctan2(rel_a[:, 1], rel_a[:, 0])
        phi_g = np.arctan2(rel_g[:, 1], rel_g[:, 0])
        r_g = np.linalg.norm(rel_g, axis=-1)
        dphi = np.mod(phi_g - phi_a + math.pi, 2 * math.pi) - math.pi
        left = np.abs(dphi) - self.ORBIT_STEP
        phi = phi_a + np.clip(dphi, -self.ORBIT_STEP, self.ORBIT_STEP)
        rho = r_g + (np.maximum(self.CLEARANCE, r_g) - r_g) * np.clip(left / self.ORBIT_STEP, 0.0, 1.0)
        walk = np.where((left <= 0)[:, None], entry_i,
                        cog + rho[:, None] * np.stack([np.cos(phi), np.sin(phi)], axis=-1))

        # from the walk to the corridor: blended over BLEND px across the normal
        inside = (along > -3.0) & (along < self.APPROACH + 10.0)
        blend = np.where(inside, np.clip((across - 8.0) / self.BLEND, 0.0, 1.0), 1.0)[:, None]
        return (1.0 - blend) * corridor + blend * walk


def _rot(angle: np.ndarray) -> np.ndarray:
    """Rotation matrices (..., 2, 2) for angles (...)."""
    c, s = np.cos(angle), np.sin(angle)
    out = np.empty(np.shape(angle) + (2, 2))
    out[..., 0, 0], out[..., 0, 1], out[..., 1, 0], out[..., 1, 1] = c, -s, s, c
    return out


def _poly_moment(mass: float, verts: np.ndarray) -> float:
    """Moment of inertia of a solid polygon about the origin of its vertex frame (pymunk's moment_for_poly)."""
    total_a = total_b = 0.0
    n = len(verts)
    for k in range(n):
        v1, v2 = verts[k], verts[(k + 1) % n]
        a = v2[0] * v1[1] - v2[1] * v1[0]
        total_a += a * (v1 @ v1 + v1 @ v2 + v2 @ v2)
        total_b += a
    return mass * total_a / (6.0 * total_b)
