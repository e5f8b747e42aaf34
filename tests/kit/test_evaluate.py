"""Evaluation: Wilson intervals, what evaluate() counts, and the table helper."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

from course_il.evaluate import EvalResult, evaluate, format_table, wilson_interval
from course_il.rollout import FnAgent, episode_seed


class ForkEnv(gym.Env):
    """Action 1 three times reaches the goal (mode "right"); action 0 crashes (mode "left")."""

    metadata = {"render_modes": ["rgb_array"], "render_fps": 4}
    MODES = ("left", "right", "none")

    def __init__(self, render_mode: str | None = None) -> None:
        self.render_mode = render_mode
        self.observation_space = gym.spaces.Box(-1.0, 1.0, (1,), np.float32)
        self.action_space = gym.spaces.Discrete(2)

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        self.t, self.mode = 0, "none"
        return np.array([self.np_random.uniform(-1, 1)], np.float32), self._info(False, None)

    def _info(self, success, end_reason):
        return {"success": success, "end_reason": end_reason, "mode": self.mode, "agent_pos": np.array([self.t, 0.0])}

    def step(self, action):
        self.t += 1
        if self.mode == "none":
            self.mode = "right" if action == 1 else "left"
        if action == 0:
            return np.zeros(1, np.float32), -1.0, True, False, self._info(False, "collision")
        done = self.t == 3
        return np.zeros(1, np.float32), 1.0 if done else 0.0, done, False, self._info(done, "goal" if done else None)


class SeedParity:
    """Goes right in episodes with an odd seed, left otherwise: tests that
    evaluate hands each episode's seed to reset."""

    def reset(self, seed=None):
        self.right = seed % 2 == 1

    def act(self, obs):
        return 1 if self.right else 0


# ---------------------------------------------------------------- Wilson interval


@pytest.mark.parametrize(
    "k, n, lo, hi",
    [
        (0, 10, 0.0, 0.27754),  # z^2 / (n + z^2)
        (1, 10, 0.01788, 0.40416),
        (5, 10, 0.23659, 0.76341),
        (10, 10, 0.72246, 1.0),  # exactly 1.0, see below
        (81, 263, 0.25529, 0.36621),  # Newcombe (1998), Stat. Med. 17:857, example
        (97, 100, 0.91548, 0.98975),
    ],
)
def test_wilson_interval_known_values(k: int, n: int, lo: float, hi: float) -> None:
    got = wilson_interval(k, n)
    assert got == pytest.approx((lo, hi), abs=5e-5)


def test_wilson_interval_properties_and_errors() -> None:
    lo, hi = wilson_interval(30, 100)
    assert lo < 0.3 < hi and hi - lo == pytest.approx(0.17690, abs=1e-4)
    assert wilson_interval(30, 100, z=2.576)[0] < lo  # 99 % is wider
    assert wilson_interval(0, 7)[0] == 0.0 and wilson_interval(7, 7)[1] == 1.0  # exact, not 0.9999999999999999
    for k, n in ((0, 0), (11, 10), (-1, 10), (1.5, 10)):
        with pytest.raises(ValueError):
            wilson_interval(k, n)


# ---------------------------------------------------------------- evaluate


def test_evaluate_counts_success_modes_and_end_reasons() -> None:
    n = 40
    odd = sum(episode_seed(1000, i) % 2 for i in range(n))
    assert 0 < odd < n  # both kinds of episode occur
    res = evaluate(ForkEnv(), SeedParity(), n_episodes=n, seed=1000)
    assert isinstance(res, EvalResult)
    assert res.n_episodes == n and res.n_success == odd
    assert res.success_rate == pytest.approx(odd / n)
    assert res.ci95 == pytest.approx(wilson_interval(odd, n))
    assert res.mode_counts == {"left": n - odd, "right": odd}  # in the env's MODES order
    assert res.end_reasons == {"collision": n - odd, "goal": odd}
    assert res.mean_length == pytest.approx((3 * odd + (n - odd)) / n)
    assert res.mean_return == pytest.approx((odd - (n - odd)) / n)
    assert res.trajectories is None
    assert res.mode_fractions()["right"] == pytest.approx(odd / n)
    assert f"{100 * odd / n:.1f}%" in res.summary()
    assert res.to_dict()["ci95"] == list(res.ci95)


def test_evaluate_is_seeded_and_keeps_trajectories() -> None:
    a = evaluate(ForkEnv(), SeedParity(), n_episodes=10, seed=5, keep_trajectories=True)
    b = evaluate(ForkEnv(), SeedParity(), n_episodes=10, seed=5)
    assert a.to_dict() == b.to_dict()
    assert [t.seed for t in a.trajectories] == [episode_seed(5, i) for i in range(10)]
    always = evaluate(ForkEnv(), FnAgent(lambda obs: 1), n_episodes=7)
    assert always.success_rate == 1.0 and always.ci95 == pytest.approx(wilson_interval(7, 7))
    capped = evaluate(ForkEnv(), FnAgent(lambda obs: 1), n_episodes=3, max_steps=2)
    assert capped.end_reasons == {"max_steps": 3} and capped.success_rate == 0.0


