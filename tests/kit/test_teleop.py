"""The teleoperation logic (course_il.teleop) without a browser: action mapping, recording, takeover, HG-DAgger."""

from __future__ import annotations

import threading
import time
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

from course_il.experts import make_expert
from course_il.rollout import FnAgent, episode_seed, rollout
from course_il.teleop import (CONTROLS, HUMAN, EpisodeAborted, InputState, KeyboardControls, PointerControls,
                              TeleopSession, controls_for, shrink_frame)

OBSTACLE, HIGHWAY, PUSHT = "course_il/ObstacleAvoid-v0", "course_il/Highway-v0", "course_il/PushT-v0"
SOLUTIONS = Path(__file__).resolve().parents[2] / "solutions"


def keys(*names: str) -> InputState:
    return InputState(keys=set(names))


# ------------------------------------------------------------------ action mapping


def test_obstacle_arrows_and_wasd_give_velocities() -> None:
    c = controls_for("ObstacleAvoid")
    obs = np.zeros(3, np.float32)
    np.testing.assert_array_equal(c.action(keys("ArrowRight"), obs), [1, 0])
    np.testing.assert_array_equal(c.action(keys("ArrowRight", "ArrowUp"), obs), [1, 1])
    np.testing.assert_array_equal(c.action(keys("d", "s"), obs), [1, -1])
    np.testing.assert_array_equal(c.action(keys("D"), obs), [1, 0])  # caps lock on
    np.testing.assert_array_equal(c.action(keys("ArrowLeft", "ArrowRight"), obs), [0, 0])  # they cancel
    np.testing.assert_array_equal(c.action(keys("ArrowRight", "d"), obs), [1, 0])  # clipped to the box
    np.testing.assert_array_equal(c.action(keys(), obs), [0, 0])
    assert c.action(keys(), obs).dtype == np.float32


def test_highway_keys_steer_and_accelerate() -> None:
    c = controls_for(HIGHWAY)
    obs = np.zeros(6, np.float32)
    np.testing.assert_array_equal(c.action(keys("ArrowLeft"), obs), [0.5, 0.0])  # +1 is full left
    np.testing.assert_array_equal(c.action(keys("ArrowRight", "ArrowUp"), obs), [-0.5, 1.0])
    np.testing.assert_array_equal(c.action(keys("ArrowDown"), obs), [0.0, -1.0])
    env = gym.make(HIGHWAY)
    assert env.action_space.contains(c.action(keys("ArrowLeft", "ArrowUp"), obs))


def test_takeover_is_a_held_key_or_the_mouse_button() -> None:
    c = controls_for(HIGHWAY)
    assert c.takeover(keys(" ")) and c.takeover(keys("ArrowLeft")) and c.takeover(keys("w"))
    assert not c.takeover(keys()) and not c.takeover(keys("x"))
    p = controls_for(PUSHT)
    assert isinstance(p, PointerControls)
    assert p.takeover(InputState(pointer=(0.5, 0.5), pressed=True))
    assert not p.takeover(InputState(pointer=(0.5, 0.5)))


def test_pusht_pointer_is_the_target() -> None:
    p = controls_for(PUSHT)
    obs = np.array([0.1, -0.2, 0, 0, 0], np.float32)
    np.testing.assert_allclose(p.action(InputState(pointer=(0.75, 0.25)), obs), [0.5, -0.5])
    np.testing.assert_allclose(p.action(InputState(pointer=(0.0, 1.0)), obs), [-1.0, 1.0])
    np.testing.assert_allclose(p.action(InputState(pointer=None), obs), [0.1, -0.2])  # off the table: stay
    np.testing.assert_allclose(p.action(InputState(pointer=(1.3, -0.1)), obs), [1.0, -1.0])  # clipped


def test_every_driven_env_has_controls_and_gridworld_has_none() -> None:
    assert set(CONTROLS) == {OBSTACLE, HIGHWAY, PUSHT}
    assert all(c.help for c in CONTROLS.values())
    with pytest.raises(ValueError, match="no teleoperation controls for course_il/GridWorld-v0"):
        controls_for("GridWorld")
    assert isinstance(controls_for(OBSTACLE), KeyboardControls)


