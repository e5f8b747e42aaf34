"""Wrong answers to notebook 02 (Gaussian mixtures), each a cell written out with a mistake (``wrong/__init__.py``)."""

from __future__ import annotations

from functools import partial

from autograder import checks_02
from wrong.build import Wrong, edit, solution_path, written

NOTEBOOK = "02_gaussian_mixtures"
SOLUTION, CHECKS = solution_path(NOTEBOOK), checks_02.CHECKS
UNITS = ("gmm_log_prob", "gmm_sample")
MINIMUM, NEIGHBOURS = 5, True
RIGHT: dict[str, dict[str, str]] = {}
# (a sampler that draws differently: tests/checks/test_checks_02.py, over 20 seeds)

_lp = written("gmm_log_prob", "import math\nimport torch\n\ndef gmm_log_prob(logits, means, log_stds, act):\n",
              prefix="log_prob_")
_s = written("gmm_sample", "import torch\n\ndef gmm_sample(logits, means, log_stds, generator=None):\n",
             prefix="sample_")


_GOOD_LP = """\
    log_w = torch.log_softmax(logits, dim=-1)
    z = (act.unsqueeze(1) - means) / log_stds.exp()
    log_n = (-0.5 * z ** 2 - log_stds - 0.5 * math.log(2 * math.pi)).sum(dim=-1)
    return torch.logsumexp(log_w + log_n, dim=-1)
"""

_GOOD_S = """\
    B, K, D = means.shape
    probs = torch.softmax(logits, dim=-1)
    k = torch.multinomial(probs, 1, generator=generator)
    idx = k.unsqueeze(-1).expand(B, 1, D)
    mu = means.gather(1, idx).squeeze(1)
    std = log_stds.gather(1, idx).squeeze(1).exp()
    return mu + std * torch.randn(mu.shape, generator=generator)
"""


_lp_edit = partial(edit, _GOOD_LP)  # _GOOD_LP with old=new edits


_s_edit = partial(edit, _GOOD_S)  # _GOOD_S with old=new edits


