"""Be the demonstrator: drive the kit's envs yourself in JupyterLab, and take over from a learner.

Notebook 08's teleoperation, in two floors:

* plain classes that need no browser, and that the tests drive step by step:

  - :class:`InputState`: what the person is doing right now (keys held, the
    pointer's position on the picture, the mouse button);
  - :class:`KeyboardControls` (ObstacleAvoid, the Highway) and
    :class:`PointerControls` (PushT: the pointer is the disk's target, as in
    gym-pusht) map it to the env's action, and say whether the person is
    taking over (``takeover``);
  - :class:`HumanExpert`: the person as the *expert* of
    :func:`course_il.interactive.drive` and of notebook 06's ``hg_dagger``:
    ``should_intervene(obs, info)`` is "the person holds the takeover key or
    the mouse button", ``act(obs)`` is their action, ``label(obs)`` gives back
    the action they took in each state they drove (HG-DAgger labels only
    those);
  - :class:`TeleopSession`: one env, a recorder of episodes (each a
    :class:`course_il.interactive.Drive`, so who drove each step is recorded
    exactly as for the scripted expert's interventions), start / pause /
    reset / discard, the live status (episode counter, coverage or success,
    mode, who drives) and :meth:`TeleopSession.dataset`, a
    :class:`course_il.data.Dataset` with ``style="human"`` and the mode the
    env tracked.

* :class:`TeleopWidget` (``anywidget``; the ``teleop`` extra), which shows a
  session in a notebook: a canvas with the env's frames, the buttons and the
  status line; keys and the mouse go to :class:`InputState`. Episodes run in a
  kernel thread at the env's own rate (``render_fps``, 10 steps a second), so
  the kernel stays free to receive the keys while the person drives.

Why anywidget: one pip package (with its JupyterLab 4 extension prebuilt in
the wheel, no build step and no second package for events), a canvas and
key/mouse handlers in about 130 lines of plain JavaScript, and binary frames
(raw RGB bytes, drawn with ``putImageData``) sent as message buffers: the loop
reaches well over 20 frames a second in the kernel and in Chromium
(``benchmarks/teleop.py``).
"""

from __future__ import annotations

import threading
import time
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import gymnasium as gym
import numpy as np

from course_il.data import Dataset
from course_il.experts.base import Demonstrators
from course_il.interactive import Drive, drive
from course_il.rollout import episode_seed, resolve_env_id

HUMAN = "human"
"""The style of every episode a person drove."""

# ------------------------------------------------------------------ input and controls


@dataclass
class InputState:
    """What the person does now.

    Attributes:
        keys: the keys held, by their JavaScript ``KeyboardEvent.key`` names
            (``"ArrowLeft"``, ``" "`` for the space bar, ``"a"``).
        pointer: the pointer on the picture as fractions ``(x, y)`` of its
            width and height (0, 0 the top left), or None when it is off the picture.
        pressed: the mouse button is down on the picture.
    """

    keys: set[str] = field(default_factory=set)
    pointer: tuple[float, float] | None = None
    pressed: bool = False

    def clear(self) -> None:
        self.keys.clear()
        self.pointer, self.pressed = None, False


def _norm_key(key: str) -> str:
    return key.lower() if len(key) == 1 else key


@dataclass(frozen=True)
class KeyboardControls:
    """Held keys -> a continuous action: each key adds its vector, the sum is clipped to [-1, 1].

    ``bindings`` maps a key name to its contribution (D,); ``takeover_keys``
    are keys that take over without moving (the space bar: "I drive, straight
    on"). Any bound key held takes over too. With nothing held the action is
    ``idle`` (default zeros: ObstacleAvoid stands still, the Highway car
    coasts straight on).
    """

    bindings: dict[str, tuple[float, ...]]
    takeover_keys: tuple[str, ...] = (" ",)
    idle: tuple[float, ...] | None = None
    help: str = ""

    def action(self, inputs: InputState, obs: np.ndarray) -> np.ndarray:
        dim = len(next(iter(self.bindings.values())))
        act = np.zeros(dim) if self.idle is None else np.asarray(self.idle, dtype=np.float64).copy()
        held = {_norm_key(k) for k in inputs.keys}
        for key, vec in self.bindings.items():
            if _norm_key(key) in held:
                act += np.asarray(vec, dtype=np.float64)
        return np.clip(act, -1.0, 1.0).astype(np.float32)

    def takeover(self, inputs: InputState) -> bool:
        held = {_norm_key(k) for k in inputs.keys}
        return any(_norm_key(k) in held for k in (*self.bindings, *self.takeover_keys))


