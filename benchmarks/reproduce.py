"""``course-il reproduce``: where the time goes, per experiment, and the profile's time against its goal.

Runs one profile (``--fast`` by default: the one that fits in a bench run; ``COURSE_IL_BENCH_PROFILE=default``
or ``full`` for the others) with the reference solutions in two worker processes, and reports each
experiment's wall-clock and CPU seconds, the total wall clock against the profile's goal (fast <= 3
minutes, default <= 12, on two cores), and the worker processes' peak memory. On a machine busy with other
work the wall clock grows and the CPU seconds do not: compare those.
"""

from __future__ import annotations

import json
import os
import resource
import subprocess
import sys
import tempfile
from pathlib import Path

TITLE = "course-il reproduce: seconds per experiment (wall clock and CPU, two workers)"
ROOT = Path(__file__).resolve().parents[1]
GOAL_SECONDS = {"fast": 180, "default": 720, "full": None}


def bench(seconds: float = 1.0) -> list[dict]:
    kind = os.environ.get("COURSE_IL_BENCH_PROFILE", "fast")
    flag = {"fast": ["--fast"], "default": [], "full": ["--full"]}[kind]
    with tempfile.TemporaryDirectory(prefix="course_il_bench_") as tmp:
        out = Path(tmp)
        cmd = [sys.executable, "-m", "course_il", "reproduce", *flag, "--jobs", "2", "--out", str(out),
               "--json", str(out / "claims.json")]
        env = {**os.environ, "OMP_WAIT_POLICY": "PASSIVE", "MPLBACKEND": "Agg"}
        env.pop("COURSE_IL_FAST", None)
        subprocess.run(cmd, cwd=ROOT, env=env, check=True, stdout=subprocess.DEVNULL)
        payload = json.loads((out / "claims.json").read_text())
    peak_mb = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss / 1024
    rows = [{"experiment": name, "wall s": wall, "CPU s": payload["experiments_cpu"][name]}
            for name, wall in payload["experiments"].items()]
    words = [c["word"] for c in payload["claims"].values()]
    goal = GOAL_SECONDS[kind]
    rows.append({"experiment": f"total ({kind} profile)", "wall s": payload["seconds"],
                 "CPU s": round(sum(payload["experiments_cpu"].values()), 1),
                 "claims": f"{words.count('yes')} yes, {words.count('indicative (fast profile)')} indicative, "
                           f"{words.count('NO')} NO, {words.count('not run')} not run",
                 "peak MB (largest process)": round(peak_mb),
                 "met": None if goal is None else payload["seconds"] <= goal})
    return rows
