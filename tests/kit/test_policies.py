import numpy as np
import pytest
import torch

from course_il.policies import MLP, MLPPolicy, TorchAgent


def test_mlp_policy_shapes_and_range():
    torch.manual_seed(0)
    policy = MLPPolicy(obs_dim=5, act_dim=2, hidden=16, depth=2)
    out = policy(torch.randn(7, 5) * 100)
    assert out.shape == (7, 2)
    assert torch.all(out.abs() <= 1.0)


def test_mlp_policy_rejects_wrong_obs_shape():
    policy = MLPPolicy(obs_dim=5, act_dim=2)
    with pytest.raises(ValueError, match=r"\(B, 5\)"):
        policy(torch.zeros(3, 4))


def test_mlp_rejects_bad_sizes():
    with pytest.raises(ValueError, match="positive sizes"):
        MLP(0, 2)


def test_width_sets_parameter_count():
    small, wide = MLPPolicy(4, 2, hidden=64), MLPPolicy(4, 2, hidden=256)
    n = lambda m: sum(p.numel() for p in m.parameters())  # noqa: E731
    assert n(small) == 4 * 64 + 64 + 64 * 64 + 64 + 64 * 2 + 2
    assert n(wide) > 10 * n(small)


def test_torch_agent_acts_like_the_network():
    torch.manual_seed(1)
    policy = MLPPolicy(3, 2, hidden=8)
    agent = TorchAgent(policy)
    obs = np.array([0.1, -0.2, 0.3], dtype=np.float32)
    act = agent.act(obs)
    assert act.shape == (2,) and act.dtype == np.float32
    with torch.no_grad():
        np.testing.assert_allclose(act, policy(torch.from_numpy(obs)[None])[0].numpy(), rtol=1e-6)
    np.testing.assert_allclose(agent.act_batch(obs[None]), act[None], rtol=1e-6)


# ------------------------------------------------------------------ one factory per head module

HIGHWAY = "course_il/Highway-v0"


class _Plugins(dict):
    """Stand-in exercise functions: a factory only stores them (the diffusion head computes its schedule)."""

    __getattr__ = dict.__getitem__


def _plugins() -> _Plugins:
    names = ("gmm_log_prob", "gmm_sample", "discretize", "undiscretize", "ar_log_prob", "ar_sample",
             "diffusion_loss", "ddpm_sample", "ddim_sample", "flow_matching_loss", "flow_sample")
    ex = _Plugins({name: (lambda *a, **k: None) for name in names})
    ex["cosine_beta_schedule"] = lambda T: torch.linspace(1e-4, 0.02, T)
    return ex


def _heads() -> dict:
    from course_il.policies import autoregressive, diffusion, flow, gmm, mlp
    from course_il.policies.chunked import PUSHT_FAST
    from course_il.recipe import FAST

    return {"mlp": (mlp, FAST), "gmm": (gmm, gmm.GMM_FAST),
            "autoregressive": (autoregressive, autoregressive.BINNED_FAST),
            "diffusion": (diffusion, diffusion.DIFFUSION_FAST), "flow": (flow, PUSHT_FAST)}


def _same(a: torch.nn.Module, b: torch.nn.Module) -> bool:
    sa, sb = a.state_dict(), b.state_dict()
    return sa.keys() == sb.keys() and all(torch.equal(sa[k], sb[k]) for k in sa)


def test_every_head_module_has_one_factory_of_the_same_shape() -> None:
    import inspect

    for name, (module, _) in _heads().items():
        params = list(inspect.signature(module.make_policy).parameters.values())
        assert [p.name for p in params[:5]] == ["ex", "obs_dim", "act_dim", "recipe", "seed"], name
        assert params[4].default == 0 and all(p.kind in (p.KEYWORD_ONLY, p.VAR_KEYWORD) for p in params[5:]), name


@pytest.mark.parametrize("name", ["mlp", "gmm", "autoregressive", "diffusion", "flow"])
def test_make_policy_builds_the_recipes_head_from_its_seed(name: str) -> None:
    module, recipe = _heads()[name]
    ex, state = _plugins(), torch.get_rng_state()
    a, b, c = (module.make_policy(ex, 6, 2, recipe, seed) for seed in (3, 3, 4))
    assert torch.equal(torch.get_rng_state(), state)  # the global RNG is left alone
    assert _same(a, b) and not _same(a, c)
    assert any(p.ndim == 2 and p.shape[0] == recipe.hidden for p in a.parameters())  # the recipe's width


def test_the_names_kept_for_the_notebooks_build_the_same_heads() -> None:
    from course_il import train_heads
    from course_il.policies import autoregressive, gmm, mlp
    from course_il.policies.chunked import PUSHT_FAST

    ex = _plugins()
    r = gmm.GMM_FAST
    acts = torch.linspace(-1, 1, 40).reshape(20, 2)
    assert _same(r.make_policy(6, 2, ex.gmm_log_prob, ex.gmm_sample, seed=3, actions=acts),
                 gmm.make_policy(ex, 6, 2, r, 3, actions=acts))  # notebook 08's GMMRecipe.make_policy
    assert _same(mlp.policy_for_env(HIGHWAY, hidden=32, depth=2, seed=3),
                 mlp.make_policy(None, *mlp.env_dims(HIGHWAY), r.replace(hidden=32, depth=2), 3))
    b = autoregressive.BINNED_FAST
    for kind, cls in autoregressive.HEADS.items():  # train_heads.make_head built them with for_env
        old = cls.for_env(HIGHWAY, n_bins=b.n_bins, hidden=b.hidden, depth=b.depth, seed=3, order=(1, 0),
                          **autoregressive.plugins(ex))
        new = autoregressive.make_policy(ex, *mlp.env_dims(HIGHWAY), b, 3, kind=kind, order=(1, 0))
        assert type(new) is cls and new.order == (1, 0) and _same(old, new)
        old = cls.for_env(HIGHWAY, n_bins=b.n_bins, hidden=b.hidden, depth=b.depth, seed=3,  # the env's action box
                          order=train_heads.ORDER[HIGHWAY], **autoregressive.plugins(ex))
        assert _same(old, train_heads.make_head(kind, HIGHWAY, b, 3, ex))
    with torch.random.fork_rng(devices=[]):  # PushT's MSE head: the bare MLP, as pusht_heads built it
        torch.manual_seed(3)
        old = MLP(36, 16, PUSHT_FAST.hidden, PUSHT_FAST.depth)
    assert _same(old, mlp.make_policy(None, 36, 16, PUSHT_FAST, 3, tanh=False))
    old = gmm.GMMPolicy(6, 2, PUSHT_FAST.n_components, PUSHT_FAST.hidden, PUSHT_FAST.depth,
                        log_prob_fn=ex.gmm_log_prob, sample_fn=ex.gmm_sample, seed=3)
    old.init_means_from(acts)  # PushT's mixture: its means start at the demonstrated actions
    assert _same(old, gmm.make_policy(ex, 6, 2, PUSHT_FAST, 3, actions=acts))
    with pytest.raises(ValueError, match="kind must be one of"):
        autoregressive.make_policy(ex, 6, 2, b, kind="binned")