# ------------------------------------------------------------------ recording


def expert_pointer(env_id: str, style: str, seed: int):
    """A scripted person for PushT: puts the pointer where the expert would put its target."""
    expert = make_expert(env_id, style)

    def on_frame(session: TeleopSession, obs: np.ndarray, info: dict) -> None:
        if session.step == 0:
            expert.reset(seed)
        a = np.asarray(expert.act(obs), dtype=np.float64)
        session.inputs.pointer = tuple((a + 1) / 2)

    return on_frame


def test_a_pushed_episode_is_recorded_like_a_demonstration() -> None:
    session = TeleopSession(PUSHT, seed=3, fps=None, on_frame=expert_pointer(PUSHT, "cw", episode_seed(3, 0)), autostart=True,
                            env_kwargs={"max_steps": 40, "max_episode_steps": 40})
    d = session.run_episode()
    env = gym.make(PUSHT, max_steps=40, max_episode_steps=40)
    want = rollout(env, make_expert(PUSHT, "cw"), episode_seed(3, 0))
    # the env received the pointer's targets: the same episode as the expert's own
    np.testing.assert_allclose(d.trajectory.act, want.act, atol=1e-6)
    np.testing.assert_allclose(d.trajectory.obs, want.obs, atol=1e-6)
    assert d.expert_drove.all() and d.n_interventions == 1
    ds = session.dataset()
    assert ds.metadata["styles"] == [HUMAN] and ds.metadata["demonstrators"] == "human"
    assert ds.metadata["demonstrator_weights"] == {"human": 1.0} and ds.metadata["seed"] == 3
    assert ds.metadata["episode_seeds"] == [episode_seed(3, 0)]
    assert ds.metadata["modes"] == [want.mode] and ds.metadata["end_reasons"] == [want.end_reason]
    assert ds.metadata["successes"] == [want.success] and ds.metadata["source"] == "teleop"
    live = session.status()
    assert live["episodes"] == 1 and 0.0 <= live["coverage"] <= 1.0 and live["driver"] == HUMAN


def test_held_keys_reach_the_env_step_by_step_and_the_mode_is_the_envs() -> None:
    schedule = {}

    def on_frame(session, obs, info):
        # forward, then up (the obstacle's left) from step 8 on: the env must say "left" once it is passed
        session.inputs.keys = {"ArrowRight"} if session.step < 8 else {"ArrowRight", "ArrowUp"}
        schedule[session.step] = set(session.inputs.keys)

    session = TeleopSession(OBSTACLE, fps=None, on_frame=on_frame, autostart=True,
                            env_kwargs={"max_steps": 60, "max_episode_steps": 60})
    d = session.run_episode()
    t = len(d.trajectory)
    expected = np.array([[1, 0] if i < 8 else [1, 1] for i in range(t)], np.float32)
    np.testing.assert_array_equal(d.trajectory.act, expected)
    # replaying the recorded actions from the recorded seed gives the recorded states: they are what the env got
    env = gym.make(OBSTACLE, max_steps=60, max_episode_steps=60)
    obs, info = env.reset(seed=d.trajectory.seed)
    for i in range(t):
        np.testing.assert_allclose(obs, d.trajectory.obs[i], atol=1e-6)
        obs, *_, info = env.step(d.trajectory.act[i])
    assert session.dataset().metadata["modes"] == [info["mode"]]


def test_reset_drops_the_episode_and_discard_drops_the_last() -> None:
    def on_frame(session, obs, info):
        session.inputs.keys = {"ArrowRight"}
        if session.n_begun == 1 and session.step == 5:
            session.reset()  # the person gives up on the first try

    session = TeleopSession(OBSTACLE, fps=None, on_frame=on_frame, autostart=True)
    with pytest.raises(EpisodeAborted):
        session.run_episode()
    assert session.n_episodes == 0
    session._abort = False
    session.run(n_episodes=2)
    assert session.n_episodes == 2 and session.n_started == 3
    # each episode starts from its own seed, the reset one included
    assert [d.trajectory.seed for d in session.drives] == [episode_seed(0, 1), episode_seed(0, 2)]
    gone = session.discard()
    assert gone is not None and session.n_episodes == 1 and session.dataset().n_episodes == 1
    assert session.discard() is not None and session.discard() is None
    with pytest.raises(ValueError, match="no episode recorded yet"):
        session.dataset()


