"""Notebook 08's teleoperation widgets in a real browser: JupyterLab in headless Chromium, driven by Playwright.

The notebook is copied into a fresh folder with two cells appended (one that
asks the PushT and Highway widgets for 30 steps a second, to measure the
frame rate above the env's own 10, and one that prints what the kernel
recorded as JSON), run top to bottom (COURSE_IL_FAST=1, the scripted experts
standing in for the person), and then driven:

* PushT: the pointer is moved to three places on the table; the env's last
  action must be that place's target, ``2 * pointer - 1``;
* ObstacleAvoid: right arrow, then right and up, then right, until the disk hits
  an obstacle; the recorded episode must hold those actions, in that order;
* Highway, with the retrained learner driving: space and left arrow held for a
  second; the recorded episode must say those steps were driven by the person
  (``Drive.expert_drove``) with the left-arrow action, and the rest by the learner.

Run by ``make test-browser`` (``COURSE_IL_BROWSER=1``); skipped with a one-line
reason otherwise, or where Chromium, Playwright or anywidget is missing.
Screenshots of the three widgets go to ``docs/img/`` and the frame rates to
``results/teleop_browser_fps.json`` (``benchmarks/teleop.py`` shows them).
"""

from __future__ import annotations

import json
import os
import shutil
import sys
import time
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent))
import lab  # noqa: E402

ROOT = Path(__file__).resolve().parents[2]
NOTEBOOK = "08_your_demonstrations.ipynb"
IMG = ROOT / "docs" / "img"
FPS_RESULT = ROOT / "results" / "teleop_browser_fps.json"
ASKED_FPS = 30.0

_missing = lab.missing()
if _missing is None and os.environ.get("COURSE_IL_BROWSER") != "1":
    _missing = "the browser test runs with make test-browser (COURSE_IL_BROWSER=1)"
pytestmark = [pytest.mark.slow, pytest.mark.skipif(_missing is not None, reason=f"browser test skipped: {_missing}")]

FAST_CELL = f"""# (browser test) the frame rate above the env's own: PushT and the Highway asked for {ASKED_FPS:.0f} steps a second
pusht.session.fps = again.session.fps = {ASKED_FPS}
print("asked", pusht.session.fps)"""

CHECK_CELL = """# (browser test) what the kernel recorded
import json as _json
def _drive(d):
    return {"act": d.trajectory.act.round(3).tolist(), "human": d.expert_drove.tolist(), "mode": d.trajectory.mode,
            "end_reason": d.trajectory.end_reason, "n_interventions": d.n_interventions}
_report = {
    "pusht": {"taken": [a.round(4).tolist() for a in pusht.human._taken.values()], "fps": pusht.browser_fps},
    "obstacle": {"episodes": [_drive(d) for d in obstacle.drives], "fps": obstacle.browser_fps,
                 "dataset": obstacle.dataset().metadata if obstacle.n_episodes else None},
    "again": {"episodes": [_drive(d) for d in again.drives], "fps": again.browser_fps},
}
print("CHECK" + _json.dumps(_report))"""


def _notebook_copy(folder: Path) -> Path:
    import nbformat

    src = ROOT / "notebooks" / NOTEBOOK
    if not src.is_file():
        src = ROOT / "solutions" / NOTEBOOK
    nb = nbformat.read(src, as_version=4)
    nb.cells += [nbformat.v4.new_code_cell(FAST_CELL), nbformat.v4.new_code_cell(CHECK_CELL)]
    path = folder / NOTEBOOK
    nbformat.write(nb, path)
    for name in ("01_behavior_cloning.ipynb", "02_gaussian_mixtures.ipynb", "06_dagger.ipynb"):
        shutil.copy(ROOT / "solutions" / name, folder / name)  # the earlier notebooks' functions, as a student has them
    return path


def _status(widget) -> dict:
    raw = widget.get_attribute("data-status")
    return json.loads(raw) if raw else {}


