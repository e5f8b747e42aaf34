"""Wrong answers to notebook 04 (diffusion), each a mistake edited into a reference cell (``wrong/__init__.py``)."""

from __future__ import annotations

from autograder import checks_04
from wrong.build import Wrong, edited, solution_path

NOTEBOOK = "04_diffusion"
SOLUTION = SOLUTION_04 = solution_path(NOTEBOOK)
CHECKS = checks_04.CHECKS
UNITS = ("cosine_beta_schedule", "q_sample", "diffusion_loss", "ddpm_step", "ddpm_sample", "ddim_sample",
         "ddim_eta")
MINIMUM, NEIGHBOURS = 3, False  # not asserted: ddpm_sample runs the notebook's ddpm_step (test_checks_04.py)


_w = edited(SOLUTION)


_S, _Q, _L, _P, _D, _I = ("cosine_beta_schedule", "q_sample", "diffusion_loss", "ddpm_step", "ddpm_sample",
                          "ddim_sample")
_E = "ddim_eta"  # the check of ddim_sample with eta > 0: its wrong answers edit the ddim_sample cell

CORPUS: tuple[Wrong, ...] = (
    # ---------------------------------------------------------------- cosine_beta_schedule
    _w("schedule_not_clipped", _S, "not clipped", (".clamp(max=0.999)", "")),
    _w("schedule_clipped_at_0.99", _S, "clipped to 0.999", ("clamp(max=0.999)", "clamp(max=0.99)")),
    _w("schedule_returns_alpha_bar", _S, "that is alpha_bar",
       ("return betas.clamp(max=0.999).float()", "return alpha_bar[1:].float()")),
    _w("schedule_cos_not_squared", _S, "cos is not squared", ("math.pi / 2) ** 2", "math.pi / 2)")),
    _w("schedule_ignores_s", _S, "s is ignored", ("(grid / T + s) / (1 + s)", "(grid / T + 0.008) / (1 + 0.008)")),
    _w("schedule_without_offset", _S, "without the offset", ("(grid / T + s) / (1 + s)", "(grid / T)")),
    _w("schedule_grid_of_T_points", _S, "T - 1 values", ("torch.arange(T + 1,", "torch.arange(T,")),
    _w("schedule_linear", _S, "linear schedule",
       ("return betas.clamp(max=0.999).float()", "return torch.linspace(1e-4, 0.02, T)")),
    # ---------------------------------------------------------------- q_sample
    _w("q_no_square_roots", _Q, "without square roots",
       ("ab.sqrt() * x0 + (1 - ab).sqrt() * noise", "ab * x0 + (1 - ab) * noise")),
    _w("q_swapped_coefficients", _Q, "swapped coefficients",
       ("ab.sqrt() * x0 + (1 - ab).sqrt() * noise", "(1 - ab).sqrt() * x0 + ab.sqrt() * noise")),
    _w("q_no_trailing_dim", _Q, "trailing dimension", ("alphas_cumprod[t].unsqueeze(-1)", "alphas_cumprod[t]")),
    _w("q_off_by_one", _Q, "off by one", ("alphas_cumprod[t].unsqueeze(-1)", "alphas_cumprod[t - 1].unsqueeze(-1)")),
    _w("q_one_minus_sqrt", _Q, "1 - sqrt(alpha_bar)", ("(1 - ab).sqrt() * noise", "(1 - ab.sqrt()) * noise")),
    # ---------------------------------------------------------------- diffusion_loss
    _w("loss_t_from_one", _L, "drawn from 1..", ("torch.randint(0, T,", "torch.randint(1, T,")),
    _w("loss_global_rng", _L, "global random generator",
       ("(act.shape[0],), generator=generator)", "(act.shape[0],))"),
       ("torch.randn(act.shape, generator=generator)", "torch.randn(act.shape)")),
    _w("loss_mean_over_all_elements", _L, "averaged over all B*D", (".sum(dim=-1).mean()", ".mean()")),
    _w("loss_target_is_the_action", _L, "clean action", ("- noise) ** 2", "- act) ** 2")),
    _w("loss_model_sees_clean_action", _L, "clean actions, not the noised", ("eps_model(obs, x_t, t)", "eps_model(obs, act, t)")),
    _w("loss_one_t_per_batch", _L, "one timestep for the whole batch",
       ("torch.randint(0, T, (act.shape[0],), generator=generator)",
        "torch.randint(0, T, (1,), generator=generator).expand(act.shape[0])")),
    _w("loss_uniform_noise", _L, "uniform", ("torch.randn(act.shape", "torch.rand(act.shape")),
    _w("loss_detached", _L, "not connected", ("eps_model(obs, x_t, t) - noise", "eps_model(obs, x_t, t).detach() - noise")),
    _w("loss_noise_drawn_first", _L, "draw in this order",
       ("    t = torch.randint(0, T, (act.shape[0],), generator=generator)            # (B,)\n"
        "    noise = torch.randn(act.shape, generator=generator)                      # (B, D)\n",
        "    noise = torch.randn(act.shape, generator=generator)\n"
        "    t = torch.randint(0, T, (act.shape[0],), generator=generator)\n")),
    # ---------------------------------------------------------------- ddpm_step
    _w("step_variance_beta", _P, "variance beta_t", ("var = (1 - ab_prev) / (1 - ab) * beta", "var = beta")),
    _w("step_wraps_around_at_t0", _P, "LAST element",
       ("    if t == 0:\n        return mean                                                           # the last step adds no noise\n", "")),
    _w("step_alphas_for_alphas_cumprod", _P, "in place of alphas_cumprod",
       ("beta, ab = betas[t], alphas_cumprod[t]", "beta, ab = betas[t], 1 - betas[t]"),
       ("ab_prev = alphas_cumprod[t - 1]", "ab_prev = 1 - betas[t - 1]")),
    _w("step_variance_as_std", _P, "by the variance", ("mean + var.sqrt() * noise", "mean + var * noise")),
    _w("step_no_one_over_sqrt_alpha", _P, "1 / sqrt(alpha_t)", (") / (1 - beta).sqrt()", ")")),
    _w("step_eps_coefficient_no_sqrt", _P, "wrong posterior mean", ("beta / (1 - ab).sqrt() * eps", "beta / (1 - ab) * eps")),
    _w("step_ratio_upside_down", _P, "upside down", ("var = (1 - ab_prev) / (1 - ab) * beta", "var = (1 - ab) / (1 - ab_prev) * beta")),
    # the contract hands eps_model t_batch = torch.full((B,), t, dtype=torch.long)
    _w("step_float_timesteps", _P, "int64 tensor",
       ("t_batch = torch.full((x_t.shape[0],), t, dtype=torch.long)", "t_batch = torch.full((x_t.shape[0],), float(t))")),
    _w("step_int32_timesteps", _P, "int64 tensor",
       ("t_batch = torch.full((x_t.shape[0],), t, dtype=torch.long)",
        "t_batch = torch.full((x_t.shape[0],), t, dtype=torch.int32)")),
    _w("step_python_int_timestep", _P, "int64 tensor", ("eps = eps_model(obs, x_t, t_batch)", "eps = eps_model(obs, x_t, t)")),
    # ---------------------------------------------------------------- ddpm_sample
    _w("ddpm_forward_order", _D, "run forwards", ("reversed(range(betas.shape[0]))", "range(betas.shape[0])")),
    _w("ddpm_alphas_for_alphas_cumprod", _D, "cumulative product",
       ("alphas_cumprod = torch.cumprod(1 - betas, dim=0)", "alphas_cumprod = 1 - betas")),
    _w("ddpm_skips_t0", _D, "denoising steps for T", ("reversed(range(betas.shape[0]))", "reversed(range(1, betas.shape[0]))")),
    _w("ddpm_global_rng", _D, "global random generator",
       ("noise = torch.randn((B, act_dim), generator=generator) if", "noise = torch.randn((B, act_dim)) if")),
    _w("ddpm_same_noise_every_step", _D, "between the modes",
       ("    for t in reversed(range(betas.shape[0])):                                 # T-1, ..., 0\n"
        "        noise = torch.randn((B, act_dim), generator=generator) if t > 0 else torch.zeros_like(x)\n",
        "    step_noise = torch.randn((B, act_dim), generator=generator)\n"
        "    for t in reversed(range(betas.shape[0])):\n"
        "        noise = step_noise if t > 0 else torch.zeros_like(x)\n")),
    _w("ddpm_starts_from_zeros", _D, "draws of the reference",
       ("x = torch.randn((B, act_dim), generator=generator)                        # x_{T-1}: pure noise",
        "x = torch.zeros((B, act_dim))")),
    # ---------------------------------------------------------------- ddim_sample
    _w("ddim_forward_order", _I, "run forwards", ("torch.linspace(T - 1, 0, n_steps)", "torch.linspace(0, T - 1, n_steps)")),
    _w("ddim_previous_is_t_minus_1", _I, "next timestep in the subset",
       ("ab_next = alphas_cumprod[timesteps[i + 1]] if i + 1 < len(timesteps) else torch.ones(())",
        "ab_next = alphas_cumprod[t - 1] if t > 0 else torch.ones(())")),
    _w("ddim_leading_spacing", _I, "first step must be at t = T-1",
       ("torch.linspace(T - 1, 0, n_steps).round().long().tolist()", "list(range(0, T, T // n_steps))[::-1]")),
    _w("ddim_stops_before_t0", _I, "last step must be at t = 0",
       ("torch.linspace(T - 1, 0, n_steps)", "torch.linspace(T - 1, T // n_steps, n_steps)")),
    _w("ddim_adds_fresh_noise", _I, "deterministic given x_T",
       ("x = ab_next.sqrt() * x0_hat + (1 - ab_next - sigma ** 2).clamp(min=0).sqrt() * eps",
        "x = ab_next.sqrt() * x0_hat + (1 - ab_next - sigma ** 2).clamp(min=0).sqrt() * eps"
        " + 0.02 * torch.randn(x.shape, generator=generator)")),
    _w("ddim_global_rng", _I, "global random generator",
       ("x = torch.randn((B, act_dim), generator=generator)", "x = torch.randn((B, act_dim))")),
    # x0_hat is not clipped: the kit's standardised actions go beyond +-1
    _w("ddim_clips_x0_hat", _I, "clipped to [-1, 1]",
       ("x0_hat = (x - (1 - ab).sqrt() * eps) / ab.sqrt()", "x0_hat = ((x - (1 - ab).sqrt() * eps) / ab.sqrt()).clamp(-1, 1)")),
    _w("ddim_clips_the_samples", _I, "every sample lies in [-1, 1]", ("    return x", "    return x.clamp(-1.0, 1.0)")),
    # ---------------------------------------------------------------- ddim_sample with eta (check ddim_eta)
    # the deterministic DDIM of the contract before eta: it keeps its points on ddim_sample (test_checks_04.py)
    _w("eta_not_in_signature", _I, "add eta=0.0 to the signature",
       ("generator: torch.Generator | None = None, eta: float = 0.0)", "generator: torch.Generator | None = None)"),
       ("    sigma = eta *", "    eta = 0.0\n        sigma = eta *"), check=_E),
    _w("eta_sigma_without_sqrt", _I, "without the square root",
       ("sigma = eta * ((1 - ab_next) / (1 - ab)).sqrt() * (1 - ab / ab_next).sqrt()",
        "sigma = eta * ((1 - ab_next) / (1 - ab)) * (1 - ab / ab_next)"), check=_E),
    _w("eta_noise_at_the_last_step", _I, "at the last step too",
       ("if eta > 0 and i + 1 < len(timesteps):", "if eta > 0:"), check=_E),
    _w("eta_noise_drawn_at_eta_0", _I, "with eta = 0 draw the starting noise only",
       ("if eta > 0 and i + 1 < len(timesteps):", "if i + 1 < len(timesteps):"), check=_E),
    _w("eta_eps_coefficient_unchanged", _I, "sqrt(1 - ab_t' - sigma_t^2)",
       ("(1 - ab_next - sigma ** 2).clamp(min=0).sqrt() * eps", "(1 - ab_next).sqrt() * eps"), check=_E),
    _w("eta_global_rng", _I, "not from the generator",
       ("x = x + sigma * torch.randn((B, act_dim), generator=generator)", "x = x + sigma * torch.randn((B, act_dim))"),
       check=_E),
    _w("eta_fresh_generator", _I, "not from the generator",
       ("x = x + sigma * torch.randn((B, act_dim), generator=generator)",
        "x = x + sigma * torch.randn((B, act_dim), generator=torch.Generator().manual_seed(t))"), check=_E),
    _w("eta_ignored", _I, "eta is ignored",
       ("        if eta > 0 and i + 1 < len(timesteps):                                # eta = 0: no noise\n"
        "            x = x + sigma * torch.randn((B, act_dim), generator=generator)\n", ""),
       ("sigma = eta * ", "sigma = 0 * "), check=_E),
    _w("eta_start_from_global_rng", _I, "starting noise from the generator",
       ("x = torch.randn((B, act_dim), generator=generator)", "x = torch.randn((B, act_dim))"), check=_E),
    _w("eta_squared_in_sigma", _I, "scaled by",
       ("sigma = eta * ", "sigma = eta ** 2 * "), check=_E),
)