def test_an_episode_waits_for_start_and_pause_holds_it() -> None:
    session = TeleopSession(OBSTACLE, fps=200.0)
    t = threading.Thread(target=session.run, kwargs={"n_episodes": 1}, daemon=True)
    t.start()
    time.sleep(0.3)
    assert session.state == "ready" and session.step == 0  # nothing moves before start
    session.start()
    time.sleep(0.2)
    session.pause()
    time.sleep(0.05)
    held = session.step
    time.sleep(0.3)
    assert session.state == "paused" and held > 0 and session.step == held
    session.start()
    time.sleep(0.2)
    assert session.step > held
    session.stop()
    t.join(2)
    assert not t.is_alive() and session.n_episodes == 0  # stopped mid-episode: not recorded


# ------------------------------------------------------------------ takeover


def test_a_takeover_is_recorded_as_human_driven() -> None:
    learner = FnAgent(lambda obs: np.array([1.0, 0.0], np.float32), name="forward")

    def on_frame(session, obs, info):
        session.inputs.keys = {"ArrowUp"} if 5 <= session.step < 9 else set()

    session = TeleopSession(OBSTACLE, learner=learner, fps=None, on_frame=on_frame, autostart=True)
    d = session.run_episode()
    drove = d.expert_drove
    assert drove[5:9].all() and not drove[:5].any() and not drove[9:].any()
    assert d.n_interventions == 1 and d.n_expert_steps == 4
    np.testing.assert_array_equal(d.trajectory.act[5:9], np.tile([0, 1], (4, 1)))  # the person's action
    np.testing.assert_array_equal(d.trajectory.act[:5], np.tile([1, 0], (5, 1)))  # the learner's
    segments = session.dataset(human_only=True)
    assert len(segments) == 4 and segments.metadata["styles"] == [HUMAN]
    np.testing.assert_array_equal(segments.obs, d.trajectory.obs[5:9])
    # the human expert labels exactly the states it drove, and no other
    np.testing.assert_array_equal(session.human.label(d.trajectory.obs[5:9]), segments.act)
    with pytest.raises(ValueError, match="did not drive in state 0 of the 1 asked about"):
        session.human.label(d.trajectory.obs[0])


def test_without_a_takeover_there_are_no_human_segments() -> None:
    learner = FnAgent(lambda obs: np.array([1.0, 0.0], np.float32))
    session = TeleopSession(OBSTACLE, learner=learner, fps=None, autostart=True)
    d = session.run_episode()
    assert not d.expert_drove.any() and session.human.n_labels == 0
    with pytest.raises(ValueError, match="never took over"):
        session.dataset(human_only=True)


@pytest.mark.requires_solutions("06_dagger")
def test_hg_dagger_runs_with_a_human_expert() -> None:
    """Notebook 06's hg_dagger, with the person (here scripted) as the safety driver on the Highway."""
    from course_il.exercises import load
    from course_il.interactive import expert_demos, make_fit, unsafe_state
    from course_il.policies import policy_for_env

    import torch

    ex = load(SOLUTIONS / "06_dagger.ipynb", ["hg_dagger"])
    patient = make_expert(HIGHWAY, "patient")
    taken: list[int] = []

    def person(session, obs, info):
        # a person who takes over when the rule of notebook 06 fires, steering back as the keys allow
        if unsafe_state(obs, info):
            a = patient.label(obs)
            session.inputs.keys = {" "} | ({"ArrowLeft"} if a[0] > 0.1 else {"ArrowRight"} if a[0] < -0.1 else set()) \
                | ({"ArrowDown"} if a[1] < -0.2 else set())
            taken.append(session.step)
        else:
            session.inputs.keys = set()

    session = TeleopSession(HIGHWAY, fps=None, on_frame=person, autostart=True,
                            env_kwargs={"max_steps": 120, "max_episode_steps": 120})
    demos = expert_demos(gym.make(HIGHWAY), patient, 1, seed=0)
    policy = policy_for_env(HIGHWAY, hidden=32, depth=2, seed=0)

    def mse(policy, obs, act):
        return torch.nn.functional.mse_loss(policy(obs), act)

    result = ex.hg_dagger(session.env, session.human, policy, make_fit(mse, n_steps=30, batch_size=64, seed=0),
                          demos, 1, 2, session.human.should_intervene, 0)
    n_human = session.human.n_labels
    assert n_human == len(taken) > 0  # the person drove, and only then
    assert result.n_expert_labels == n_human
    assert len(result.dataset) == len(demos) + n_human
    assert result.history[0]["n_interventions"] >= 1
    # the labels HG-DAgger trained on are the person's own key actions
    added = result.dataset.act[len(demos):]
    assert set(np.round(added[:, 0], 3)) <= {-0.5, 0.0, 0.5} and set(np.round(added[:, 1], 3)) <= {-1.0, 0.0}