@dataclass(frozen=True)
class PointerControls:
    """PushT: the pointer is the disk's target, ``action = 2 * pointer - 1`` (gym-pusht's mouse teleop).

    Off the picture, the target is where the disk is (``obs[:2]``), so it
    stays. Pressing the mouse button takes over from a learner.
    """

    help: str = "move the mouse over the table: the blue disk follows the pointer; hold the button to take over"

    def action(self, inputs: InputState, obs: np.ndarray) -> np.ndarray:
        if inputs.pointer is None:
            return np.clip(np.asarray(obs[:2], dtype=np.float32), -1.0, 1.0)
        x, y = inputs.pointer
        return np.clip(np.array([2.0 * x - 1.0, 2.0 * y - 1.0], dtype=np.float32), -1.0, 1.0)

    def takeover(self, inputs: InputState) -> bool:
        return bool(inputs.pressed)


ARROWS_AND_WASD = {"ArrowUp": "w", "ArrowDown": "s", "ArrowLeft": "a", "ArrowRight": "d"}


def _with_wasd(bindings: dict[str, tuple[float, ...]]) -> dict[str, tuple[float, ...]]:
    out = dict(bindings)
    for arrow, letter in ARROWS_AND_WASD.items():
        if arrow in bindings:
            out[letter] = bindings[arrow]
    return out


CONTROLS: dict[str, KeyboardControls | PointerControls] = {
    # velocity (vx, vy): right is forward along the course, up is the left-hand side (+y)
    "course_il/ObstacleAvoid-v0": KeyboardControls(
        _with_wasd({"ArrowRight": (1.0, 0.0), "ArrowLeft": (-1.0, 0.0), "ArrowUp": (0.0, 1.0), "ArrowDown": (0.0, -1.0)}),
        help="arrow keys (or WASD) move the disk: right is forward, up and down pass an obstacle on its left or "
             "right; hold the space bar to take over without moving"),
    # (steering, acceleration): half lock per key, so a lane change takes about a second of holding
    "course_il/Highway-v0": KeyboardControls(
        _with_wasd({"ArrowLeft": (0.5, 0.0), "ArrowRight": (-0.5, 0.0), "ArrowUp": (0.0, 1.0), "ArrowDown": (0.0, -1.0)}),
        help="left / right steer (half lock), up accelerates, down brakes (or WASD); with no key the car coasts "
             "straight on; hold the space bar to take over without steering"),
    "course_il/PushT-v0": PointerControls(),
}


def controls_for(env_id: str) -> KeyboardControls | PointerControls:
    """The controls of ``env_id`` (ObstacleAvoid, Highway: keyboard; PushT: the pointer)."""
    env_id = resolve_env_id(env_id)
    if env_id not in CONTROLS:
        raise ValueError(f"no teleoperation controls for {env_id}: drive one of {', '.join(CONTROLS)}")
    return CONTROLS[env_id]


# ------------------------------------------------------------------ the person as an expert


class EpisodeAborted(Exception):
    """Raised inside an episode when the person presses reset or the session stops."""


