"""Kit support of notebooks 05 and 06: classification policies, interactive rollouts, label counting, datasets."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
import torch

import course_il  # noqa: F401  (registers the environments)
from course_il.envs.gridworld import DOWN, RIGHT, UP
from course_il.experts import make_expert
from course_il.interactive import (DAGGER_FAST, DAGGER_FULL, DaggerRecipe, LabelCounter, constant_beta, decaying_beta,
                                   drive, expert_demos, labels_everywhere, make_dataset, make_fit)
from course_il.policies import TorchAgent
from course_il.policies.discrete import (CellTableAgent, DiscreteMLPPolicy, TabularPolicy, cross_entropy_loss,
                                         make_discrete_policy)
from course_il.rollout import FnAgent

ENV_ID = "course_il/GridWorld-v0"


@pytest.fixture
def corridor():
    return gym.make(ENV_ID, map_name="lava_corridor")


# ------------------------------------------------------------------ discrete policies
def test_tabular_policy_reads_the_one_hot_and_is_uniform_where_it_has_no_data(corridor) -> None:
    u = corridor.unwrapped
    policy = TabularPolicy(u.obs_dim)
    with torch.no_grad():
        policy.table[u.cell_index((1, 5))] = torch.tensor([0.0, 5.0, 0.0, 0.0])
    obs = torch.as_tensor(u.cell_to_obs(np.array([[1, 5], [2, 5]])))
    logits = policy(obs)
    assert logits.shape == (2, 4) and logits[0].argmax() == RIGHT and torch.all(logits[1] == 0)
    g = torch.Generator().manual_seed(0)
    many = torch.as_tensor(np.repeat(u.cell_to_obs((2, 5))[None], 4000, axis=0))
    acts = policy.act(many, generator=g)
    counts = np.bincount(acts.numpy(), minlength=4) / 4000
    assert np.all(np.abs(counts - 0.25) < 0.03)  # exact ties broken uniformly at random
    assert policy.act(obs[:1], generator=g).item() == RIGHT


def test_epsilon_is_the_share_of_random_actions_and_seeded() -> None:
    policy = make_discrete_policy("tabular", 10, seed=0, epsilon=0.2)
    with torch.no_grad():
        policy.table[:, 2] = 3.0
    obs = torch.zeros(20_000, 10)
    obs[:, 2] = 1.0
    a1 = policy.act(obs, generator=torch.Generator().manual_seed(1))
    a2 = policy.act(obs, generator=torch.Generator().manual_seed(1))
    assert torch.equal(a1, a2) and a1.dtype == torch.int64
    # a random action is one of 4, so 3/4 of the random ones differ from the greedy action 2
    assert abs(float((a1 != 2).float().mean()) - 0.75 * 0.2) < 0.01
    assert float((policy.act(obs, generator=torch.Generator().manual_seed(1), epsilon=0.0) != 2).float().mean()) == 0
    with pytest.raises(ValueError, match="epsilon"):
        policy.act(obs, epsilon=1.5)


def test_mlp_policy_learns_a_corridor_by_cross_entropy_and_plugs_into_torch_agent(corridor) -> None:
    expert = make_expert(corridor, "left")
    demos = expert_demos(corridor, expert, 2, seed=0)
    policy = make_discrete_policy("mlp", demos.obs.shape[1], hidden=32, depth=2, seed=0)
    assert isinstance(policy, DiscreteMLPPolicy)
    losses = make_fit(n_steps=150, batch_size=64, lr=3e-3, seed=0)(policy, demos)
    assert losses[-1] < 0.1 * losses[0]
    agent = TorchAgent(policy, seed=0)
    obs, _ = corridor.reset(seed=0)
    a = agent.act(obs)
    assert int(a) == RIGHT and np.asarray(a).dtype == np.int64
    table = CellTableAgent.from_policy(policy, corridor)
    assert table.act(obs) == RIGHT and table.actions.shape == (corridor.unwrapped.n_cells,)
    loss = cross_entropy_loss(policy, *demos.tensors())
    assert loss.ndim == 0 and loss.requires_grad


def test_cell_table_agent_marks_ties_and_acts_like_the_policy(corridor) -> None:
    u = corridor.unwrapped
    policy = TabularPolicy(u.obs_dim)
    with torch.no_grad():
        policy.table[u.cell_index((1, 3))] = torch.tensor([0.0, 0.0, 4.0, 0.0])
    agent = CellTableAgent.from_policy(policy, corridor, epsilon=0.0, seed=3)
    assert agent.actions[u.cell_index((1, 3))] == DOWN and agent.actions[u.cell_index((1, 4))] == -1
    draws = [agent.act(u.cell_to_obs((1, 4))) for _ in range(400)]
    assert set(draws) == {0, 1, 2, 3}
    agent.reset(5)
    first = [agent.act(u.cell_to_obs((1, 4))) for _ in range(20)]
    agent.reset(5)
    assert first == [agent.act(u.cell_to_obs((1, 4))) for _ in range(20)]


# ------------------------------------------------------------------ interactive rollouts
def test_drive_with_beta_one_is_the_expert_and_beta_zero_the_learner(corridor) -> None:
    expert = LabelCounter(make_expert(corridor, "left"))
    learner = FnAgent(lambda obs: UP)  # bumps into the wall above the corridor forever
    d = drive(corridor, learner, expert, seed=0, beta=1.0)
    assert d.trajectory.success and d.expert_drove.all() and d.n_interventions == 1 and not d.failed
    assert expert.n_drives == len(d.trajectory) == 69 and expert.n_labels == 0
    d = drive(corridor, learner, expert, seed=0, beta=0.0, max_steps=30)
    assert not d.expert_drove.any() and d.n_interventions == 0 and len(d.trajectory) == 30
    assert d.trajectory.end_reason == "max_steps"
    d = drive(corridor, learner, expert, seed=1, beta=0.5, max_steps=60)
    share = d.expert_drove.mean()
    assert 0.3 < share < 0.7
    again = drive(corridor, learner, expert, seed=1, beta=0.5, max_steps=60)
    np.testing.assert_array_equal(again.expert_drove, d.expert_drove)  # seeded


def test_drive_with_an_intervention_rule_records_who_drove(corridor) -> None:
    expert = make_expert(corridor, "left")
    learner = FnAgent(lambda obs: DOWN)  # down onto the shoulder, then into the lava, if nobody stops it

    def off_corridor(obs, info) -> bool:
        return info["cell"][0] != 1

    d = drive(corridor, learner, expert, seed=0, should_intervene=off_corridor, max_steps=10)
    # learner: down (shoulder) -> expert: up -> learner: down -> ...: every other step
    np.testing.assert_array_equal(d.expert_drove, [False, True] * 5)
    assert d.n_interventions == 5 and not d.failed
    d = drive(corridor, learner, expert, seed=0)
    assert d.failed and d.trajectory.end_reason == "lava" and d.n_interventions == 0


def test_label_counter_counts_states_not_calls(corridor) -> None:
    counter = LabelCounter(make_expert(corridor, "left"))
    obs = corridor.unwrapped.cell_to_obs(np.array([[1, 2], [2, 2], [2, 3]]))
    np.testing.assert_array_equal(counter.label(obs), [RIGHT, UP, UP])
    counter.label(obs[0])
    assert counter.n_labels == 4 and counter.style == "left"


def test_make_dataset_and_labels_everywhere(corridor) -> None:
    expert = make_expert(corridor, "left")
    d = labels_everywhere(corridor, expert)
    assert len(d) == 69 + 70 + 70 and d.discrete  # corridor (not the goal), shoulder, lava
    demos = expert_demos(corridor, expert, 1)
    both = demos.concat(make_dataset(d.obs[:5], d.act[:5], demos.env_id, [2, 3]))
    assert len(both) == 69 + 5 and both.n_episodes == 3
    empty = make_dataset(np.zeros((0, d.obs.shape[1])), np.zeros(0, dtype=np.int64), demos.env_id)
    assert len(empty) == 0
    with pytest.raises(ValueError, match="sum to"):
        make_dataset(d.obs[:5], d.act[:5], demos.env_id, [2, 2])


def test_beta_schedules_and_recipe() -> None:
    assert [constant_beta(0.3)(i) for i in range(3)] == [0.3] * 3
    assert [decaying_beta(0.5)(i) for i in range(3)] == [1.0, 0.5, 0.25]
    with pytest.raises(ValueError, match="beta"):
        constant_beta(1.5)
    assert DAGGER_FULL.n_mistake_episodes(64) == 250 and DAGGER_FAST.n_mistake_episodes(64) == 100
    with pytest.raises(ValueError, match="epsilon"):
        DaggerRecipe(epsilon=2.0)
    with pytest.raises(ValueError, match="horizons"):
        DAGGER_FULL.replace(horizons=())