# ------------------------------------------------------------------ the widget's kernel side


def test_widget_maps_browser_messages_to_the_session() -> None:
    pytest.importorskip("anywidget", reason="the widget needs anywidget: pip install 'course_il[teleop]'")
    from course_il.teleop import TeleopWidget

    w = TeleopWidget(PUSHT, record=False)
    sent: list = []
    w.send = lambda content, buffers=None: sent.append((content, buffers))
    assert (w.frame_width, w.frame_height) == (256, 256) and "pointer" in w.help
    w._on_msg(w, {"type": "pointer", "x": 0.25, "y": 0.5, "pressed": True}, [])
    assert w.session.inputs.pointer == (0.25, 0.5) and w.session.inputs.pressed
    w._on_msg(w, {"type": "pointer", "x": None, "y": None, "pressed": False}, [])
    assert w.session.inputs.pointer is None and not w.session.inputs.pressed
    w._on_msg(w, {"type": "keys", "keys": ["ArrowLeft", " "]}, [])
    assert w.session.inputs.keys == {"ArrowLeft", " "}
    w._on_msg(w, {"type": "button", "name": "start"}, [])
    assert w.session.state == "running" and sent[-1][0]["type"] == "status"
    w._on_msg(w, {"type": "button", "name": "discard"}, [])
    assert "nothing to discard" in sent[-1][0]["status"]
    w._on_msg(w, {"type": "fps", "value": 24.5}, [])
    assert w.browser_fps == 24.5
    n = len(sent)
    w._on_msg(w, {"type": "ready"}, [])  # running: the loop's next frame will come, nothing is sent now
    assert len(sent) == n
    w.session.pause()
    w.session.info = {"coverage": 0.1, "mode": "none"}
    w._on_msg(w, {"type": "ready"}, [])  # waiting: a new view gets the current picture at once
    assert sent[-1][0]["type"] == "frame" and len(sent) == n + 1
    w._send_frame(w.session, None, {})
    content, buffers = sent[-1]
    assert content["type"] == "frame" and (content["w"], content["h"]) == (256, 256)  # sent at half size
    assert len(buffers[0]) == 256 * 256 * 3 and content["state"]["episodes"] == 0
    full = w.session.env.render()
    np.testing.assert_array_equal(np.frombuffer(buffers[0], np.uint8).reshape(256, 256, 3), shrink_frame(full, 2))
    assert w.css_width == 512


def test_shrink_frame_averages_blocks() -> None:
    frame = np.zeros((4, 6, 3), np.uint8)
    frame[0, 0] = 200  # one bright pixel of a 2 x 2 block
    frame[2:, 4:] = 100
    out = shrink_frame(frame, 2)
    assert out.shape == (2, 3, 3) and out.dtype == np.uint8 and out.flags.c_contiguous
    assert out[0, 0, 0] == 50 and out[1, 2, 1] == 100 and out[0, 1, 0] == 0
    np.testing.assert_array_equal(shrink_frame(frame, 1), frame)