class HumanExpert:
    """The person at a :class:`TeleopSession`, as the expert of ``drive`` / ``hg_dagger``.

    * ``should_intervene(obs, info)``: shows the frame, waits for the env's
      next tick, and returns True while the person takes over (the takeover
      key or a bound key held; PushT: the mouse button). Pass it as
      ``hg_dagger``'s ``should_intervene``.
    * ``act(obs)``: the person's action now; it is remembered with its state.
    * ``label(obs (B, O) or (O,))``: the action the person took in each of
      those states. Only states the person drove have one: HG-DAgger asks for
      exactly those; any other state raises ``ValueError``.
    """

    style = HUMAN

    def __init__(self, session: TeleopSession) -> None:
        self.session = session
        self._taken: dict[bytes, np.ndarray] = {}

    def reset(self, seed: int | None = None) -> None:
        self.session._begin_episode(seed)

    def should_intervene(self, obs: np.ndarray, info: dict) -> bool:
        self.session._tick(obs, info)
        return self.session.controls.takeover(self.session.inputs)

    def act(self, obs: np.ndarray) -> np.ndarray:
        a = self.session.controls.action(self.session.inputs, obs)
        self._taken[np.asarray(obs, dtype=np.float32).tobytes()] = a
        self.session._human_step(a)
        return a

    def label(self, obs: np.ndarray) -> np.ndarray:
        obs = np.asarray(obs, dtype=np.float32)
        rows = obs[None] if obs.ndim == 1 else obs
        out = []
        for i, row in enumerate(rows):
            a = self._taken.get(row.tobytes())
            if a is None:
                raise ValueError(
                    f"the person did not drive in state {i} of the {len(rows)} asked about ({np.round(row, 3)}): "
                    f"a human expert labels only the states they drove (HG-DAgger's intervention segments)"
                )
            out.append(a)
        return np.stack(out)[0] if obs.ndim == 1 else np.stack(out)

    @property
    def n_labels(self) -> int:
        """States the person drove (and can label)."""
        return len(self._taken)


class _Watched:
    """A learner whose every action the session sees (for the status line)."""

    def __init__(self, agent: Any, session: TeleopSession) -> None:
        self.agent, self.session = agent, session

    def reset(self, seed: int | None = None) -> None:
        if callable(getattr(self.agent, "reset", None)):
            self.agent.reset(seed)

    def act(self, obs: np.ndarray) -> Any:
        a = self.agent.act(obs)
        self.session.last_action = np.asarray(a)
        return a


class _HumanAgent:
    """The person as the driver of a whole episode (no learner): ``drive``'s learner never acts."""

    def __init__(self, human: HumanExpert) -> None:
        self.human = human

    def act(self, obs: np.ndarray) -> np.ndarray:  # only reached if should_intervene said no
        return self.human.act(obs)


# ------------------------------------------------------------------ a session


def _live_value(env_id: str, info: dict) -> tuple[str, float | None]:
    if env_id == "course_il/PushT-v0":
        return "coverage", float(info.get("coverage", 0.0))
    return "success", None