def test_evaluate_an_expert_by_env_name() -> None:
    import gymnasium as gym

    from course_il.experts import make_expert

    expert = make_expert(gym.make("course_il/GridWorld-v0"), "right")
    res = evaluate("GridWorld", expert, n_episodes=5)
    assert res.success_rate == 1.0 and res.mode_counts == {"right": 5} and res.end_reasons == {"goal": 5}


def test_evaluate_bad_arguments() -> None:
    with pytest.raises(ValueError, match="n_episodes"):
        evaluate(ForkEnv(), SeedParity(), n_episodes=0)
    with pytest.raises(ValueError, match="unknown environment"):
        evaluate("Nowhere", SeedParity(), n_episodes=1)


# ---------------------------------------------------------------- pooled over training seeds


def test_pooled_gives_the_pooled_rate_its_interval_and_the_worst_seed() -> None:
    from course_il.evaluate import pooled

    runs = [{"seed": 3, "successes": 9, "episodes": 10}, {"seed": 4, "successes": 6, "episodes": 10},
            {"seed": 5, "successes": 6, "episodes": 10, "extra": "ignored"}]
    p = pooled(runs)
    assert p["rate"] == pytest.approx(0.7) and p["successes"] == 21 and p["episodes"] == 30
    assert p["ci95"] == list(wilson_interval(21, 30))
    assert p["per_seed"] == [{"seed": 3, "rate": 0.9}, {"seed": 4, "rate": 0.6}, {"seed": 5, "rate": 0.6}]
    assert (p["worst_seed"], p["worst_seed_rate"]) == (4, 0.6)  # the lowest, the first of equals
    high = pooled(runs, high=True)  # a claim that the rate stays low: its worst seed is the highest
    assert (high["worst_seed"], high["worst_seed_rate"]) == (3, 0.9) and high["rate"] == p["rate"]
    inc = pooled([{"seed": 0, "inconsistent": 1, "samples": 4}, {"seed": 1, "inconsistent": 3, "samples": 4}],
                 count="inconsistent", total="samples")
    assert inc["rate"] == 0.5 and inc["worst_seed"] == 0 and inc["ci95"] == list(wilson_interval(4, 8))
    with pytest.raises(ValueError, match="at least one run"):
        pooled([])


def test_summed_counts_and_the_worst_of_per_seed_numbers() -> None:
    from course_il.evaluate import counts, fmt_counts, summed, worst_of

    runs = [{"modes": {"patient": 3, "left": 0}}, {"modes": {"left": 2, "patient": 1, "right": 0}}]
    assert summed(runs) == {"patient": 4, "left": 2, "right": 0}  # in the order the keys first appear
    assert counts(runs) == fmt_counts(summed(runs)) == "patient 4, left 2"  # zeros left out
    assert fmt_counts({"goal": 0}) == ""
    slopes = [{"seed": 0, "slope": 1.4}, {"seed": 1, "slope": 1.9}, {"seed": 2, "slope": 1.4}]
    assert worst_of(slopes, "slope")["seed"] == 0 and worst_of(slopes, "slope", high=True)["seed"] == 1


def test_fork_sides_and_split_count_the_forks_each_way() -> None:
    from types import SimpleNamespace

    from course_il.evaluate import fork_sides, fork_split, side_share

    trajs = [SimpleNamespace(final_info={"fork_sides": s}) for s in ("LR", "L", "LRR", "")]
    trajs.append(SimpleNamespace(final_info=None))
    assert fork_split(trajs) == [{"L": 3, "R": 0}, {"L": 0, "R": 2}, {"L": 0, "R": 1}]
    assert fork_sides(trajs) == {"L": 3, "R": 3} and side_share(fork_sides(trajs)) == 0.5
    assert fork_split(trajs[3:]) == [] and side_share(fork_sides(trajs[3:])) is None


# ---------------------------------------------------------------- tables


def test_format_table_aligns_columns() -> None:
    rows = [
        {"env": "GridWorld", "episodes": 100, "success": 0.97, "modes": {"left": 50, "right": 47}},
        {"env": "Highway", "episodes": 20000, "success": None, "modes": {}},
    ]
    text = format_table(rows, ["env", "episodes", ("success", "success rate"), "modes"])
    assert text.splitlines() == [
        "env        episodes  success rate  modes",
        "---------  --------  ------------  ------------------",
        "GridWorld       100          0.97  left 50 / right 47",
        "Highway      20,000             -  -",
    ]
    assert format_table(rows, ["success"], formats={"success": ".1%"}).splitlines()[2].strip() == "97.0%"
    assert format_table([{"a": 1}]).splitlines()[0] == "a"  # columns default to the first row's keys
    assert format_table(rows[:1], ["env", "episodes", "modes"], markdown=True).splitlines() == [
        "| env | episodes | modes |",
        "|---|---:|---|",
        "| GridWorld | 100 | left 50 / right 47 |",
    ]


