"""Wrong answers to notebook 03 (binned actions), each a cell written out with a mistake (``wrong/__init__.py``)."""

from __future__ import annotations

from functools import partial

from autograder import checks_03
from wrong.build import Wrong, edit, solution_path, written

NOTEBOOK = "03_autoregressive"
SOLUTION, CHECKS = solution_path(NOTEBOOK), checks_03.CHECKS
UNITS = ("discretize", "ar_log_prob", "ar_sample")
MINIMUM, NEIGHBOURS = 5, True


_DISC = "import torch\n\ndef discretize(act, low, high, n_bins):\n"
_disc = written("discretize", _DISC)
# discretize's check judges undiscretize too
_undisc = written("undiscretize", "import torch\n\ndef undiscretize(bins, low, high, n_bins):\n", check="discretize")
_lp = written("ar_log_prob", "import torch\n\ndef ar_log_prob(logits_fn, obs, bins):\n")
_sample = written("ar_sample", "import torch\n\ndef ar_sample(logits_fn, obs, n_dims, generator=None, temperature=1.0):\n")


_GOOD_LP = """\
    log_prob = torch.zeros(obs.shape[0])
    for d in range(bins.shape[1]):
        logits = logits_fn(obs, bins[:, :d])
        log_p = torch.log_softmax(logits, dim=-1)
        log_prob = log_prob + log_p.gather(1, bins[:, d:d + 1]).squeeze(1)
    return log_prob
"""

_GOOD_SAMPLE = """\
    bins = torch.zeros(obs.shape[0], 0, dtype=torch.long)
    for _ in range(n_dims):
        logits = logits_fn(obs, bins)
        if temperature == 0:
            b = logits.argmax(dim=-1, keepdim=True)
        else:
            probs = torch.softmax(logits / temperature, dim=-1)
            b = torch.multinomial(probs, 1, generator=generator)
        bins = torch.cat([bins, b], dim=1)
    return bins
"""


_lp_edit = partial(edit, _GOOD_LP)  # _GOOD_LP with old=new edits


_sample_edit = partial(edit, _GOOD_SAMPLE)  # _GOOD_SAMPLE with old=new edits