class TeleopSession:
    """One env driven by a person, optionally with a learner that the person can take over from.

    Args:
        env_id: ObstacleAvoid, Highway or PushT (short or full id).
        learner: None (the person drives every step) or a policy network /
            an agent with ``act(obs)``: it drives unless the person takes over.
        seed: episode ``k`` (every started episode, also discarded ones)
            starts from ``episode_seed(seed, k)``.
        fps: steps (and frames) per second; default the env's ``render_fps``.
            ``None``: no waiting (tests, benchmarks).
        on_frame: ``on_frame(session, obs, info)`` before each step is decided
            (the widget sends the frame; a test sets the inputs).
        autostart: begin each episode at once (tests); otherwise an episode
            waits for :meth:`start` (the Start button, or Enter).

    Every finished episode is a :class:`course_il.interactive.Drive` in
    :attr:`drives` (``expert_drove`` is True where the person drove).
    """

    def __init__(self, env_id: str, learner: Any = None, seed: int = 0, fps: float | None | str = "env",
                 on_frame: Callable[[TeleopSession, np.ndarray, dict], None] | None = None,
                 autostart: bool = False, env_kwargs: dict | None = None) -> None:
        self.env_id = resolve_env_id(env_id)
        self.controls = controls_for(self.env_id)
        self.env = gym.make(self.env_id, render_mode="rgb_array", **(env_kwargs or {}))
        self.fps = float(self.env.metadata["render_fps"]) if fps == "env" else (None if fps is None else float(fps))
        self.learner = learner
        self.seed = int(seed)
        self.on_frame = on_frame
        self.autostart = autostart
        self.inputs = InputState()
        self.human = HumanExpert(self)
        self.drives: list[Drive] = []
        self.n_started = 0
        self.n_begun = 0  # episodes begun, also by an hg_dagger run outside run_episode
        self.state = "ready"  # ready (waiting for start), running, paused, stopped
        self._abort = False
        self._cond = threading.Condition()
        self.step = 0
        self.n_human_steps = 0
        self.last_action: np.ndarray | None = None
        self.driver: str | None = None
        self.info: dict = {}
        self.message = ""
        self._next_t = 0.0
        self._tick_times: deque[float] = deque(maxlen=31)  # when the last steps were taken: the achieved rate

    # ------------------------------------------------------------ controls a person uses

    def start(self) -> None:
        """Begin the waiting episode, or go on after a pause."""
        with self._cond:
            if self.state in ("ready", "paused"):
                self.state = "running"
                self._next_t = time.perf_counter()
            self._cond.notify_all()

    def pause(self) -> None:
        with self._cond:
            if self.state == "running":
                self.state = "paused"
            self._cond.notify_all()

    def reset(self) -> None:
        """Abandon the episode being driven (it is not recorded); the next one waits for start."""
        with self._cond:
            self._abort = True
            self._cond.notify_all()

    def stop(self) -> None:
        """End the episode loop (the widget's thread ends)."""
        with self._cond:
            self._abort = True
            self.state = "stopped"
            self._cond.notify_all()

    def discard(self) -> Drive | None:
        """Drop the last recorded episode (a bad run); returns it, or None if there was none."""
        return self.drives.pop() if self.drives else None

    # ------------------------------------------------------------ episodes

    def run_episode(self) -> Drive:
        """Drive one episode (blocks until it ends; the person can reset it) and record it."""
        seed = episode_seed(self.seed, self.n_started)
        self.n_started += 1
        if self.learner is None:  # the person drives every step: should_intervene always says yes
            learner, gate = _HumanAgent(self.human), (lambda obs, info: self.human.should_intervene(obs, info) or True)
        else:
            from course_il.interactive import _as_agent

            learner, gate = _Watched(_as_agent(self.learner, seed), self), self.human.should_intervene
        d = drive(self.env, learner, self.human, seed, should_intervene=gate)
        d.trajectory.style = HUMAN
        self.drives.append(d)
        with self._cond:
            if self.state == "running":
                self.state = "ready"
        self.message = (f"episode {len(self.drives)} recorded: {d.trajectory.end_reason}, mode {d.trajectory.mode}"
                        + (f", you drove {d.n_expert_steps} of {len(d.trajectory)} steps" if self.learner is not None else ""))
        return d

    def run(self, n_episodes: int | None = None) -> None:
        """Episodes until ``n_episodes`` are recorded (None: until :meth:`stop`). A reset episode is dropped."""
        while self.state != "stopped" and (n_episodes is None or len(self.drives) < n_episodes):
            try:
                self.run_episode()
            except EpisodeAborted:
                with self._cond:
                    self._abort = False
                    if self.state != "stopped":
                        self.state = "ready"
                self.message = "episode reset: not recorded"

    def _begin_episode(self, seed: int | None) -> None:
        """Called by ``drive`` (through ``HumanExpert.reset``) at each episode's start: after an episode that
        was driven, the next one waits for start (a start pressed before the first one counts for it)."""
        with self._cond:
            if self.state != "stopped" and self.step > 0:
                self.state = "ready"
        self.step = 0
        self.n_human_steps = 0
        self.n_begun += 1
        self.driver = None

    def _tick(self, obs: np.ndarray, info: dict) -> None:
        """Between two steps: show the frame, wait for start / the next tick, honour pause and reset."""
        self.info = info
        if self.on_frame is not None:
            self.on_frame(self, obs, info)
        with self._cond:
            while True:
                if self._abort or self.state == "stopped":
                    raise EpisodeAborted("the episode was reset")
                if self.state == "running" or (self.autostart and self.state == "ready"):
                    self.state = "running"
                    break
                self._cond.wait(0.1)
        if self.fps is not None:
            now = time.perf_counter()
            self._next_t = max(self._next_t + 1.0 / self.fps, now - 0.5 / self.fps)
            if self._next_t > now:
                time.sleep(self._next_t - now)
        self.step += 1
        self.driver = "learner"
        self._tick_times.append(time.perf_counter())

    def _human_step(self, action: np.ndarray) -> None:
        self.driver = HUMAN
        self.n_human_steps += 1
        self.last_action = action

    # ------------------------------------------------------------ what was recorded

    @property
    def n_episodes(self) -> int:
        return len(self.drives)

    def dataset(self, human_only: bool = False) -> Dataset:
        """The recorded episodes as a :class:`Dataset`, with the metadata of collected demonstrations
        (``demonstrators="human"``, per episode its seed, ``style="human"``, the mode the env tracked,
        success, end reason). ``human_only``: only the steps the person drove (a takeover's segments),
        each run of them an episode of its own."""
        if not self.drives:
            raise ValueError("no episode recorded yet: press Start (or Enter) and drive one to the end")
        demos = Demonstrators({HUMAN: 1.0})
        if not human_only:
            return Dataset.from_trajectories([d.trajectory for d in self.drives], self.env_id, demos, self.seed,
                                             source="teleop", learner=self.learner is not None)
        from course_il.interactive import make_dataset

        obs, act, lengths, keep = [], [], [], []
        for k, d in enumerate(self.drives):
            mask = d.expert_drove
            if mask.any():
                obs.append(d.trajectory.obs[mask])
                act.append(d.trajectory.act[mask])
                lengths.append(int(mask.sum()))
                keep.append(k)
        if not obs:
            raise ValueError("the person never took over in the recorded episodes: hold the takeover key "
                             "(or the mouse button) while the learner drives")
        pick = [self.drives[k] for k in keep]
        return make_dataset(np.concatenate(obs), np.concatenate(act), self.env_id, lengths,
                            demonstrators=HUMAN, demonstrator_weights={HUMAN: 1.0}, seed=self.seed,
                            episode_seeds=[d.trajectory.seed for d in pick], styles=[HUMAN] * len(pick),
                            modes=[d.trajectory.mode for d in pick], successes=[d.trajectory.success for d in pick],
                            end_reasons=[d.trajectory.end_reason for d in pick], source="teleop takeovers")

    @property
    def steps_per_second(self) -> float | None:
        """The rate of the last 30 steps (None before two steps, or after a pause of more than a second)."""
        t = self._tick_times
        if len(t) < 2 or time.perf_counter() - t[-1] > 1.0:
            return None
        return (len(t) - 1) / (t[-1] - t[0])

    def status(self) -> dict:
        """The live status line's data: episode counter, step, who drives, coverage / success, mode."""
        name, value = _live_value(self.env_id, self.info)
        last = self.drives[-1].trajectory if self.drives else None
        successes = [d.trajectory.success for d in self.drives]
        return {
            "state": self.state, "episodes": len(self.drives), "begun": self.n_begun, "step": self.step,
            "driver": self.driver,
            "mode": self.info.get("mode"), name: value,
            "success_rate": float(np.mean(successes)) if successes else None,
            "last": None if last is None else {"success": last.success, "mode": last.mode, "end_reason": last.end_reason},
            "human_steps": self.n_human_steps,
            "steps_per_second": None if self.steps_per_second is None else round(self.steps_per_second, 1),
            "action": None if self.last_action is None else [round(float(x), 3) for x in np.atleast_1d(self.last_action)],
            "message": self.message,
        }

    def status_text(self) -> str:
        s = self.status()
        live = (f"coverage {s['coverage']:.2f}" if s.get("coverage") is not None else
                f"success {s['success_rate']:.0%}" if s["success_rate"] is not None else "success -")
        return (f"{s['state']} · episodes {s['episodes']} · step {s['step']} · {live} · mode {s['mode']}"
                + (f" · {s['driver']} drives" if s["driver"] else "") + (f" · {s['message']}" if s["message"] else ""))


