"""PushT against gym-pusht: throughput side by side, and trajectory parity (issue 13). Not in CI.

gym-pusht 0.1.8 needs pymunk < 7 (plus pygame, opencv and shapely), so it
lives in a second Python environment; ``benchmarks/pusht_gym_worker.py`` runs
there and talks JSON over a pipe. Point ``--python`` (or the environment
variable ``COURSE_IL_PUSHT6_PYTHON``) at that interpreter; the default is
``/tmp/pusht6/bin/python``. ``--make-venv`` creates it with
``python -m venv /tmp/pusht6 && /tmp/pusht6/bin/pip install 'pymunk<7' gym-pusht``.
Without it (or if the install fails) the gym-pusht half says why and is skipped.

Measured, in one run:

* **throughput**: env steps/s with uniformly random actions and state
  observations, through ``gym.make`` (the wrappers every user gets), resets
  included; course_il's PushT-v0 (also unwrapped) and gym-pusht's, alternately,
  best of two rounds each (the machine is shared). Goal: course_il >= 2x gym-pusht.
* **parity**: the same seeds and the same action sequences in both: random
  targets (300 steps each) and the scripted expert's actions recorded on
  course_il's env (replayed open loop, up to the expert's success). Both envs
  draw the start from ``np_random`` in the same order, so the same seed gives
  the same start. Reported: the largest difference of the block's pose
  (pixels, radians) and of the coverage (course_il's exact clipping against
  gym-pusht's shapely) over every step of every episode, and how many
  episodes agree within the tolerance (1e-6 px and 1e-8 rad at every step).

Run: ``python benchmarks/pusht.py [--seconds 2] [--episodes 20] [--python PATH] [--make-venv]``;
``python benchmarks/run.py`` runs it as one of its sections (no install there).
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time
from pathlib import Path

os.environ.setdefault("OMP_NUM_THREADS", "1")

import gymnasium as gym  # noqa: E402
import numpy as np  # noqa: E402

TITLE = "PushT: steps/s against gym-pusht (pymunk 6), and trajectory parity"
GOAL = 2.0  # course_il PushT steps/s >= GOAL x gym-pusht's
DEFAULT_PYTHON = "/tmp/pusht6/bin/python"
WORKER = Path(__file__).with_name("pusht_gym_worker.py")
TOL_POS, TOL_ANGLE = 1e-6, 1e-8  # px, rad: "the same trajectory"


# ------------------------------------------------------------------ the other Python


def other_python(path: str | None = None) -> str:
    return path or os.environ.get("COURSE_IL_PUSHT6_PYTHON") or DEFAULT_PYTHON


def make_venv(venv: str = "/tmp/pusht6") -> tuple[bool, str]:
    """Create the gym-pusht + pymunk 6 venv; returns (ok, what happened)."""
    steps = [[sys.executable, "-m", "venv", venv], [f"{venv}/bin/pip", "install", "-q", "pymunk<7", "gym-pusht"]]
    for cmd in steps:
        run = subprocess.run(cmd, capture_output=True, text=True)
        if run.returncode != 0:
            tail = " | ".join((run.stderr or run.stdout).strip().splitlines()[-3:])
            return False, f"`{' '.join(cmd)}` failed: {tail}"
    return True, f"created {venv}"


def ask(python: str, request: dict, timeout: float = 600.0) -> dict:
    """One JSON request to the worker in the other Python; raises RuntimeError with its stderr."""
    run = subprocess.run([python, str(WORKER)], input=json.dumps(request), capture_output=True, text=True,
                         timeout=timeout, env={**os.environ, "OMP_NUM_THREADS": "1"})
    if run.returncode != 0:
        raise RuntimeError(run.stderr.strip().splitlines()[-1] if run.stderr.strip() else f"exit {run.returncode}")
    return json.loads(run.stdout)


def gym_pusht_versions(python: str) -> tuple[dict | None, str]:
    """The other Python's versions, or (None, why it cannot be used)."""
    if not Path(python).exists():
        return None, (f"no Python at {python}: make one with `python benchmarks/pusht.py --make-venv` "
                      "(python -m venv /tmp/pusht6 && /tmp/pusht6/bin/pip install 'pymunk<7' gym-pusht)")
    try:
        versions = ask(python, {"mode": "versions"}, timeout=120)
    except (RuntimeError, subprocess.TimeoutExpired, json.JSONDecodeError) as exc:
        return None, f"{python} cannot run gym-pusht: {exc}"
    if not versions.get("pymunk", "7").split(".")[0] < "7":
        return None, f"{python} has pymunk {versions.get('pymunk')}, the parity check wants pymunk < 7"
    return versions, "ok"