# correct ddpm_step and ddim_sample written another way (whole cells): the checks must accept them
RIGHT: dict[str, dict[str, str]] = {
    # the posterior mean from the predicted x0 (diffusers' form), t_batch from ones
    "ddpm_step_via_x0": {_P: '''
import torch


def ddpm_step(eps_model, obs, x_t, t, betas, alphas_cumprod, noise):
    t_batch = t * torch.ones(x_t.shape[0], dtype=torch.long)
    eps = eps_model(obs, x_t, t_batch)
    ab = alphas_cumprod[t]
    ab_prev = alphas_cumprod[t - 1] if t > 0 else torch.tensor(1.0)
    alpha = 1 - betas[t]
    x0 = (x_t - (1 - ab).sqrt() * eps) / ab.sqrt()                   # not clipped
    mean = ab_prev.sqrt() * betas[t] / (1 - ab) * x0 + alpha.sqrt() * (1 - ab_prev) / (1 - ab) * x_t
    if t == 0:
        return mean
    return mean + ((1 - ab_prev) / (1 - ab) * betas[t]).sqrt() * noise
'''},
    # DDIM's update written on x and eps directly, the timesteps as Python ints, every step's noise drawn up front
    # (the same draws in the same order: the model draws nothing from the generator)
    "ddim_eps_form": {_I: '''
import torch


def ddim_sample(eps_model, obs, act_dim, alphas_cumprod, n_steps, generator=None, eta=0.0):
    T, B = len(alphas_cumprod), obs.shape[0]
    steps = [int(v) for v in torch.linspace(T - 1, 0, n_steps).round().long()]
    x = torch.randn((B, act_dim), generator=generator)
    zs = [torch.randn((B, act_dim), generator=generator) for _ in steps[1:]] if eta > 0 else []
    for i, (t, nxt) in enumerate(zip(steps, steps[1:] + [None])):
        ab = alphas_cumprod[t]
        ab_next = alphas_cumprod[nxt] if nxt is not None else torch.tensor(1.0)
        var = eta ** 2 * (1 - ab_next) / (1 - ab) * (1 - ab / ab_next)
        eps = eps_model(obs, x, torch.full((B,), t, dtype=torch.long))
        x = (ab_next / ab).sqrt() * x + ((1 - ab_next - var).clamp(min=0).sqrt() - (ab_next * (1 - ab) / ab).sqrt()) * eps
        if zs and nxt is not None:
            x = x + var.sqrt() * zs[i]
    return x
'''},
    # sigma as sqrt(1 - ab') / sqrt(1 - ab) * sqrt(1 - ab / ab') * eta, the noise added before the eps term
    "ddim_eta_sigma_other_form": {_I: '''
import torch


def ddim_sample(eps_model, obs, act_dim, alphas_cumprod, n_steps, generator=None, eta=0.0):
    T, B = alphas_cumprod.shape[0], obs.shape[0]
    timesteps = torch.linspace(T - 1, 0, n_steps).round().long()
    x = torch.randn((B, act_dim), generator=generator)
    for i in range(n_steps):
        t = int(timesteps[i])
        last = i == n_steps - 1
        ab = alphas_cumprod[t]
        ab_next = torch.tensor(1.0) if last else alphas_cumprod[int(timesteps[i + 1])]
        eps = eps_model(obs, x, t * torch.ones(B, dtype=torch.long))
        sigma = (1 - ab_next).sqrt() / (1 - ab).sqrt() * (1 - ab / ab_next).sqrt() * eta
        x0_hat = (x - (1 - ab).sqrt() * eps) / ab.sqrt()
        noise = sigma * torch.randn((B, act_dim), generator=generator) if eta != 0 and not last else 0.0
        x = ab_next.sqrt() * x0_hat + noise + torch.sqrt(torch.clamp(1 - ab_next - sigma ** 2, min=0.0)) * eps
    return x
'''},
}