CORPUS: tuple[Wrong, ...] = (
    # ---------------------------------------------------------------- discretize
    _disc("round_instead_of_floor", "round instead of floor",
          "    w = (high - low) / n_bins\n    return torch.round((act - low) / w).clamp(0, n_bins - 1).long()\n"),
    _disc("no_clamping", "no clamping",
          "    w = (high - low) / n_bins\n    return torch.floor((act - low) / w).long()\n"),
    _disc("bucketize_all_edges", "off-by-one bin edges",
          "    cols = []\n"
          "    for d in range(act.shape[1]):\n"
          "        edges = torch.linspace(float(low[d]), float(high[d]), n_bins + 1)\n"
          "        cols.append(torch.bucketize(act[:, d].contiguous(), edges, right=True))\n"
          "    return torch.stack(cols, dim=1).clamp(0, n_bins - 1)\n"),
    _disc("n_minus_one_widths", "n_bins - 1 widths",
          "    w = (high - low) / max(n_bins - 1, 1)\n    return torch.floor((act - low) / w).clamp(0, n_bins - 1).long()\n"),
    _disc("clamp_to_n_bins", "clamp to n_bins instead of n_bins - 1",
          "    w = (high - low) / n_bins\n    return torch.floor((act - low) / w).clamp(0, n_bins).long()\n"),
    _disc("float_bins", "dtype long",
          "    w = (high - low) / n_bins\n    return torch.floor((act - low) / w).clamp(0, n_bins - 1)\n"),
    _disc("first_dim_bounds", "bounds of the first dimension",
          "    w = (high[0] - low[0]) / n_bins\n    return torch.floor((act - low[0]) / w).clamp(0, n_bins - 1).long()\n"),
    _disc("clamp_values_not_bins", "n_bins - 1",  # clamps the action into the box, then `high` lands in bin N
          "    w = (high - low) / n_bins\n"
          "    a = torch.max(torch.min(act, high), low)\n"
          "    return torch.floor((a - low) / w).long()\n"),
    # a value exactly on an inner edge low + i*w belongs to bin i (bins are closed on the left)
    _disc("bucketize_edge_to_lower_bin", "inner bin edge",
          "    w = (high - low) / n_bins\n"
          "    inner = low[None, :] + torch.arange(1, n_bins)[:, None] * w[None, :]      # (N - 1, D)\n"
          "    cols = [torch.bucketize(act[:, d].contiguous(), inner[:, d].contiguous()) for d in range(act.shape[1])]\n"
          "    return torch.stack(cols, dim=1).long()\n"),
    _disc("ceil_minus_one", "inner bin edge",
          "    w = (high - low) / n_bins\n    return (torch.ceil((act - low) / w) - 1).clamp(0, n_bins - 1).long()\n"),
    _disc("edge_counting_strict", "inner bin edge",  # counts the edges strictly below the value
          "    w = (high - low) / n_bins\n"
          "    inner = low + torch.arange(1, n_bins)[:, None, None] * w                  # (N - 1, 1, D)\n"
          "    return (act[None] > inner).sum(0).long()\n"),
    # ---------------------------------------------------------------- undiscretize
    _undisc("left_edges", "shifted by half a bin",
            "    return low + bins.float() * (high - low) / n_bins\n"),
    _undisc("right_edges", "shifted by half a bin",
            "    return low + (bins.float() + 1) * (high - low) / n_bins\n"),
    _undisc("linspace_centres", "linspace",
            "    return low + bins.float() * (high - low) / (n_bins - 1)\n"),
    _undisc("first_dim_centres", "bounds of the first dimension",
            "    return low[0] + (bins.float() + 0.5) * (high[0] - low[0]) / n_bins\n"),
    _undisc("integer_centres", "floating-point",
            "    return (low + (bins + 0.5) * (high - low) / n_bins).long()\n"),
    # ---------------------------------------------------------------- ar_log_prob
    _lp("log_softmax_over_batch", "batch axis", _lp_edit(**{"dim=-1": "dim=0"})),
    _lp("teacher_forcing_with_predictions", "predicted bins",
        "    log_prob = torch.zeros(obs.shape[0])\n"
        "    prev = torch.zeros(obs.shape[0], 0, dtype=torch.long)\n"
        "    for d in range(bins.shape[1]):\n"
        "        logits = logits_fn(obs, prev)\n"
        "        log_p = torch.log_softmax(logits, dim=-1)\n"
        "        log_prob = log_prob + log_p.gather(1, bins[:, d:d + 1]).squeeze(1)\n"
        "        prev = torch.cat([prev, logits.argmax(dim=-1, keepdim=True)], dim=1)\n"
        "    return log_prob\n"),
    _lp("zeros_as_earlier_bins", "zeros",
        _lp_edit(**{"logits_fn(obs, bins[:, :d])": "logits_fn(obs, torch.zeros_like(bins[:, :d]))"})),
    _lp("raw_logits", "raw logits", _lp_edit(**{"torch.log_softmax(logits, dim=-1)": "logits"})),
    _lp("mean_over_dimensions", "averaged", _lp_edit(**{"return log_prob": "return log_prob / bins.shape[1]"})),
    _lp("detached", "not connected", _lp_edit(**{"log_p = torch.log_softmax(logits, dim=-1)":
                                                 "log_p = torch.log_softmax(logits.detach(), dim=-1)"})),
    _lp("per_dimension", "one log-probability per dimension",
        "    cols = []\n"
        "    for d in range(bins.shape[1]):\n"
        "        log_p = torch.log_softmax(logits_fn(obs, bins[:, :d]), dim=-1)\n"
        "        cols.append(log_p.gather(1, bins[:, d:d + 1]))\n"
        "    return torch.cat(cols, dim=1)\n"),
    _lp("negative_log_likelihood", "negative log-likelihood", _lp_edit(**{"return log_prob": "return -log_prob"})),
    # ---------------------------------------------------------------- ar_sample
    _sample("no_feedback_zeros", "without feeding back",
            _sample_edit(**{"logits = logits_fn(obs, bins)": "logits = logits_fn(obs, torch.zeros_like(bins))"})),
    _sample("first_call_logits_only", "first",
            "    logits = logits_fn(obs, torch.zeros(obs.shape[0], 0, dtype=torch.long))\n"
            "    cols = []\n"
            "    for _ in range(n_dims):\n"
            "        if temperature == 0:\n"
            "            cols.append(logits.argmax(dim=-1, keepdim=True))\n"
            "        else:\n"
            "            probs = torch.softmax(logits / temperature, dim=-1)\n"
            "            cols.append(torch.multinomial(probs, 1, generator=generator))\n"
            "    return torch.cat(cols, dim=1)\n"),
    _sample("temperature_after_softmax", "after the softmax",
            _sample_edit(**{"torch.softmax(logits / temperature, dim=-1)": "torch.softmax(logits, dim=-1) / temperature"})),
    _sample("ignores_generator", "same seed",
            _sample_edit(**{"generator=generator)": "generator=None)"})),
    _sample("categorical_without_generator", "same seed",
            _sample_edit(**{"probs = torch.softmax(logits / temperature, dim=-1)\n            b = torch.multinomial(probs, 1, generator=generator)":
                            "b = torch.distributions.Categorical(logits=logits / temperature).sample().unsqueeze(1)"})),
    _sample("temperature_multiplies", "softmax(logits / temperature)",
            _sample_edit(**{"if temperature == 0:": "if False:", "logits / temperature": "logits * temperature"})),
    _sample("always_argmax", "do not follow", _sample_edit(**{"if temperature == 0:": "if True:"})),
    _sample("float_sampled_bins", "dtype long", _sample_edit(**{"bins = torch.cat([bins, b], dim=1)":
                                                        "bins = torch.cat([bins.float(), b.float()], dim=1)",
                                                        "logits = logits_fn(obs, bins)": "logits = logits_fn(obs, bins.long())"})),
)

# correct answers written another way, which the checks must accept: name -> {cell: code}
_RIGHT_DISCRETIZE: dict[str, str] = {
    # discretize written another way: each must put a value on an inner edge low + i*w into bin i
    "bucketize_right": _DISC +
        "    w = (high - low) / n_bins\n"
        "    inner = low[None, :] + torch.arange(1, n_bins)[:, None] * w[None, :]      # (N - 1, D)\n"
        "    cols = [torch.bucketize(act[:, d].contiguous(), inner[:, d].contiguous(), right=True)\n"
        "            for d in range(act.shape[1])]\n"
        "    return torch.stack(cols, dim=1).long()\n",
    "edge_counting": _DISC +
        "    w = (high - low) / n_bins\n"
        "    inner = low + torch.arange(1, n_bins)[:, None, None] * w                  # (N - 1, 1, D)\n"
        "    return (act[None] >= inner).sum(0).long()\n",
    "fraction_of_the_range": _DISC +
        "    frac = (act - low) / (high - low)\n"
        "    return torch.clamp((frac * n_bins).floor(), min=0, max=n_bins - 1).to(torch.int64)\n",
}
RIGHT: dict[str, dict[str, str]] = {name: {"discretize": code} for name, code in _RIGHT_DISCRETIZE.items()}