# ------------------------------------------------------------------ throughput


def ours_steps_per_second(seconds: float, unwrapped: bool = False, seed: int = 0) -> float:
    env = gym.make("course_il/PushT-v0")
    if unwrapped:
        env = env.unwrapped
    rng = np.random.default_rng(seed)
    actions = list(rng.uniform(-1.0, 1.0, size=(20_000, 2)).astype(np.float32))
    env.reset(seed=seed)
    steps, i, episode = 0, 0, 0
    start = time.perf_counter()
    while True:
        for _ in range(200):
            _, _, terminated, truncated, _ = env.step(actions[i])
            i = (i + 1) % len(actions)
            if terminated or truncated:
                episode += 1
                env.reset(seed=seed + episode)
        steps += 200
        if time.perf_counter() - start >= seconds:
            break
    return steps / (time.perf_counter() - start)


def throughput(seconds: float, python: str | None) -> dict:
    """Best of two alternating rounds each: ours (gym.make, unwrapped) and gym-pusht's (gym.make)."""
    ours, raw, theirs = [], [], []
    for _ in range(2):
        ours.append(ours_steps_per_second(seconds))
        raw.append(ours_steps_per_second(seconds, unwrapped=True))
        if python is not None:
            theirs.append(ask(python, {"mode": "throughput", "seconds": seconds})["steps_per_second"])
    return {"ours": max(ours), "ours_unwrapped": max(raw), "gym_pusht": max(theirs) if theirs else None}


# ------------------------------------------------------------------ parity