def shrink_frame(frame: np.ndarray, factor: int = 1) -> np.ndarray:
    """(H, W, 3) uint8 -> (H // f, W // f, 3) uint8, each pixel the mean of an f x f block (C-contiguous).

    The widget sends frames as raw RGB bytes: drawing them in the browser needs
    no image decoding (a JPEG costs a busy JupyterLab page 20-90 ms, which caps
    it near 11 frames a second on these machines; raw bytes draw in under 1 ms).
    """
    if factor == 1:
        return np.ascontiguousarray(frame)
    h, w = (frame.shape[0] // factor) * factor, (frame.shape[1] // factor) * factor
    total = np.zeros((h // factor, w // factor, frame.shape[2]), dtype=np.uint16)
    for dy in range(factor):  # f * f strided views added up: 10x faster than a reshape and sum
        for dx in range(factor):
            total += frame[dy:h:factor, dx:w:factor]
    return (total // (factor * factor)).astype(np.uint8)



# ------------------------------------------------------------------ the widget (anywidget)

_ESM = r"""
function render({ model, el }) {
  const root = document.createElement("div");
  root.className = "course-il-teleop";
  // JupyterLab's shortcuts (arrows move between cells, space scrolls) stay away from the canvas
  root.setAttribute("data-lm-suppress-shortcuts", "true");
  const canvas = document.createElement("canvas");
  canvas.width = model.get("frame_width");
  canvas.height = model.get("frame_height");
  canvas.style.width = model.get("css_width") + "px";
  canvas.tabIndex = 0;
  canvas.className = "teleop-canvas";
  const bar = document.createElement("div");
  bar.className = "teleop-bar";
  for (const name of ["start", "pause", "reset", "discard"]) {
    const b = document.createElement("button");
    b.textContent = name[0].toUpperCase() + name.slice(1);
    b.className = "teleop-" + name;
    b.addEventListener("click", () => { model.send({ type: "button", name }); canvas.focus(); });
    bar.appendChild(b);
  }
  const status = document.createElement("div");
  status.className = "teleop-status";
  status.textContent = model.get("status");
  const help = document.createElement("div");
  help.className = "teleop-help";
  help.textContent = model.get("help") + " · click the picture first; Enter starts an episode";
  root.append(canvas, bar, status, help);
  el.appendChild(root);
  const ctx = canvas.getContext("2d");

  // frames drawn per second, over windows of a second while frames flow (a pause between episodes restarts it)
  let frames = 0, t0 = performance.now(), last = 0, image = null, runFrames = 0, runStart = 0;
  const draw = (msg, buf) => {
    // raw RGB rows (H, W, 3), drawn with putImageData: no image decoding, which costs a busy page 20-90 ms
    const src = new Uint8Array(buf.buffer, buf.byteOffset, buf.byteLength);
    if (canvas.width !== msg.w || canvas.height !== msg.h) { canvas.width = msg.w; canvas.height = msg.h; image = null; }
    if (image === null) image = ctx.createImageData(msg.w, msg.h);
    const dst = image.data;
    for (let i = 0, j = 0; i < src.length; i += 3, j += 4) {
      dst[j] = src[i]; dst[j + 1] = src[i + 1]; dst[j + 2] = src[i + 2]; dst[j + 3] = 255;
    }
    ctx.putImageData(image, 0, 0);
    const now = performance.now();
    if (now - last > 500) { frames = 0; t0 = now; runFrames = 0; runStart = now; }
    last = now;
    frames += 1;
    runFrames += 1;
    // the mean rate since frames began to flow: what a burst of delayed frames cannot inflate
    if (now - runStart >= 1000) root.dataset.runFps = ((1000 * (runFrames - 1)) / (now - runStart)).toFixed(1);
    if (now - t0 >= 1000) {
      const fps = (1000 * (frames - 1)) / (now - t0);
      root.dataset.fps = fps.toFixed(1);
      model.send({ type: "fps", value: fps });
      frames = 1; t0 = now;
    }
  };
  model.on("msg:custom", (msg, buffers) => {
    if (msg.status !== undefined) {
      status.textContent = msg.status;
      root.dataset.status = JSON.stringify(msg.state);
    }
    if (msg.type === "frame" && buffers.length) {
      root.dataset.frames = String(Number(root.dataset.frames || 0) + 1);
      draw(msg, buffers[0]);
    }
  });

  const keys = new Set();
  const sendKeys = () => model.send({ type: "keys", keys: [...keys] });
  canvas.addEventListener("keydown", (e) => {
    e.preventDefault(); e.stopPropagation();
    if (e.repeat) return;
    if (e.key === "Enter") { model.send({ type: "button", name: "start" }); return; }
    keys.add(e.key); sendKeys();
  });
  canvas.addEventListener("keyup", (e) => {
    e.preventDefault(); e.stopPropagation();
    keys.delete(e.key); sendKeys();
  });
  canvas.addEventListener("blur", () => { if (keys.size) { keys.clear(); sendKeys(); } });

  let pending = null;
  const sendPointer = () => { model.send(pending); pending = null; };
  const pointer = (e, inside) => {
    const r = canvas.getBoundingClientRect();
    pending = inside
      ? { type: "pointer", x: (e.clientX - r.left) / r.width, y: (e.clientY - r.top) / r.height, pressed: (e.buttons & 1) === 1 }
      : { type: "pointer", x: null, y: null, pressed: false };
    requestAnimationFrame(() => { if (pending) sendPointer(); });  // at most one message a frame
  };
  canvas.addEventListener("pointermove", (e) => pointer(e, true));
  canvas.addEventListener("pointerdown", (e) => { canvas.focus(); pointer(e, true); });
  canvas.addEventListener("pointerup", (e) => pointer(e, true));
  canvas.addEventListener("pointerleave", (e) => pointer(e, false));
  canvas.addEventListener("contextmenu", (e) => e.preventDefault());
  model.on("change:status", () => { status.textContent = model.get("status"); });
  model.send({ type: "ready" });  // a frame sent before this view existed was lost: ask for the current one
}
export default { render };
"""

_CSS = """
.course-il-teleop { font-family: var(--jp-ui-font-family, sans-serif); font-size: 13px; }
.course-il-teleop .teleop-canvas { border: 1px solid #999; display: block; max-width: 100%; height: auto; outline: none; }
.course-il-teleop .teleop-canvas:focus { border-color: #1976d2; box-shadow: 0 0 0 2px #90caf9; }
.course-il-teleop .teleop-bar { margin: 4px 0; display: flex; gap: 4px; }
.course-il-teleop .teleop-status { font-family: var(--jp-code-font-family, monospace); margin: 2px 0; }
.course-il-teleop .teleop-help { color: #666; }
"""


def _widget_class() -> type:
    try:
        import anywidget
        import traitlets
    except ImportError as exc:
        raise ImportError("the teleoperation widget needs anywidget: pip install 'course_il[teleop]'") from exc

    class TeleopWidget(anywidget.AnyWidget):
        """A :class:`TeleopSession` in the notebook: the env's frames on a canvas, Start / Pause / Reset /
        Discard, the status line (episode counter, coverage or success, mode, who drives).

        ``TeleopWidget("ObstacleAvoid")`` records episodes the person drives, one per Start (or Enter);
        ``TeleopWidget("Highway", learner=policy)`` lets the learner drive and the person take over;
        ``record=False`` runs no episode loop: :meth:`run_in_background` runs a function of its own
        (notebook 06's ``hg_dagger`` with ``self.human`` as the expert) in the kernel thread instead.
        ``fps`` defaults to the env's rate (``render_fps``).
        """

        _esm = _ESM
        _css = _CSS
        frame_width = traitlets.Int(0).tag(sync=True)
        frame_height = traitlets.Int(0).tag(sync=True)
        css_width = traitlets.Int(0).tag(sync=True)
        help = traitlets.Unicode("").tag(sync=True)
        status = traitlets.Unicode("").tag(sync=True)

        def __init__(self, env_id: str, learner: Any = None, seed: int = 0, fps: float | None | str = "env",
                     record: bool = True, css_width: int | None = None, **kwargs: Any) -> None:
            session = TeleopSession(env_id, learner=learner, seed=seed, fps=fps, on_frame=self._send_frame)
            session.env.reset(seed=episode_seed(seed, 0))
            h, w = session.env.render().shape[:2]
            # PushT's 512 x 512 table is sent at 256 x 256 and shown at 512: a quarter of the bytes
            shrink = 2 if min(h, w) >= 400 else 1
            scale = 2.0 if h < 200 and w < 1000 else 1.0  # ObstacleAvoid and the Highway are strips: show them larger
            super().__init__(frame_width=w // shrink, frame_height=h // shrink, css_width=int(css_width or w * scale),
                             help=session.controls.help, status=session.status_text(), **kwargs)
            self.session = session
            self.shrink = shrink
            self.browser_fps: float | None = None
            self.n_frames_sent = 0
            self.result: Any = None
            self.error: BaseException | None = None
            self._thread: threading.Thread | None = None
            self.on_msg(self._on_msg)
            if record:
                self._spawn(self.session.run)

        # -------------------------------------------------------- kernel side

        @property
        def human(self) -> HumanExpert:
            return self.session.human

        @property
        def env(self) -> gym.Env:
            return self.session.env

        @property
        def drives(self) -> list[Drive]:
            return self.session.drives

        @property
        def n_episodes(self) -> int:
            return self.session.n_episodes

        def dataset(self, human_only: bool = False) -> Dataset:
            return self.session.dataset(human_only=human_only)

        @property
        def running(self) -> bool:
            return self._thread is not None and self._thread.is_alive()

        def _spawn(self, fn: Callable[[], Any]) -> None:
            if self.running:
                raise RuntimeError("this widget's loop is still running: stop() it first")

            def main() -> None:
                try:
                    self.result = fn()
                except EpisodeAborted:  # Reset or stop() inside a run of run_in_background: the run is over
                    if self.session.state != "stopped":
                        self.error = RuntimeError("the run was reset before it ended: run the cell that starts it again")
                        self.session.message = "run ended by Reset: run its cell again"
                        self._send_status()
                except BaseException as exc:  # shown in the status line and kept for the next cell to raise
                    self.error = exc
                    self.session.message = f"stopped by {type(exc).__name__}: {exc}"
                    self._send_status()

            self._thread = threading.Thread(target=main, name="course_il-teleop", daemon=True)
            self._thread.start()

        def run_in_background(self, fn: Callable[[], Any]) -> None:
            """Run ``fn()`` in the widget's thread (the kernel stays free for the keys); its return value
            lands in :attr:`result`, an exception in :attr:`error`."""
            self.result, self.error = None, None
            self._spawn(fn)

        def stop(self, timeout: float = 5.0) -> None:
            """End the episode loop (an episode being driven is not recorded) and wait for the thread."""
            self.session.stop()
            if self._thread is not None:
                self._thread.join(timeout)

        def close(self) -> None:
            """Stop the loop, then close the widget (``Widget.close_all()`` and a re-run cell's old widget)."""
            self.stop(timeout=1.0)
            super().close()

        def _send_status(self) -> None:
            self.send({"type": "status", "status": self.session.status_text(), "state": self.session.status()})

        def _send_frame(self, session: TeleopSession, obs: np.ndarray, info: dict) -> None:
            frame = shrink_frame(session.env.render(), self.shrink)
            h, w = frame.shape[:2]
            self.send({"type": "frame", "w": w, "h": h, "status": session.status_text(), "state": session.status()},
                      buffers=[frame.tobytes()])
            self.n_frames_sent += 1

        def _on_msg(self, _widget: Any, content: dict, buffers: list) -> None:
            kind = content.get("type")
            inputs = self.session.inputs
            if kind == "keys":
                inputs.keys = {str(k) for k in content.get("keys", [])}  # replaced, never mutated: the loop reads it
            elif kind == "pointer":
                x, y = content.get("x"), content.get("y")
                inputs.pointer = None if x is None or y is None else (float(x), float(y))
                inputs.pressed = bool(content.get("pressed"))
            elif kind == "button":
                name = content.get("name")
                if name == "discard":
                    gone = self.session.discard()
                    self.session.message = "last episode discarded" if gone else "nothing to discard"
                elif name in ("start", "pause", "reset"):
                    getattr(self.session, name)()
                self._send_status()
            elif kind == "fps":
                self.browser_fps = float(content.get("value", 0.0))
            elif kind == "ready" and self.session.state != "running" and self.session.info:
                # a new view: the picture the episode waits on (the env is not stepping, so it can render here)
                self._send_frame(self.session, None, self.session.info)

    return TeleopWidget


class MissingWidget:
    """Stands in for :class:`TeleopWidget` where anywidget (the ``teleop`` extra) is not installed: it records
    nothing and says so, so that notebook 08 still runs on the scripted experts."""

    def __init__(self, env_id: str, *args: Any, **kwargs: Any) -> None:
        self.env_id = resolve_env_id(env_id)
        self.drives: list[Drive] = []
        self.n_episodes = 0

    def __repr__(self) -> str:
        return f"(no {self.env_id} widget here: it needs anywidget, pip install 'course_il[teleop]')"

    def dataset(self, human_only: bool = False) -> Dataset:
        raise ImportError(repr(self))


def __getattr__(name: str) -> Any:
    if name == "TeleopWidget":  # built on first use: anywidget is the optional teleop extra
        cls = _widget_class()
        globals()["TeleopWidget"] = cls
        return cls
    raise AttributeError(f"module 'course_il.teleop' has no attribute {name!r}")


__all__ = ["CONTROLS", "HUMAN", "EpisodeAborted", "HumanExpert", "InputState", "KeyboardControls",
           "MissingWidget", "PointerControls", "TeleopSession", "TeleopWidget", "controls_for", "shrink_frame"]