def _wait(predicate, timeout: float, what: str, poll: float = 0.1):
    deadline = time.time() + timeout
    while time.time() < deadline:
        value = predicate()
        if value:
            return value
        time.sleep(poll)
    raise AssertionError(f"timed out after {timeout:.0f} s waiting for {what}")


def _rates(seen: dict) -> list[dict]:
    """Frames drawn per second in the browser, and the kernel's steps per second at the same moment."""
    return [{"env": env, "asked": asked, "fps": seen[f"{key}_fps"], "kernel": seen.get(f"{key}_kernel")}
            for env, key, asked in (("PushT", "pusht", ASKED_FPS), ("ObstacleAvoid", "obstacle", 10.0),
                                    ("Highway", "highway", ASKED_FPS))]


def _close(action, target, tol: float = 0.03) -> bool:
    return action is not None and all(abs(a - t) < tol for a, t in zip(action, target))


def _run_all(page) -> None:
    page.click(".lm-MenuBar-itemLabel:text-is('Run')", timeout=10_000)  # the menu bar's Run menu
    page.click(".lm-Menu-itemLabel:text-is('Run All Cells')", timeout=10_000)
    # the last cell (the check) has run once the kernel is idle and every prompt has a number
    _wait(lambda: page.locator(".jp-InputArea-prompt:has-text('[*]')").count() == 0
          and page.locator(f".jp-OutputArea-output:has-text('asked {ASKED_FPS}')").count() > 0, 240, "the notebook to run")


def _check_output(page) -> dict:
    cells = page.locator(".jp-CodeCell")
    last = cells.nth(cells.count() - 1)
    last.locator(".jp-InputArea-editor").click()
    page.keyboard.press("Shift+Enter")
    text = _wait(lambda: next((t for t in page.locator(".jp-OutputArea-output").all_inner_texts() if t.startswith("CHECK")),
                              None), 60, "the check cell's output")
    return json.loads(text[len("CHECK"):])


def drive_notebook(tmp: Path, screenshots: Path | None = IMG) -> dict:
    """Open notebook 08 in JupyterLab, drive its widgets, return what the browser and the kernel saw."""
    notebook = _notebook_copy(tmp)
    env = {"COURSE_IL_FAST": "1", "MPLBACKEND": "Agg", "OMP_NUM_THREADS": "1", "OMP_WAIT_POLICY": "PASSIVE",
           "COURSE_IL_DRIVE": "0"}
    seen: dict = {}
    with lab.jupyter_lab(tmp, env=env, log=tmp / "lab.log") as url, lab.chromium_page() as page:
        try:
            _drive(page, url, notebook, seen, screenshots)
        except Exception:
            page.screenshot(path=str(tmp / "failure.png"))  # what the page showed, beside lab.log
            raise
    return seen


