"""The kit's training loop (notebooks 02-06) and train_bc."""

import numpy as np
import pytest
import torch

from autograder import checks_01
from autograder.core import expected_for
from course_il.data import collect_demos
from course_il.experts import mixes
from course_il.policies import MLPPolicy
from course_il.recipe import FAST
from course_il.train import train_bc, train_loop

OBSTACLE = "course_il/ObstacleAvoid-v0"


def _mse(policy, obs, act):
    return ((policy(obs) - act) ** 2).sum(-1).mean()


@pytest.fixture(scope="module")
def demos():
    return collect_demos(OBSTACLE, mixes(OBSTACLE)["one"], 3, seed=0, progress=False)


def test_train_loop_learns_and_is_reproducible(demos):
    def run(seed):
        torch.manual_seed(0)
        policy = MLPPolicy(demos.obs.shape[1], 2)
        return train_loop(policy, _mse, demos, 300, 64, 3e-3, torch.Generator().manual_seed(seed)), policy

    (a, pa), (b, _), (c, _) = run(1), run(1), run(2)
    assert len(a) == 300 and all(isinstance(x, float) for x in a)
    assert a == b and a != c
    assert np.mean(a[-20:]) < 0.2 * np.mean(a[:20])


def test_train_loop_says_what_is_wrong(demos):
    policy = MLPPolicy(demos.obs.shape[1], 2)
    with pytest.raises(ValueError, match="n_steps must be an integer >= 1"):
        train_loop(policy, _mse, demos, 0)
    with pytest.raises(TypeError, match="loss_fn must return a scalar tensor, got Tensor of shape"):
        train_loop(policy, lambda p, o, a: (p(o) - a) ** 2, demos, 2)
    with pytest.raises(FloatingPointError, match="the loss became nan at step 0"):
        train_loop(policy, lambda p, o, a: _mse(p, o, a) * float("nan"), demos, 2)


def test_train_loop_does_not_hand_out_the_fit_exercise():
    """Pasted in as notebook 01's fit, the kit's loop fails check_fit (it is another algorithm)."""
    check = checks_01.CHECKS["fit"]
    data = check.probe(train_loop, hidden=False)
    with pytest.raises(AssertionError):
        check.judge(data, expected_for("01_behavior_cloning", "fit", "visible"), False)


def test_train_bc_takes_the_recipe_and_its_changes(demos):
    small = FAST.replace(n_demos=2, n_steps=20, hidden=16)
    t = train_bc(OBSTACLE, "one", train_loop, _mse, small, seed=3)
    assert t.policy.hidden == 16 and len(t.losses) == 20 and t.demos.n_episodes == 2 and t.seconds > 0
    t2 = train_bc(OBSTACLE, "one", train_loop, _mse, small, seed=3, hidden=8, demos=demos)
    assert t2.policy.hidden == 8 and t2.demos is demos
    with pytest.raises(ValueError, match="Recipe.hidden must be an integer >= 1"):
        train_bc(OBSTACLE, "one", train_loop, _mse, small, hidden=0)
    made = train_bc(OBSTACLE, "one", train_loop, _mse, small, seed=3,
                    make_policy=lambda o, d, r: MLPPolicy(o, d, hidden=r.hidden, depth=1))
    assert made.policy.depth == 1


def test_train_loop_leaves_the_moving_average_of_the_weights_in_the_policy(demos):
    """``ema``: the policy ends with the exponential moving average of the weights after every step, with the
    decay's warm-up, recomputed here from the weights of a plain run on the same minibatches."""
    def policy():
        torch.manual_seed(0)
        return MLPPolicy(demos.obs.shape[1], 2)

    seen = []

    def recording(p, obs, act):  # the weights each step starts from: w_0 .. w_{n-1}
        seen.append([q.detach().clone() for q in p.parameters()])
        return _mse(p, obs, act)

    plain = policy()
    losses = train_loop(plain, recording, demos, 40, 64, 3e-3, torch.Generator().manual_seed(1))
    weights = seen + [[q.detach().clone() for q in plain.parameters()]]  # ... and w_n, the last
    average = [w.clone() for w in weights[0]]
    for step in range(40):
        d = min(0.9, (1 + step) / (10 + step))
        average = [d * a + (1 - d) * w for a, w in zip(average, weights[step + 1])]
    averaged = policy()
    assert train_loop(averaged, _mse, demos, 40, 64, 3e-3, torch.Generator().manual_seed(1), ema=0.9) == losses
    for got, want, last in zip(averaged.parameters(), average, plain.parameters()):
        assert torch.allclose(got, want, rtol=1e-5, atol=1e-6) and not torch.allclose(got, last)
    for bad in (0, 1, 1.5, True):
        with pytest.raises(ValueError, match="ema must be a decay between 0 and 1"):
            train_loop(policy(), _mse, demos, 2, ema=bad)


# ---------------------------------------------------------------- train_heads: the experiments' one loop


def test_train_and_evaluate_keeps_each_seeds_record_policy_and_episodes(demos):
    from course_il.evaluate import eval_seed
    from course_il.rollout import episode_seed
    from course_il.train_heads import train_and_evaluate

    small = FAST.replace(n_demos=2, n_steps=20, hidden=16)

    def train(seed):
        return train_bc(OBSTACLE, "one", train_loop, _mse, small, seed=seed, demos=demos)

    def untimed(run):
        return {k: v for k, v in run.items() if k not in ("ms_per_action", "train_s")}

    heads = train_and_evaluate(OBSTACLE, train, (1, 2), 3, lambda seed: {"a": {}, "b": {}} if seed == 1 else {"a": {}})
    assert [r["seed"] for r in heads.runs("a")] == [1, 2] and [r["seed"] for r in heads.runs("b")] == [1]
    run, res = heads.runs("a")[0], heads.result(1, "a")
    assert set(run) == {"seed", "successes", "episodes", "modes", "end_reasons", "sides", "ms_per_action", "train_s",
                        "final_loss"}
    assert [t.seed for t in res.trajectories] == [episode_seed(eval_seed(1), i) for i in range(3)]
    assert (run["successes"], run["episodes"], run["modes"]) == (res.n_success, 3, res.mode_counts)
    assert sum(run["sides"].values()) == sum(len(t.final_info["fork_sides"]) for t in res.trajectories)
    assert run["train_s"] == heads.trained[1].seconds > 0
    assert run["final_loss"] == pytest.approx(np.mean(heads.trained[1].losses[-50:]))
    assert untimed(heads.runs("b")[0]) == untimed(run)  # a deterministic policy: both agents play alike
    assert untimed(train_and_evaluate(OBSTACLE, train, (1,), 3).runs()[0]) == untimed(run)  # same seed, same run
