"""The gym-pusht side of ``benchmarks/pusht.py``, run by the *other* Python (gym-pusht + pymunk 6).

It imports nothing of course_il (that Python does not have it). It reads one
JSON request on stdin and writes one JSON answer on stdout:

* ``{"mode": "versions"}`` -> the versions of gym-pusht, pymunk, gymnasium, numpy;
* ``{"mode": "throughput", "seconds": s, "seed": k}`` -> steps/s of
  ``gym.make("gym_pusht/PushT-v0", obs_type="state")`` with uniformly random
  target positions in [0, 512]^2 (drawn beforehand), resets included;
* ``{"mode": "replay", "episodes": [{"seed": k, "targets": [[x, y], ...]}, ...]}``
  -> for each episode the state after reset and after every step
  (agent x, y, block x, y, angle) and the coverage of every step, stepping the
  unwrapped env through all targets (no time limit, no termination).
"""

from __future__ import annotations

import json
import sys
import time
import warnings


def _env(unwrapped: bool):
    import gymnasium as gym

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        import gym_pusht  # noqa: F401  (registers gym_pusht/PushT-v0)

        env = gym.make("gym_pusht/PushT-v0", obs_type="state")
    return env.unwrapped if unwrapped else env


def versions() -> dict:
    from importlib.metadata import version

    return {name: version(name) for name in ("gym-pusht", "pymunk", "gymnasium", "numpy")}


def throughput(seconds: float, seed: int = 0) -> dict:
    import numpy as np

    env = _env(unwrapped=False)
    rng = np.random.default_rng(seed)
    actions = list(rng.uniform(0.0, 512.0, size=(20_000, 2)).astype(np.float32))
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
    return {"steps_per_second": steps / (time.perf_counter() - start)}


def replay(episodes: list[dict]) -> dict:
    import numpy as np

    env = _env(unwrapped=True)
    out = []
    for ep in episodes:
        obs, _ = env.reset(seed=int(ep["seed"]))
        states = [[float(v) for v in _state(env)]]
        coverage = []
        for target in ep["targets"]:
            _, _, _, _, info = env.step(np.array(target, dtype=np.float64))
            states.append([float(v) for v in _state(env)])
            coverage.append(float(info["coverage"]))
        out.append({"states": states, "coverage": coverage})
    return {"episodes": out}


def _state(env) -> list[float]:
    ax, ay = env.agent.position
    bx, by = env.block.position
    return [ax, ay, bx, by, env.block.angle]


def main() -> int:
    request = json.load(sys.stdin)
    mode = request.get("mode")
    if mode == "versions":
        answer = versions()
    elif mode == "throughput":
        answer = throughput(float(request.get("seconds", 1.0)), int(request.get("seed", 0)))
    elif mode == "replay":
        answer = replay(request["episodes"])
    else:
        print(f"unknown mode {mode!r}: versions, throughput or replay", file=sys.stderr)
        return 2
    json.dump(answer, sys.stdout)
    return 0


if __name__ == "__main__":
    sys.exit(main())