# ------------------------------------------------------------------ batched, seeded evaluation

import torch  # noqa: E402

from course_il.policies import MLPPolicy, TorchAgent  # noqa: E402


class _NoisyHead(torch.nn.Module):
    """A stochastic head: the mean of a small MLP plus noise drawn from the agent's generator."""

    def __init__(self, obs_dim: int, act_dim: int):
        super().__init__()
        self.mean = MLPPolicy(obs_dim, act_dim, hidden=16)

    def act(self, obs, generator=None, scale: float = 0.3):
        noise = torch.randn(obs.shape[0], 2, generator=generator)
        return (self.mean(obs) + scale * noise).clamp(-1, 1)


@pytest.fixture(scope="module")
def trained_obstacle_policy():
    from course_il.data import collect_demos
    from course_il.experts import mixes
    from course_il.train import train_loop

    env = "course_il/ObstacleAvoid-v0"
    demos = collect_demos(env, mixes(env)["one"], 4, seed=0, progress=False)
    torch.manual_seed(0)
    policy = MLPPolicy(demos.obs.shape[1], 2)
    train_loop(policy, lambda p, o, a: ((p(o) - a) ** 2).sum(-1).mean(), demos, 400, 128, 3e-3,
               torch.Generator().manual_seed(0))
    return policy


def _same(a, b) -> bool:
    return all(np.array_equal(x.obs, y.obs) and np.array_equal(x.act, y.act) and x.end_reason == y.end_reason
               for x, y in zip(a.trajectories, b.trajectories, strict=True))


@pytest.mark.parametrize("env_id", ["course_il/ObstacleAvoid-v0", "course_il/Highway-v0"])
def test_batched_evaluation_of_a_deterministic_policy_equals_the_sequential_one(env_id, trained_obstacle_policy):
    import gymnasium as gym

    obs_dim = gym.make(env_id).observation_space.shape[0]
    torch.manual_seed(1)
    policy = trained_obstacle_policy if obs_dim == trained_obstacle_policy.obs_dim else MLPPolicy(obs_dim, 2)
    agent = TorchAgent(policy)
    seq = evaluate(env_id, agent, n_episodes=12, seed=7, batched=False, keep_trajectories=True)
    bat = evaluate(env_id, agent, n_episodes=12, seed=7, keep_trajectories=True)  # act_batch: lockstep by default
    assert _same(seq, bat)  # bit for bit, although episodes end at different steps
    assert max(len(t) for t in bat.trajectories) > 20


def test_a_stochastic_policy_repeats_with_its_seed_and_differs_with_another():
    import gymnasium as gym

    env_id = "course_il/ObstacleAvoid-v0"
    torch.manual_seed(0)
    head = _NoisyHead(gym.make(env_id).observation_space.shape[0], 2)
    agent = TorchAgent(head, scale=0.5)
    state = torch.random.get_rng_state()
    a = evaluate(env_id, agent, n_episodes=6, seed=3, keep_trajectories=True)
    b = evaluate(env_id, agent, n_episodes=6, seed=3, keep_trajectories=True)
    c = evaluate(env_id, agent, n_episodes=6, seed=4, keep_trajectories=True)
    assert _same(a, b) and not _same(a, c)
    assert torch.equal(state, torch.random.get_rng_state())  # the global RNG is not used


def test_an_agent_with_episode_state_gets_the_live_episode_ids():
    env_id = "course_il/ObstacleAvoid-v0"
    seen: list[list[int]] = []

    class Chunked:
        wants_episode_ids = True

        def act(self, obs):
            return np.zeros(2, np.float32)

        def act_batch(self, obs, episode_ids):
            seen.append(list(episode_ids))
            assert len(obs) == len(episode_ids)
            return np.tile(np.array([1.0, 0.0], np.float32), (len(obs), 1))

    res = evaluate(env_id, Chunked(), n_episodes=5, seed=0)
    assert seen[0] == [0, 1, 2, 3, 4] and res.n_episodes == 5
    assert all(set(s) <= set(seen[0]) for s in seen)


def test_batched_rollout_needs_act_batch():
    from course_il.rollout import FnAgent

    with pytest.raises(TypeError, match="needs an agent with act_batch"):
        evaluate("course_il/ObstacleAvoid-v0", FnAgent(lambda o: np.zeros(2, np.float32)), n_episodes=2, batched=True)