CORPUS: tuple[Wrong, ...] = (
    # ---------------------------------------------------------------- gmm_log_prob
    _lp("std_used_as_log_std", "used log_stds as the standard deviation",
        _lp_edit(**{"/ log_stds.exp()": "/ log_stds", "- log_stds -": "- torch.log(log_stds.abs()) -"})),
    _lp("normal_with_log_std_as_scale", "std used as log-std",
        "    from torch.distributions import Normal\n"
        "    log_w = torch.log_softmax(logits, dim=-1)\n"
        "    log_n = Normal(means, log_stds).log_prob(act.unsqueeze(1)).sum(-1)\n"
        "    return torch.logsumexp(log_w + log_n, dim=-1)\n"),
    _lp("log_std_term_missing", "-log(sigma) term", _lp_edit(**{"- log_stds -": "-"})),
    _lp("softmax_wrong_axis", "softmax over the wrong axis", _lp_edit(**{"log_softmax(logits, dim=-1)": "log_softmax(logits, dim=0)"})),
    _lp("weights_ignored", "mixture weights are ignored",
        _lp_edit(**{"torch.log_softmax(logits, dim=-1)": "-math.log(logits.shape[-1])"})),
    _lp("logits_not_normalised", "without normalising", _lp_edit(**{"torch.log_softmax(logits, dim=-1)": "logits"})),
    _lp("naive_logsumexp", "naive log(sum(exp(...)))",
        _lp_edit(**{"torch.logsumexp(log_w + log_n, dim=-1)": "torch.log((log_w + log_n).exp().sum(dim=-1))"})),
    _lp("naive_softmax_and_sum", "naive log(sum(exp(...)))",
        _lp_edit(**{"torch.log_softmax(logits, dim=-1)": "torch.log(logits.exp() / logits.exp().sum(-1, keepdim=True))",
                    "torch.logsumexp(log_w + log_n, dim=-1)": "torch.log((log_w.exp() * log_n.exp()).sum(dim=-1))"})),
    _lp("log_of_softmax", "log(softmax(logits)) underflows",
        _lp_edit(**{"torch.log_softmax(logits, dim=-1)": "torch.log(torch.softmax(logits, dim=-1))"})),
    _lp("max_instead_of_logsumexp", "`max` instead of `logsumexp`",
        _lp_edit(**{"torch.logsumexp(log_w + log_n, dim=-1)": "(log_w + log_n).max(dim=-1).values"})),
    _lp("mixture_per_dimension", "mixed each action dimension separately",
        _lp_edit(**{"    log_n = (-0.5 * z ** 2 - log_stds - 0.5 * math.log(2 * math.pi)).sum(dim=-1)\n"
                    "    return torch.logsumexp(log_w + log_n, dim=-1)\n":
                    "    log_n = -0.5 * z ** 2 - log_stds - 0.5 * math.log(2 * math.pi)\n"
                    "    return torch.logsumexp(log_w.unsqueeze(-1) + log_n, dim=1).sum(-1)\n"})),
    _lp("per_component_output", "logsumexp over the K components",
        _lp_edit(**{"return torch.logsumexp(log_w + log_n, dim=-1)": "return log_w + log_n"})),
    _lp("detached_from_graph", "no gradient reaches",
        _lp_edit(**{"return torch.logsumexp(log_w + log_n, dim=-1)":
                    "return torch.tensor(torch.logsumexp(log_w + log_n, dim=-1).tolist())"})),
    # ---------------------------------------------------------------- gmm_sample
    _s("always_most_likely", "takes the argmax", _s_edit(**{"torch.multinomial(probs, 1, generator=generator)": "probs.argmax(dim=-1, keepdim=True)"})),
    _s("component_per_dimension", "chose a component per dimension",
        "    B, K, D = means.shape\n"
        "    probs = torch.softmax(logits, dim=-1)\n"
        "    k = torch.multinomial(probs.repeat_interleave(D, 0), 1, generator=generator).view(B, 1, D)\n"
        "    mu = means.gather(1, k).squeeze(1)\n"
        "    std = log_stds.gather(1, k).squeeze(1).exp()\n"
        "    return mu + std * torch.randn(mu.shape, generator=generator)\n"),
    _s("ignores_generator", "ignores the generator",
        _s_edit(**{"torch.multinomial(probs, 1, generator=generator)": "torch.multinomial(probs, 1)",
                   "torch.randn(mu.shape, generator=generator)": "torch.randn(mu.shape)"})),
    _s("categorical_sample", "global RNG",
        _s_edit(**{"torch.multinomial(probs, 1, generator=generator)": "torch.distributions.Categorical(logits=logits).sample().unsqueeze(-1)"})),
    _s("weights_ignored", "weights are ignored",
        _s_edit(**{"torch.multinomial(probs, 1, generator=generator)": "torch.randint(0, K, (B, 1), generator=generator)"})),
    _s("std_used_as_log_std", "std used as log-std",
        _s_edit(**{"log_stds.gather(1, idx).squeeze(1).exp()": "log_stds.gather(1, idx).squeeze(1)"})),
    _s("no_noise", "no noise at all", _s_edit(**{"return mu + std * torch.randn(mu.shape, generator=generator)": "return mu + 0 * std"})),
    _s("uniform_noise", "uniform noise",
        _s_edit(**{"torch.randn(mu.shape, generator=generator)": "(torch.rand(mu.shape, generator=generator) - 0.5)"})),
    _s("one_draw_for_the_batch", "one draw for the whole batch",
        _s_edit(**{"k = torch.multinomial(probs, 1, generator=generator)": "k = torch.multinomial(probs[:1], 1, generator=generator).expand(B, 1)",
                   "torch.randn(mu.shape, generator=generator)": "torch.randn(1, D, generator=generator)"})),
    _s("naive_softmax", "naive exp(logits) / sum overflows",
        _s_edit(**{"torch.softmax(logits, dim=-1)": "logits.exp() / logits.exp().sum(-1, keepdim=True)"})),
    _s("softmax_wrong_axis", "wrong axis", _s_edit(**{"torch.softmax(logits, dim=-1)": "torch.softmax(logits, dim=0)"})),
)