def test_widget_records_in_its_thread() -> None:
    pytest.importorskip("anywidget", reason="the widget needs anywidget: pip install 'course_il[teleop]'")
    from course_il.teleop import TeleopWidget

    w = TeleopWidget(OBSTACLE, fps=None)
    w.send = lambda content, buffers=None: None
    w._on_msg(w, {"type": "keys", "keys": ["ArrowRight"]}, [])
    w._on_msg(w, {"type": "button", "name": "start"}, [])
    deadline = time.time() + 10
    while w.n_episodes == 0 and time.time() < deadline:
        time.sleep(0.02)
    w.stop()
    assert w.n_episodes >= 1 and not w.running and w.error is None
    d = w.dataset()
    assert (d.act[: d.episode_lengths()[0]] == np.array([1, 0], np.float32)).all()
    assert w.n_frames_sent >= len(w.drives[0].trajectory)


@pytest.mark.requires_solutions("06_dagger")
def test_the_widget_runs_an_hg_dagger_round_in_its_thread() -> None:
    """Notebook 08's DRIVE path: hg_dagger in the widget's thread, the person at the keys, the result kept."""
    pytest.importorskip("anywidget", reason="the widget needs anywidget: pip install 'course_il[teleop]'")
    from course_il.exercises import load
    from course_il.interactive import expert_demos, make_fit
    from course_il.policies import policy_for_env
    from course_il.teleop import TeleopWidget

    import torch

    ex = load(SOLUTIONS / "06_dagger.ipynb", ["hg_dagger"])
    w = TeleopWidget(HIGHWAY, record=False, fps=None)
    w.session.env = gym.make(HIGHWAY, render_mode="rgb_array", max_steps=40, max_episode_steps=40)
    w.session.autostart = True
    sent: list = []
    w.send = lambda content, buffers=None: sent.append(content["type"])

    def person(session, obs, info):  # holds the space bar for steps 10 to 19 of each episode
        session.inputs.keys = {" "} if 10 <= session.step < 20 else set()
        w._send_frame(session, obs, info)

    w.session.on_frame = person
    demos = expert_demos(gym.make(HIGHWAY), make_expert(HIGHWAY, "patient"), 1, seed=0)
    policy = policy_for_env(HIGHWAY, hidden=16, depth=1, seed=0)

    def mse(policy, obs, act):
        return torch.nn.functional.mse_loss(policy(obs), act)

    w.run_in_background(lambda: ex.hg_dagger(w.env, w.human, policy, make_fit(mse, n_steps=5, batch_size=32, seed=0),
                                             demos, 1, 2, w.human.should_intervene, 8))
    w._thread.join(60)
    assert w.error is None and w.result is not None
    h = w.result.history[0]
    assert h["n_interventions"] == 2 and h["n_labels"] == 20 == w.human.n_labels  # ten steps in each episode
    np.testing.assert_array_equal(w.result.dataset.act[len(demos):], np.zeros((20, 2), np.float32))  # straight on
    assert sent.count("frame") >= 2 * 20


def test_reset_ends_a_background_run_with_a_message() -> None:
    pytest.importorskip("anywidget", reason="the widget needs anywidget: pip install 'course_il[teleop]'")
    from course_il.teleop import TeleopWidget

    w = TeleopWidget(OBSTACLE, record=False, fps=50.0)
    w.send = lambda content, buffers=None: None
    w.run_in_background(lambda: w.session.run_episode())  # waits for Start: the person presses Reset instead
    time.sleep(0.2)
    w._on_msg(w, {"type": "button", "name": "reset"}, [])
    w._thread.join(5)
    assert w.result is None and isinstance(w.error, RuntimeError) and "run the cell that starts it again" in str(w.error)


def test_closing_the_widget_ends_its_thread() -> None:
    pytest.importorskip("anywidget", reason="the widget needs anywidget: pip install 'course_il[teleop]'")
    from course_il.teleop import TeleopWidget

    w = TeleopWidget(HIGHWAY)  # its loop waits for Start
    w.send = lambda content, buffers=None: None
    time.sleep(0.2)
    assert w.running
    w.close()
    assert not w.running and w.session.state == "stopped"