def _drive(page, url: str, notebook: Path, seen: dict, screenshots: Path | None) -> None:
    """Run the notebook, then drive its three widgets; fills ``seen``."""
    page.goto(f"{url}/lab/tree/{notebook.name}?token={lab.TOKEN}")
    page.wait_for_selector(".jp-Notebook .jp-Cell", timeout=90_000)
    _wait(lambda: page.locator(".jp-StatusBar-TextItem:has-text('Idle')").count() > 0, 90, "the kernel")
    _run_all(page)
    widgets = page.locator(".course-il-teleop")
    _wait(lambda: widgets.count() == 3, 30, "the three widgets (PushT, ObstacleAvoid, the Highway's learner)")
    pusht, obstacle, again = (widgets.nth(i) for i in range(3))

    # --- PushT: the pointer is the target
    canvas = pusht.locator("canvas")
    canvas.scroll_into_view_if_needed()
    box = canvas.bounding_box()
    canvas.click(position={"x": box["width"] / 2, "y": box["height"] / 2})
    page.keyboard.press("Enter")
    targets = [(0.3, 0.35), (0.7, 0.4), (0.55, 0.75)]
    for fx, fy in targets:
        page.mouse.move(box["x"] + fx * box["width"], box["y"] + fy * box["height"], steps=5)
        # the env steps with this target once the pointer's message is in (the status comes with each frame)
        _wait(lambda: _close(_status(pusht).get("action"), (2 * fx - 1, 2 * fy - 1)), 10,
              f"PushT's target to be the pointer's place {fx, fy}")
        time.sleep(0.5)
    seen["pusht_status"] = _status(pusht)
    seen["pusht_pointer"], seen["pusht_targets"] = targets[-1], targets
    _wait(lambda: pusht.get_attribute("data-run-fps"), 10, "PushT's frame rate")
    seen["pusht_fps"] = float(pusht.get_attribute("data-run-fps"))
    seen["pusht_kernel"] = _status(pusht).get("steps_per_second")
    if screenshots:
        pusht.screenshot(path=str(screenshots / "teleop_pusht.png"))
    pusht.locator("button.teleop-pause").click()

    # --- ObstacleAvoid: the arrow keys, until the disk hits the first obstacle
    canvas = obstacle.locator("canvas")
    canvas.scroll_into_view_if_needed()
    canvas.click()
    page.keyboard.press("Enter")
    page.keyboard.down("ArrowUp")  # up against the channel's wall (walls stop, they do not end an episode)
    time.sleep(0.5)
    page.keyboard.down("ArrowRight")  # then up and right, sliding along it
    t0 = time.time()
    time.sleep(0.4)
    if screenshots:
        obstacle.screenshot(path=str(screenshots / "teleop_obstacle.png"))
    time.sleep(max(0.0, 1.5 - (time.time() - t0)))
    seen["obstacle_fps"] = float(obstacle.get_attribute("data-run-fps") or 0)  # the mean while the disk moves
    seen["obstacle_kernel"] = _status(obstacle).get("steps_per_second")
    page.keyboard.up("ArrowUp")  # then right alone, into the obstacle
    _wait(lambda: _status(obstacle).get("episodes", 0) >= 1, 60, "the ObstacleAvoid episode to end")
    page.keyboard.up("ArrowRight")

    # --- Highway: the retrained learner drives; space + left arrow take over for a second
    canvas = again.locator("canvas")
    canvas.scroll_into_view_if_needed()
    canvas.click()
    page.keyboard.press("Enter")
    time.sleep(1.0)
    page.keyboard.down(" ")
    page.keyboard.down("ArrowLeft")
    time.sleep(0.4)
    if screenshots:
        again.screenshot(path=str(screenshots / "teleop_highway.png"))
    time.sleep(0.6)
    seen["highway_fps"] = float(again.get_attribute("data-run-fps") or 0)
    seen["highway_kernel"] = _status(again).get("steps_per_second")
    page.keyboard.up("ArrowLeft")
    page.keyboard.up(" ")
    _wait(lambda: _status(again).get("episodes", 0) >= 1, 60, "the Highway episode to end")
    seen["kernel"] = _check_output(page)


