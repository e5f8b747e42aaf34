"""Notebook 07's experiment (C8-PushT, C3-PushT) end to end in its fast profile: claims, report sections, figure,
GIFs; C3-PushT's verdict on made-up runs."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from course_il.experiments import pusht
from course_il.pusht_heads import HEADS
from course_il.reproduce import Context, registry

pytestmark = pytest.mark.requires_solutions


def test_the_experiment_is_registered() -> None:
    experiments, claims, goals = registry()
    assert claims["pusht_heads"] == ("C8-PushT", "C3-PushT") and "0.90" in goals["C8-PushT"]
    assert "held-out NLL" in goals["C3-PushT"]


def test_pooled_coverage_has_an_interval_and_the_worst_seed() -> None:
    runs = [{"seed": s, "max_coverage": list(v), "final_coverage": list(v), "successes": 1, "episodes": 4,
             "train_s": 1.0, "ms_per_action": 0.1, "plans_per_step": 1.0}
            for s, v in ((10, (0.9, 0.8, 0.7, 1.0)), (11, (0.1, 0.2, 0.3, 0.2)))]
    p = pusht.pooled_coverage(runs)
    assert p["mean"] == pytest.approx(0.525) and p["worst_seed"] == 11 and p["worst_seed_mean"] == pytest.approx(0.2)
    assert 0 <= p["ci95"][0] < p["mean"] < p["ci95"][1] <= 1 and p["success"] == pytest.approx(0.25)
    assert pusht.mean_ci([0.0, 0.0, 0.1]) [1] == 0.0  # clipped at 0: coverage is never negative


@pytest.mark.slow
def test_fast_profile_runs_and_reports(tmp_path: Path) -> None:
    from course_il.recipe import FAST

    root = Path(__file__).resolve().parents[2]
    ctx = Context(impl=root / "solutions", recipe=FAST.with_seeds((0,)), out_dir=tmp_path, profile="fast")
    claim, c3 = pusht.pusht_heads(ctx)
    assert claim.id == "C8-PushT" and claim.holds in (True, False)
    r = ctx.recipe_for("pusht")
    assert c3.id == "C3-PushT" and c3.holds in (True, False) and set(c3.measured["gap"]) == {"many", "one"}
    assert all(k in r.chunk_components for k in c3.measured["K"]["many"] + c3.measured["K"]["one"])
    assert "C3-PushT" in ctx.sections[1] and "K per seed" in ctx.sections[1]
    assert set(HEADS) <= set(claim.measured)
    for head in HEADS:
        m = claim.measured[head]
        assert 0 <= m["ci95"][0] <= m["mean"] <= m["ci95"][1] <= 1 and m["episodes"] == ctx.recipe_for("pusht").n_eval
    assert np.isclose(claim.measured["diffusion, chunks"]["plans_per_step"], 1 / ctx.recipe_for("pusht").action_horizon,
                      atol=0.05)
    assert len(ctx.heads) == len(HEADS) and "C8-PushT" in ctx.sections[0]
    for name in ("c8_pusht_heads.png", "c8_pusht_expert.gif", "c8_pusht_diffusion.gif"):
        assert (tmp_path / name).stat().st_size > 1000, name
        assert name in ctx.sections[0]


@pytest.mark.slow
def test_seeds_run_apart_pool_to_the_same_claim(tmp_path: Path) -> None:
    """``course-il reproduce --jobs N`` runs each training seed of C8-PushT in a worker of its own
    (``pusht.SHARDS``): pooled, the seeds give the claim one process gives."""
    from course_il.recipe import FAST

    root = Path(__file__).resolve().parents[2]

    def ctx(out: str, **kw) -> Context:
        (tmp_path / out).mkdir(exist_ok=True)
        return Context(impl=root / "solutions", recipe=FAST.with_seeds((0, 1)), out_dir=tmp_path / out,
                       profile="fast", seeds_given=(0, 1), **kw)

    whole, whole_c3 = pusht.pusht_heads(ctx("whole"))
    parts = {seed: pusht.pusht_seed(ctx(f"seed{seed}"), seed) for seed in (0, 1)}  # fresh contexts, as workers
    assert parts[0]["figures"] and not parts[1]["figures"]  # the first seed renders the rollouts
    pooled_ctx = ctx("seed0", shard_results={"pusht_heads": parts})
    pooled, pooled_c3 = pusht.pusht_heads(pooled_ctx)
    def untimed(measured: dict) -> dict:  # the seconds differ from run to run, the numbers must not
        return {h: {k: v for k, v in m.items() if k not in ("train_s", "ms_per_action")} if isinstance(m, dict) else m
                for h, m in measured.items()}

    assert untimed(pooled.measured) == untimed(whole.measured) and pooled.summary == whole.summary
    assert pooled_c3.summary == whole_c3.summary
    assert "c8_pusht_diffusion.gif" in pooled_ctx.sections[0]


def _runs(means: dict[str, float], seeds=(10, 11), k: int = 5) -> dict:
    """Made-up per-seed runs of the heads ``means`` (head -> mean max coverage), four episodes each."""
    def run(seed, head, m):
        out = {"seed": seed, "max_coverage": [m - 0.01, m + 0.01, m, m], "final_coverage": [m] * 4, "successes": 1,
               "episodes": 4, "train_s": 1.0, "ms_per_action": 0.1, "plans_per_step": 1.0}
        return out | ({"selection": {"K": k, "val_nll": {k: -1.0}}} if head == "GMM, chunks" else {})
    return {seed: {h: run(seed, h, m) for h, m in means.items()} for seed in seeds}


@pytest.mark.parametrize("many, one, holds", [
    ({"diffusion, chunks": 0.88, "GMM, chunks": 0.80}, {"diffusion, chunks": 0.92, "GMM, chunks": 0.90}, True),
    # diffusion ahead on many demonstrators, but by less than on one: the lecture's "gap widens" fails
    ({"diffusion, chunks": 0.88, "GMM, chunks": 0.86}, {"diffusion, chunks": 0.92, "GMM, chunks": 0.85}, False),
    # the mixture ahead on many demonstrators
    ({"diffusion, chunks": 0.80, "GMM, chunks": 0.86}, {"diffusion, chunks": 0.92, "GMM, chunks": 0.99}, False),
])
def test_c3_pusht_compares_the_gaps_of_the_two_mixes(tmp_path: Path, many, one, holds) -> None:
    from course_il.policies.chunked import PUSHT_FULL

    r = PUSHT_FULL.replace(train_seeds=(10, 11), heads=("GMM, chunks", "diffusion, chunks"), first_seed_only=(),
                           one_demo_heads=("GMM, chunks", "diffusion, chunks"))
    many_runs, one_runs = _runs(many), _runs(one, k=2)
    per_seed = {s: {"runs": many_runs[s], "one": one_runs[s]} for s in r.train_seeds}
    rates = {h: pusht.pooled_coverage([many_runs[s][h] for s in r.train_seeds]) for h in many}
    ctx = Context(impl=tmp_path, recipe=r, out_dir=tmp_path)
    claim = pusht.c3_pusht(ctx, r, per_seed, rates)
    gap_many, gap_one = (many["diffusion, chunks"] - many["GMM, chunks"]), (one["diffusion, chunks"] - one["GMM, chunks"])
    assert claim.holds is holds and claim.points_right is (gap_many > 0)
    assert claim.measured["gap"] == pytest.approx({"many": gap_many, "one": gap_one})
    assert claim.measured["K"] == {"many": [5, 5], "one": [2, 2]}
    assert f"{gap_many:+.3f}" in claim.summary and "K per seed" in ctx.sections[0]
    # PUSHT_FULL has one candidate K: the section says it was not chosen per seed
    assert "K = 20 components, trained on every demonstration" in ctx.sections[0]
    several = r.replace(chunk_components=(5, 20))
    pusht.c3_pusht(ctx, several, per_seed, rates)
    assert "chosen per seed among (5, 20)" in ctx.sections[1] and "trained again on every" in ctx.sections[1]


def test_c3_pusht_says_when_the_recipe_does_not_measure_it(tmp_path: Path) -> None:
    from course_il.policies.chunked import PUSHT_FULL

    r = PUSHT_FULL.replace(one_demo_heads=())
    claim = pusht.c3_pusht(Context(impl=tmp_path, recipe=r, out_dir=tmp_path), r, {}, {})
    assert claim.holds is None and "one mix only" in claim.summary and "GMM, chunks" in claim.measured["error"]
