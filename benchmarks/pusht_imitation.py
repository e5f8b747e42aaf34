"""How imitable the PushT expert is: behaviour cloning of one style or a mix, one step or in action chunks. Not in CI.

The measurement behind the calibration in ``course_il/experts/pusht.py``'s
docstring and the groundwork of notebook 07 (issue 13): ``n_demos`` episodes
of one style on keypoint observations (seeds 0..n_demos-1), a head trained by
``course_il.train.train_loop`` (3 x 256 MLP, batch 256, cosine decay), evaluated
on ``n_eval`` episodes from seed 50000 (batched). Reported: mean maximum
coverage over an episode with its 95 % normal interval, mean final coverage,
and the success rate (coverage >= 0.95 within 300 steps) with its Wilson interval.

Heads:

* ``mse``: one action from the current observation (``train_bc`` with ``TorchAgent``);
* ``mse-chunks``: the MSE MLP on action chunks through ``ChunkedAgent``;
* ``diffusion-chunks``: notebook 04's diffusion head (its reference solution's
  functions, DDIM 10 steps) on action chunks through ``ChunkedAgent``.

Chunks: ``--chunk To,Tp,Ta`` (observation horizon, prediction horizon, executed steps; default 2,16,8),
made and executed by notebook 07's reference functions (``chunk_demos``, ``receding_horizon_step``).
``--style many`` demonstrates half ``cw``, half ``ccw`` (the experiment of notebook 07, which runs
``course_il/experiments/pusht.py`` with the same heads, and a GMM, over five seeds).

Run (one thread, under nice; one run at a time on the shared machine):
``nice -n 10 python benchmarks/pusht_imitation.py --head mse --demos 1000 --steps 15000``.
Measured (one CPU thread, ``short``, 1,000 demos, 15,000 steps, 100 episodes, one training seed;
mean maximum coverage, final coverage, success):

* ``mse``: 0.71 +- 0.06, 0.69, 33 % [25, 43]; 62-185 s of training (a shared machine) (the earlier expert:
  0.44 +- 0.07, 0.40, 11 % [6, 19]);
* ``mse-chunks`` (2, 16, 8): 0.55 +- 0.07, 0.45, 12 % [7, 20]; 98 s;
* ``diffusion-chunks`` (2, 16, 8), lr 1e-3: 0.31 +- 0.04, 0.07, 0 % [0, 4]; 176 s;
  lr 3e-3: 0.48 +- 0.04, 0.21, 0 % [0, 4]; 91 s. Rendered: the sampled chunks
  wander and push the T away again (denoising loss 3.3 summed over the 32
  action numbers, still falling); the diffusion head needs a larger budget
  than this, or a better network for chunks (Chi et al. use a 1-D temporal
  U-Net with FiLM conditioning, trained for hours on a GPU).
* ``diffusion-chunks`` at lr 3e-3 with shorter chunks: (2, 8, 4) 0.61 +- 0.04, 0.37,
  0 % [0, 4]; (1, 1, 1), i.e. one action from the current observation:
  0.87 +- 0.03, 0.84, 36 % [27, 46]; 113 s. With this eps-MLP, chunks cost
  coverage (as they do for MSE); one-step diffusion is the best head measured.

On the multimodal mix (``many``: 500 ``cw`` + 500 ``ccw`` demos, one step, same budget): ``mse`` 0.53 +- 0.07,
final 0.49, success 10 %; ``diffusion`` (lr 3e-3, DDIM 10) 0.81 +- 0.05, final 0.77, success 50 %, turning
cw 40 / ccw 47 times; notebook 02's GMM (K = 5, 3 x 256, lr 1e-3, means started at demonstrated actions)
0.87 +- 0.03, final 0.83, success 52 %, cw 48 / ccw 39; 97-125 s of training each.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

os.environ.setdefault("OMP_NUM_THREADS", "1")

import gymnasium as gym  # noqa: E402
import numpy as np  # noqa: E402
import torch  # noqa: E402

import course_il  # noqa: E402,F401  (registers the environments)
from course_il.data import Dataset  # noqa: E402
from course_il.evaluate import evaluate  # noqa: E402
from course_il.experts.pusht import PushTExpert  # noqa: E402
from course_il.policies import TorchAgent  # noqa: E402
from course_il.exercises import load  # noqa: E402
from course_il.policies.chunked import ChunkedAgent, chunk_dataset  # noqa: E402
from course_il.policies.mlp import MLP  # noqa: E402
from course_il.recipe import FULL  # noqa: E402
from course_il.rollout import rollout_batch  # noqa: E402
from course_il.train import train_bc, train_loop  # noqa: E402

ENV_ID = "course_il/PushT-v0"
ROOT = Path(__file__).resolve().parents[1]


def make_env() -> gym.Env:
    return gym.make(ENV_ID, obs_type="keypoints")


def demonstrations(style: str, n_demos: int) -> list:
    if style == "many":  # half cw, half ccw
        return demonstrations("cw", n_demos // 2) + demonstrations("ccw", n_demos - n_demos // 2)
    expert = PushTExpert(make_env(), style)

    class Agent:
        def reset(self, seed: int | None = None) -> None:
            pass

        def act_batch(self, obs: np.ndarray) -> np.ndarray:
            return expert.label(obs)

    trajectories = rollout_batch(make_env, Agent(), list(range(n_demos)))
    for t in trajectories:
        t.style = style
    return trajectories


def mse(policy: torch.nn.Module, obs: torch.Tensor, act: torch.Tensor) -> torch.Tensor:
    return ((policy(obs) - act) ** 2).sum(-1).mean()


def run(head: str, style: str = "short", n_demos: int = 1000, n_steps: int = 15000, n_eval: int = 100,
        chunk: tuple[int, int, int] = (2, 16, 8), lr: float = 1e-3, seed: int = 0) -> dict:
    torch.set_num_threads(1)
    t0 = time.perf_counter()
    trajectories = demonstrations(style, n_demos)
    collect_s = time.perf_counter() - t0
    ex07 = load(ROOT / "solutions" / "07_pusht.ipynb", ["chunk_demos", "receding_horizon_step"])
    generator = torch.Generator().manual_seed(seed)
    t0 = time.perf_counter()
    if head == "mse":
        recipe = FULL.replace(n_demos=n_demos, n_steps=n_steps, hidden=256, depth=3, batch_size=256, lr=lr)
        demos = Dataset.from_trajectories(trajectories, ENV_ID)
        trained = train_bc(ENV_ID, None, train_loop, mse, recipe, seed=seed, demos=demos,
                           make_policy=lambda o, a, r: MLP(o, a, r.hidden, r.depth))
        agent = TorchAgent(trained.policy)
    else:
        to, tp, ta = chunk
        data = chunk_dataset([(t.obs, t.act) for t in trajectories], to, tp, chunk_fn=ex07.chunk_demos)
        x, y = data.tensors()
        if head == "mse-chunks":
            with torch.random.fork_rng(devices=[]):
                torch.manual_seed(seed)
                policy = MLP(x.shape[1], y.shape[1], 256, 3)
            train_loop(policy, mse, data, n_steps, 256, lr, generator)
            agent = ChunkedAgent(policy, to, tp, ta, step_fn=ex07.receding_horizon_step)
        elif head == "diffusion-chunks":
            from course_il.policies.diffusion import DiffusionPolicy, diffusion_bc_loss

            ex = load(ROOT / "solutions" / "04_diffusion.ipynb")
            policy = DiffusionPolicy.from_exercises(ex, x.shape[1], y.shape[1], T=100, hidden=256, depth=3, seed=seed,
                                                    ddim_steps=10).normalize_to(y)
            train_loop(policy, diffusion_bc_loss, data, n_steps, 256, lr, generator)
            agent = ChunkedAgent(policy, to, tp, ta, step_fn=ex07.receding_horizon_step, seed=seed + 1,
                                 sampler="ddim", n_steps=10)
        else:
            raise ValueError(f"unknown head {head!r}")
    train_s = time.perf_counter() - t0
    res = evaluate(make_env(), agent, n_episodes=n_eval, seed=50_000, keep_trajectories=True)
    maxcov = np.array([t.final_info["max_coverage"] for t in res.trajectories])
    final = np.array([t.final_info["coverage"] for t in res.trajectories])
    return {
        "head": head, "style": style, "n_demos": n_demos, "n_steps": n_steps, "n_eval": n_eval, "chunk": chunk,
        "max_coverage": float(maxcov.mean()), "max_coverage_ci95": float(1.96 * maxcov.std(ddof=1) / np.sqrt(n_eval)),
        "final_coverage": float(final.mean()), "success_rate": res.success_rate, "success_ci95": list(res.ci95),
        "collect_s": collect_s, "train_s": train_s,
    }


def main(argv: list[str] | None = None) -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--head", default="mse", choices=("mse", "mse-chunks", "diffusion-chunks"))
    p.add_argument("--style", default="short", choices=PushTExpert.STYLES + ("many",))
    p.add_argument("--demos", type=int, default=1000)
    p.add_argument("--steps", type=int, default=15000)
    p.add_argument("--eval", type=int, default=100)
    p.add_argument("--chunk", default="2,16,8")
    p.add_argument("--lr", type=float, default=1e-3)
    a = p.parse_args(argv)
    r = run(a.head, a.style, a.demos, a.steps, a.eval, tuple(int(v) for v in a.chunk.split(",")), a.lr)
    lo, hi = r["success_ci95"]
    print(f"{r['head']} ({r['style']}, {r['n_demos']} demos, {r['n_steps']} steps, chunk {r['chunk']}): "
          f"mean max coverage {r['max_coverage']:.3f} +- {r['max_coverage_ci95']:.3f}, final {r['final_coverage']:.3f}, "
          f"success {100 * r['success_rate']:.0f} % [{100 * lo:.0f}, {100 * hi:.0f}] over {r['n_eval']}; "
          f"collect {r['collect_s']:.0f} s, train {r['train_s']:.0f} s")


if __name__ == "__main__":
    sys.exit(main())