def action_sequences(n_episodes: int, seed: int = 0) -> list[dict]:
    """Half random-target episodes (300 steps), half the scripted expert's recorded actions (cw / ccw / short)."""
    import course_il  # noqa: F401
    from course_il.envs.pusht import PushTEnv
    from course_il.experts.pusht import PushTExpert

    rng = np.random.default_rng(seed)
    episodes = []
    for k in range(n_episodes):
        env_seed = 1000 + k
        if k % 2 == 0:
            actions = rng.uniform(-1.0, 1.0, size=(300, 2)).astype(np.float32)
            kind = "random"
        else:
            style = PushTExpert.STYLES[(k // 2) % 3]
            env = PushTEnv()
            expert = PushTExpert(env, style)
            obs, _ = env.reset(seed=env_seed)
            acts = []
            while True:
                act = expert.act(obs)
                acts.append(act)
                obs, _, terminated, truncated, _ = env.step(act)
                if terminated or truncated:
                    break
            actions = np.array(acts, dtype=np.float32)
            kind = f"expert {style}"
        episodes.append({"seed": env_seed, "kind": kind, "actions": actions})
    return episodes


def replay_ours(episodes: list[dict]) -> list[dict]:
    """States (T+1, 5) and coverage (T,) of course_il's env on each episode's actions."""
    from course_il.envs.pusht import PushTEnv

    out = []
    for ep in episodes:
        env = PushTEnv(max_steps=10**6)
        env.reset(seed=ep["seed"])
        states, cov = [env.state], []
        for act in ep["actions"]:
            _, _, terminated, _, info = env.step(act)
            states.append(env.state)
            cov.append(info["coverage"])
            if terminated:  # a random episode that happens to succeed: compare up to there
                break
        out.append({"states": np.array(states), "coverage": np.array(cov)})
    return out


def parity(n_episodes: int, python: str) -> dict:
    episodes = action_sequences(n_episodes)
    ours = replay_ours(episodes)
    # the same targets in pixels, exactly as course_il's env computes them from the float32 actions
    request = {"mode": "replay", "episodes": [
        {"seed": ep["seed"], "targets": ((ep["actions"][: len(o["coverage"])].astype(np.float64) + 1.0) * 256.0).tolist()}
        for ep, o in zip(episodes, ours)]}
    theirs = ask(python, request)["episodes"]
    rows = []
    for ep, o, t in zip(episodes, ours, theirs):
        ts, tc = np.array(t["states"]), np.array(t["coverage"])
        d_pos = np.abs(o["states"][:, 2:4] - ts[:, 2:4]).max(axis=1)
        d_ang = np.abs(o["states"][:, 4] - ts[:, 4])
        d_agent = np.abs(o["states"][:, 0:2] - ts[:, 0:2]).max()
        bad = np.nonzero((d_pos > TOL_POS) | (d_ang > TOL_ANGLE))[0]
        rows.append({
            "kind": ep["kind"], "steps": len(o["coverage"]), "max_pos": float(d_pos.max()), "max_angle": float(d_ang.max()),
            "max_agent": float(d_agent), "max_coverage": float(np.abs(o["coverage"] - tc).max()) if len(tc) else 0.0,
            "first_off": int(bad[0]) if len(bad) else None, "moved": float(np.abs(ts[-1, 2:4] - ts[0, 2:4]).max()),
        })
    return {"episodes": rows, "same": sum(r["first_off"] is None for r in rows), "n": len(rows),
            "max_pos": max(r["max_pos"] for r in rows), "max_angle": max(r["max_angle"] for r in rows),
            "max_coverage": max(r["max_coverage"] for r in rows), "steps": sum(r["steps"] for r in rows)}


# ------------------------------------------------------------------ report


def bench(seconds: float = 1.0, n_episodes: int = 12, python: str | None = None) -> list[dict]:
    """Rows for ``benchmarks/run.py``: throughput of both envs, and the parity verdict."""
    return measure(seconds, n_episodes, python)[0]


def measure(seconds: float, n_episodes: int, python: str | None = None) -> tuple[list[dict], dict | None]:
    """The summary rows, and the parity result with its per-episode rows (None when skipped)."""
    python = other_python(python)
    versions, why = gym_pusht_versions(python)
    usable = python if versions is not None else None
    speed = throughput(seconds, usable)
    ref = speed["gym_pusht"]
    rows = [
        {"what": "course_il PushT-v0, gym.make", "steps/s": round(speed["ours"]),
         "target": None if ref is None else round(GOAL * ref),
         "met": None if ref is None else ("met" if speed["ours"] >= GOAL * ref else "MISSED"),
         "note": "state obs, random actions" if ref is None else f"{speed['ours'] / ref:.1f}x gym-pusht"},
        {"what": "course_il PushT-v0, unwrapped", "steps/s": round(speed["ours_unwrapped"]), "target": None, "met": None,
         "note": ""},
    ]
    if versions is None:
        rows.append({"what": "gym-pusht", "steps/s": None, "target": None, "met": None, "note": f"skipped: {why}"})
        return rows, None
    label = f"gym-pusht {versions['gym-pusht']} + pymunk {versions['pymunk']}, gym.make"
    rows.append({"what": label, "steps/s": round(ref), "target": None, "met": None, "note": "state obs, random actions"})
    p = parity(n_episodes, python)
    rows.append({
        "what": f"parity: {p['n']} episodes, {p['steps']} steps", "steps/s": None, "target": None,
        "met": "met" if p["same"] == p["n"] else "MISSED",
        "note": (f"{p['same']}/{p['n']} within {TOL_POS:g} px / {TOL_ANGLE:g} rad; max block diff {p['max_pos']:.2g} px, "
                 f"{p['max_angle']:.2g} rad; coverage diff {p['max_coverage']:.2g}"),
    })
    return rows, p


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--seconds", type=float, default=2.0, help="time per throughput measurement (default: 2)")
    parser.add_argument("--episodes", type=int, default=20, help="parity episodes, half random, half expert (default: 20)")
    parser.add_argument("--python", default=None, help=f"the gym-pusht + pymunk 6 interpreter (default: {DEFAULT_PYTHON})")
    parser.add_argument("--make-venv", action="store_true", help="create /tmp/pusht6 with pip first (needs the registry)")
    args = parser.parse_args(argv)
    from course_il.evaluate import format_table

    if args.make_venv and not Path(other_python(args.python)).exists():
        ok, what = make_venv()
        print(what)
    python = other_python(args.python)
    versions, why = gym_pusht_versions(python)
    print(f"numpy {np.__version__}, gymnasium {gym.__version__}, {os.cpu_count()} CPUs; other Python: "
          + (", ".join(f"{k} {v}" for k, v in versions.items()) if versions else f"skipped ({why})"))
    rows, p = measure(args.seconds, args.episodes, python)
    print(format_table(rows))
    if p is not None:
        print("\nparity per episode (max over steps; first_off: first step beyond tolerance; moved: block travel, px)")
        print(format_table(p["episodes"], formats={"max_pos": ".2g", "max_angle": ".2g", "max_agent": ".2g",
                                                   "max_coverage": ".2g", "moved": ".0f"}))
    return 0


if __name__ == "__main__":
    sys.exit(main())