def test_notebook_08_widgets_in_chromium(tmp_path) -> None:
    seen = drive_notebook(tmp_path)
    kernel = seen["kernel"]

    # PushT: the env got the pointer's place as its target
    x, y = seen["pusht_pointer"]
    status = seen["pusht_status"]  # the kernel's status, sent with the frame it drew
    assert status["driver"] == "human" and status["step"] > 10, status
    assert status["action"] == pytest.approx([2 * x - 1, 2 * y - 1], abs=0.03), status
    for fx, fy in seen["pusht_targets"]:  # every place the pointer stopped at was a target the person gave the env
        assert any(abs(a[0] - (2 * fx - 1)) < 0.03 and abs(a[1] - (2 * fy - 1)) < 0.03 for a in kernel["pusht"]["taken"])

    # ObstacleAvoid: the recorded episode holds the keys' actions, in order: (nothing yet,) up, up + right, right
    ep = kernel["obstacle"]["episodes"][0]
    acts = [tuple(a) for a in ep["act"]]
    runs = [a for i, a in enumerate(acts) if i == 0 or a != acts[i - 1]]
    runs = runs[1:] if runs[0] == (0.0, 0.0) else runs  # the steps between Enter and the first key
    assert runs in ([(0.0, 1.0), (1.0, 1.0), (1.0, 0.0)], [(0.0, 1.0), (1.0, 1.0)]), runs
    assert 2 <= acts.count((0.0, 1.0)) <= 12, acts  # about half a second at 10 steps a second
    assert 8 <= acts.count((1.0, 1.0)) <= 30, acts  # about a second and a half (the page and the kernel share 2 cores)
    assert all(ep["human"]) and ep["end_reason"] in ("collision", "goal", "time_limit")
    md = kernel["obstacle"]["dataset"]
    assert md["styles"] == ["human"] and md["demonstrators"] == "human" and md["modes"] == [ep["mode"]]

    # Highway: the takeover is recorded as driven by the person, with the left arrow's action; the rest the learner's
    ep = kernel["again"]["episodes"][0]
    human = ep["human"]
    n_human = sum(human)
    assert ep["n_interventions"] == 1 and 0.5 * ASKED_FPS <= n_human <= 1.6 * ASKED_FPS, (n_human, ep["n_interventions"])
    first = human.index(True)
    assert first >= 0.5 * ASKED_FPS and not any(human[:first])  # the learner drove first
    taken = [tuple(a) for a, h in zip(ep["act"], human) if h]
    # space alone (straight on) for the moments before the left arrow is down and after it is up, half left
    # between: one run of each, in that order (how many steps each edge takes is the loaded machine's to set)
    runs = [a for i, a in enumerate(taken) if i == 0 or a != taken[i - 1]]
    assert runs in ([(0.5, 0.0)], [(0.0, 0.0), (0.5, 0.0)], [(0.5, 0.0), (0.0, 0.0)],
                    [(0.0, 0.0), (0.5, 0.0), (0.0, 0.0)]), runs
    assert taken.count((0.5, 0.0)) >= 0.5 * ASKED_FPS and taken.count((0.5, 0.0)) > taken.count((0.0, 0.0)), taken
    assert any(tuple(a) != (0.5, 0.0) for a, h in zip(ep["act"], human) if not h)  # the learner's own actions

    # frame rates: the env's own 10 / s for ObstacleAvoid, 30 / s asked of PushT and the Highway
    rates = _rates(seen)
    load = os.getloadavg()[0]
    for r in rates:
        r["load"] = round(load, 2)
    FPS_RESULT.parent.mkdir(parents=True, exist_ok=True)
    FPS_RESULT.write_text(json.dumps(rates, indent=1))
    print(f"browser frame rates (load average {load:.1f} on {os.cpu_count()} cores): {rates}")
    if load < (os.cpu_count() or 1):  # on a machine that other jobs saturate, the rate is theirs to set
        assert seen["obstacle_fps"] >= 8.0, rates  # the env's own rate, 10 a second
        assert min(seen["pusht_fps"], seen["highway_fps"]) >= 20.0, rates


def measure_browser_fps(out: Path = FPS_RESULT) -> list[dict]:
    """For benchmarks/teleop.py --browser: run the browser session once and write the frame rates."""
    import tempfile

    reason = lab.missing()
    if reason:
        print(f"browser frame rate not measured: {reason}")
        return []
    with tempfile.TemporaryDirectory() as tmp:
        seen = drive_notebook(Path(tmp), screenshots=None)
    rates = _rates(seen)
    for r in rates:
        r["load"] = round(os.getloadavg()[0], 2)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(rates, indent=1))
    return rates
