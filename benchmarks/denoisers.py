"""Chunk denoisers (notebook 07): what a Diffusion-Policy U-Net costs on one CPU thread against the kit's MLP.

Both predict the noise of a PushT action chunk (To = 2 keypoint observations of
18 numbers, Tp = 8 actions of 2): the ε-MLP over the flattened chunk
(``course_il.policies.diffusion.EpsNet``, 3 x 256, the one-step heads' trunk) and the
1-D temporal U-Net with FiLM (``course_il.policies.unet.ChunkUNet``) at the
issue's size (64/128/256 channels, kernel 5), at a quarter of it (32/64/128)
and at C8-PushT's two levels (32/64). Timed: one Adam step on a batch of 256
(what training pays per step), and one network pass for 60 rows (what a sampler
pays per denoising step when 60 episodes are evaluated in lockstep); from the
pass, the milliseconds per executed action of DDPM-100, DDIM-10 and flow
matching with 10 Euler steps (a chunk of Tp = 8 planned every Ta = 4 actions:
passes x ms per pass / (60 rows x 4 actions)).

The measurement decided where the U-Net runs: the MLP heads train 15,000 steps
per seed, a U-Net 32/64 4,000 (``PushTRecipe.chunk_steps``), about 4.5 CPU
minutes; the issue's size would cost 40x the MLP per step.
Run: ``python benchmarks/denoisers.py``.
"""

from __future__ import annotations

import os
import time

os.environ.setdefault("OMP_NUM_THREADS", "1")

TITLE = "chunk denoisers on one CPU thread: ms per Adam step (batch 256) and per network pass (60 rows)"
OBS, ACT, TP, TA, ROWS = 36, 16, 8, 4, 60


def _time(fn, seconds: float, least: int = 3) -> float:
    fn()  # warm-up: allocations, oneDNN's first call
    n, start = 0, time.perf_counter()
    while n < least or time.perf_counter() - start < seconds:
        fn()
        n += 1
    return 1000 * (time.perf_counter() - start) / n


def bench(seconds: float = 1.0) -> list[dict]:
    import torch

    from course_il.policies.diffusion import EpsNet
    from course_il.policies.unet import ChunkUNet

    torch.set_num_threads(1)
    torch.manual_seed(0)
    from course_il.policies.chunked import PUSHT_FULL

    nets = {"eps-MLP 3x256 (one-step heads')": (EpsNet(OBS, ACT, 256, 3), PUSHT_FULL.n_steps),
            "U-Net 64/128/256, kernel 5": (ChunkUNet(OBS, ACT, TP, (64, 128, 256)), PUSHT_FULL.chunk_steps),
            "U-Net 32/64/128, kernel 5": (ChunkUNet(OBS, ACT, TP, (32, 64, 128)), PUSHT_FULL.chunk_steps),
            "U-Net 32/64, kernel 5 (C8-PushT's)": (ChunkUNet(OBS, ACT, TP, PUSHT_FULL.unet_channels),
                                                   PUSHT_FULL.chunk_steps)}
    obs, x, t = torch.randn(256, OBS), torch.randn(256, ACT), torch.randint(0, 100, (256,))
    rows, base = [], None
    for name, (net, steps) in nets.items():
        adam = torch.optim.Adam(net.parameters(), lr=1e-4)

        def step() -> None:
            loss = ((net(obs, x, t) - x) ** 2).sum(-1).mean()
            adam.zero_grad()
            loss.backward()
            adam.step()

        def sample_pass() -> None:
            with torch.no_grad():
                net(obs[:ROWS], x[:ROWS], t[:ROWS])

        ms_step, ms_pass = _time(step, seconds), _time(sample_pass, seconds / 2)
        base = base or ms_step
        rows.append({"denoiser": name, "parameters": sum(p.numel() for p in net.parameters()),
                     "ms / Adam step": round(ms_step, 1), "x MLP": round(ms_step / base, 1),
                     "ms / pass (60 rows)": round(ms_pass, 2),
                     "ms / action DDPM-100": round(100 * ms_pass / (ROWS * TA), 3),
                     "DDIM-10": round(10 * ms_pass / (ROWS * TA), 3),
                     "flow, 10 Euler": round(10 * ms_pass / (ROWS * TA), 3),
                     "training steps": steps, "minutes": round(ms_step * steps / 60_000, 1)})
    return rows


if __name__ == "__main__":
    from course_il.evaluate import format_table

    rows = bench()
    print(TITLE)
    print(format_table(rows, list(rows[0])))
