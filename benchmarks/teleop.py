"""The teleoperation widget (notebook 08): frames per second of its render-and-step loop.

* kernel: the loop a :class:`course_il.teleop.TeleopWidget` runs in its
  thread, without waiting for the env's clock: decide who drives, step the
  env, render, shrink the frame (PushT) to the raw bytes the widget sends, and
  serialize the status message
  (here a stand-in that serializes the message as ipykernel does), for each
  env, with the person driving and with a learner (an MLP policy) driving
  and the person's takeover checked every step;
* browser: frames per second drawn by the widget in JupyterLab in headless
  Chromium at a requested 30 steps a second (the env's own rate is 10), as
  ``tests/browser/test_teleop_browser.py`` measures it (``--browser`` runs
  it; without Chromium the row says why it is missing).

Goal (issue 19): >= 20 frames per second in the kernel and in the browser.
Run: ``python benchmarks/teleop.py [--seconds S] [--browser]``.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path

os.environ.setdefault("OMP_NUM_THREADS", "1")

TITLE = "Teleoperation widget: frames per second of the render-and-step loop (goal >= 20)"
GOAL_FPS = 20.0
ROOT = Path(__file__).resolve().parents[1]
BROWSER_RESULT = ROOT / "results" / "teleop_browser_fps.json"


def _kernel_fps(env_id: str, learner: bool, seconds: float) -> tuple[float, float]:
    import numpy as np
    import torch

    from course_il.policies import policy_for_env
    from course_il.teleop import TeleopSession, shrink_frame

    torch.set_num_threads(1)
    sizes = []

    def on_frame(session, obs, info):
        session.inputs.keys = {"ArrowRight"} if session.step % 20 < 15 else {"ArrowUp"}
        session.inputs.pointer = (0.5 + 0.3 * np.cos(session.step / 10), 0.5 + 0.3 * np.sin(session.step / 10))
        frame = session.env.render()
        raw = shrink_frame(frame, 2 if min(frame.shape[:2]) >= 400 else 1).tobytes()  # what the widget sends
        json.dumps({"type": "frame", "status": session.status_text(), "state": session.status()})
        sizes.append(len(raw))

    policy = policy_for_env(env_id, hidden=64, depth=2, seed=0) if learner else None
    session = TeleopSession(env_id, learner=policy, fps=None, on_frame=on_frame, autostart=True)
    steps, t0 = 0, time.perf_counter()
    while time.perf_counter() - t0 < seconds:
        steps += len(session.run_episode().trajectory)
    return steps / (time.perf_counter() - t0), float(np.mean(sizes)) / 1024


def bench(seconds: float = 1.0, browser: bool = False) -> list[dict]:
    rows = []
    for env_id in ("course_il/ObstacleAvoid-v0", "course_il/PushT-v0", "course_il/Highway-v0"):
        for learner in (False, True):
            fps, kb = _kernel_fps(env_id, learner, max(seconds, 0.5))
            rows.append({"where": "kernel", "env": env_id.split("/")[1], "driver": "learner + takeover" if learner else "person",
                         "fps": round(fps, 1), "frame kB": round(kb, 1), "met": fps >= GOAL_FPS})
    if browser:
        sys.path.insert(0, str(ROOT / "tests" / "browser"))
        from test_teleop_browser import measure_browser_fps  # noqa: E402

        measure_browser_fps(BROWSER_RESULT)
    if BROWSER_RESULT.is_file():
        for r in json.loads(BROWSER_RESULT.read_text()):
            rows.append({"where": "browser", "env": r["env"],
                         "driver": f"person, asked {r['asked']:.0f}/s (kernel {r.get('kernel')}/s, load {r.get('load', '?')})",
                         "fps": round(r["fps"], 1), "frame kB": None, "met": r["fps"] >= GOAL_FPS})
    else:
        rows.append({"where": "browser", "env": "-", "driver": "not measured: python benchmarks/teleop.py --browser "
                     "(or make test-browser) writes " + str(BROWSER_RESULT.relative_to(ROOT)),
                     "fps": None, "frame kB": None, "met": None})
    return rows


def main(argv: list[str] | None = None) -> int:
    from course_il.evaluate import format_table

    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--seconds", type=float, default=2.0)
    p.add_argument("--browser", action="store_true", help="measure in JupyterLab + headless Chromium too")
    args = p.parse_args(argv)
    rows = bench(args.seconds, args.browser)
    print(TITLE)
    print(format_table(rows))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
