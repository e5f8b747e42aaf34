"""Chunk denoisers (notebook 07): what a Diffusion-Policy U-Net costs on one CPU thread against the kit's MLP.

Both predict the noise of a PushT action chunk (To = 2 keypoint observations of
18 numbers, Tp = 8 actions of 2): the ε-MLP over the flattened chunk
(``course_il.policies.diffusion.EpsNet``, 3 x 256, what C8-PushT trains) and the
1-D temporal U-Net with FiLM (``course_il.policies.unet.ChunkUNet``) at the
issue's size (64/128/256 channels, kernel 5) and at a quarter of it
(32/64/128). Timed: one Adam step on a batch of 256 (what training pays per
step), and one network pass for 60 rows (what a sampler pays per denoising
step when 60 episodes are evaluated in lockstep).

The measurement decides where the U-Net can run: C8-PushT trains 15,000 steps
per seed, so a head that costs 40x the MLP per step does not fit the default
profile's minutes.
Run: ``python benchmarks/denoisers.py``.
"""

from __future__ import annotations

import os
import time

os.environ.setdefault("OMP_NUM_THREADS", "1")

TITLE = "chunk denoisers on one CPU thread: ms per Adam step (batch 256) and per network pass (60 rows)"
OBS, ACT, TP, STEPS = 36, 16, 8, 15_000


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
    nets = {"eps-MLP 3x256 (C8-PushT's)": EpsNet(OBS, ACT, 256, 3),
            "U-Net 64/128/256, kernel 5": ChunkUNet(OBS, ACT, TP, (64, 128, 256)),
            "U-Net 32/64/128, kernel 5": ChunkUNet(OBS, ACT, TP, (32, 64, 128))}
    obs, x, t = torch.randn(256, OBS), torch.randn(256, ACT), torch.randint(0, 100, (256,))
    rows, base = [], None
    for name, net in nets.items():
        adam = torch.optim.Adam(net.parameters(), lr=1e-4)

        def step() -> None:
            loss = ((net(obs, x, t) - x) ** 2).sum(-1).mean()
            adam.zero_grad()
            loss.backward()
            adam.step()

        def sample_pass() -> None:
            with torch.no_grad():
                net(obs[:60], x[:60], t[:60])

        ms_step, ms_pass = _time(step, seconds), _time(sample_pass, seconds / 2)
        base = base or ms_step
        rows.append({"denoiser": name, "parameters": sum(p.numel() for p in net.parameters()),
                     "ms / Adam step": round(ms_step, 1), "x MLP": round(ms_step / base, 1),
                     "ms / pass (60 rows)": round(ms_pass, 2),
                     f"minutes for {STEPS} steps": round(ms_step * STEPS / 60_000, 1)})
    return rows


if __name__ == "__main__":
    from course_il.evaluate import format_table

    rows = bench()
    print(TITLE)
    print(format_table(rows, list(rows[0])))
