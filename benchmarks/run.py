"""Speed of the environments and experts (``make bench``). A measurement, not a test.

For each environment:

* env steps/s with uniformly random actions and no rendering, through
  ``gym.make`` (the wrappers every user gets) and on ``env.unwrapped``;
  actions are drawn beforehand so the sampler is not what is timed;
* expert labelling: ``label(obs)`` calls/s on single states, and states/s of
  ``label`` on a batch (``--batch``, default 256) — what DAgger pays per label;
* demo collection: transitions/s of ``collect_demos`` (expert ``act`` + env + bookkeeping).

The targets come from issue 2 (2-core machines): GridWorld >= 50,000 env
steps/s, ObstacleAvoid and Highway >= 20,000. Run: ``python benchmarks/run.py``.
"""

from __future__ import annotations

import argparse
import importlib
import os
import sys
import time

os.environ.setdefault("OMP_NUM_THREADS", "1")
sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))  # the section modules beside this file

import gymnasium as gym  # noqa: E402
import numpy as np  # noqa: E402

import course_il  # noqa: E402
from course_il.data import collect_demos, collect_trajectories  # noqa: E402
from course_il.evaluate import format_table  # noqa: E402
from course_il.experts import make_expert, mixes  # noqa: E402

# further sections, one module each in benchmarks/: TITLE and bench(seconds) -> rows (dicts; "met" column optional)
SECTIONS = [
    "evaluation",  # batched vs sequential evaluation
    "pusht",  # PushT against gym-pusht (pymunk 6, in a second Python): steps/s and trajectory parity
    "gmm",  # Gaussian mixtures (notebook 02): training seconds to 95 % on ObstacleAvoid, ms/action
    "autoregressive",  # binned heads (notebook 03): training seconds to 90 % on ObstacleAvoid, ms/action
    "diffusion",  # diffusion (notebook 04): training seconds to the threshold, DDIM-10 vs DDPM-100 sampling speed
    "denoisers",  # chunk denoisers (notebook 07): the U-Net's ms per step against the eps-MLP's
    "dagger",  # DAgger / HG-DAgger (notebook 06): seconds per run, labels, unsafe events, final success
    "grading",  # course-il grade --jobs 1/2: notebooks of 01 graded per minute, where the seconds go
    "teleop",  # notebook 08's teleoperation widget: frames per second in the kernel (and in the browser, if measured)
    "reproduce",  # course-il reproduce --fast in two workers: seconds per experiment, total against its goal
]

TARGETS = {  # env steps/s
    "course_il/GridWorld-v0": 50_000,
    "course_il/ObstacleAvoid-v0": 20_000,
    "course_il/Highway-v0": 20_000,
}


def _random_actions(space: gym.Space, n: int, seed: int) -> list:
    rng = np.random.default_rng(seed)
    if isinstance(space, gym.spaces.Discrete):
        return [int(a) for a in rng.integers(space.start, space.start + space.n, size=n)]
    low, high = space.low, space.high
    return list(rng.uniform(low, high, size=(n, *space.shape)).astype(space.dtype))


def env_steps_per_second(env: gym.Env, seconds: float, seed: int = 0) -> float:
    """Random-action steps/s, resets included (they are part of every rollout)."""
    actions = _random_actions(env.action_space, 20_000, seed)
    env.reset(seed=seed)
    steps, i, episode = 0, 0, 0
    start = time.perf_counter()
    deadline = start + seconds
    while True:
        for _ in range(1000):
            _, _, terminated, truncated, _ = env.step(actions[i])
            i = (i + 1) % len(actions)
            if terminated or truncated:
                episode += 1
                env.reset(seed=seed + episode)
        steps += 1000
        if time.perf_counter() >= deadline:
            break
    return steps / (time.perf_counter() - start)


def _rate(fn, seconds: float, per_call: int = 1) -> float:
    fn()  # warm-up: lazy tables, caches
    calls = 0
    start = time.perf_counter()
    while True:
        for _ in range(10):
            fn()
        calls += 10
        elapsed = time.perf_counter() - start
        if elapsed >= seconds:
            return calls * per_call / elapsed


def bench_env(env_id: str, seconds: float, batch: int) -> dict:
    env = gym.make(env_id)
    wrapped = env_steps_per_second(env, seconds)
    raw = env_steps_per_second(env.unwrapped, seconds)

    style = next(iter(mixes(env_id)["one"].styles))
    states = np.concatenate([t.obs for t in collect_trajectories(env_id, style, 5, seed=1, progress=False)])
    expert = make_expert(env, style)
    expert.reset(0)
    singles = iter(np.resize(np.arange(len(states)), 10**7))
    single = _rate(lambda: expert.label(states[next(singles)]), seconds)
    rows = np.random.default_rng(0).integers(0, len(states), size=batch)
    batched = _rate(lambda: expert.label(states[rows]), seconds, per_call=batch)

    start = time.perf_counter()
    demos = collect_demos(env_id, "many", 20, seed=0, progress=False)
    collect = len(demos) / (time.perf_counter() - start)
    env.close()
    target = TARGETS.get(env_id)
    return {
        "env": env_id.split("/")[-1],
        "steps/s": round(wrapped),
        "unwrapped": round(raw),
        "target": target,
        "met": None if target is None else ("met" if wrapped >= target else "MISSED"),
        "label/s": round(single),
        f"label/s (B={batch})": round(batched),
        "collect/s": round(collect),
    }


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--seconds", type=float, default=1.0, help="time per measurement (default: 1.0)")
    parser.add_argument("--batch", type=int, default=256, help="batch size of batched labelling (default: 256)")
    parser.add_argument("--env", action="append", default=None, help="only this env (repeatable; short names work)")
    args = parser.parse_args(argv)

    from course_il.rollout import resolve_env_id

    env_ids = [resolve_env_id(e) for e in args.env] if args.env else list(course_il.ENV_IDS)
    rows = []
    for env_id in env_ids:
        print(f"measuring {env_id} ...", file=sys.stderr, flush=True)
        rows.append(bench_env(env_id, args.seconds, args.batch))
    print(f"course_il {course_il.__version__}, numpy {np.__version__}, gymnasium {gym.__version__}, "
          f"{os.cpu_count()} CPUs; {args.seconds:g} s per measurement")
    print("steps/s: random actions through gym.make (target judged on it); unwrapped: env.unwrapped;")
    print("label/s: expert.label on one state per call; B=...: states/s of batched label; collect/s: collect_demos transitions/s")
    print(format_table(rows))
    missed = [r["env"] for r in rows if r["met"] == "MISSED"]
    for name in SECTIONS if not args.env else ():
        module = importlib.import_module(name)
        print(f"\nmeasuring {module.TITLE} ...", file=sys.stderr, flush=True)
        section = module.bench(args.seconds)
        print(f"\n{module.TITLE}")
        print(format_table(section))
        missed += [f"{name} ({r.get('policy', r.get('what', ''))})" for r in section if r.get("met") == "MISSED"]
    # a benchmark reports; it does not fail a build on a slower machine
    print("\ntargets: " + (f"missed by {', '.join(missed)}" if missed else "all met"))
    return 0


if __name__ == "__main__":
    sys.exit(main())
