"""course-il reproduce: the claims report, its JSON, and what it does with unfinished notebooks."""

import json
from pathlib import Path

import pytest

from course_il.cli import main

ROOT = Path(__file__).resolve().parents[2]
EXPERIMENTS = ("bc_mode_averaging", "bc_highway", "gmm_obstacle", "gmm_highway", "binned_heads", "diffusion_heads",
               "diffusion_vs_gmm", "compounding_and_dagger", "pusht_heads")


def _claims(path: Path) -> dict:
    payload = json.loads(path.read_text())
    assert set(payload) >= {"claims", "profile", "impl", "seeds", "heads", "experiments", "jobs"}
    assert all(isinstance(s, float) and s >= 0 for s in payload["experiments"].values())
    for cid, claim in payload["claims"].items():
        assert set(claim) == {"goal", "measured", "holds", "points_right", "word"}, cid
        assert claim["holds"] in (True, False, None) and claim["goal"]
        assert claim["word"] in ("yes", "NO", "not run", "indicative (fast profile)")
    return payload["claims"]


def test_stub_notebooks_mark_claims_not_run(tmp_path, capsys):
    out = tmp_path / "results"
    code = main(["reproduce", "--fast", "--no-tour", "--impl", str(ROOT / "notebooks"), "--out", str(out),
                 "--json", str(tmp_path / "claims.json"), "--jobs", "1"])
    assert code == 0
    claims = _claims(tmp_path / "claims.json")
    assert set(json.loads((tmp_path / "claims.json").read_text())["experiments"]) == set(EXPERIMENTS)
    assert set(claims) >= {"C1", "C1b"}
    for cid in ("C1", "C1b", "C1-Highway"):
        assert claims[cid]["holds"] is None  # not run: neither "yes" nor "NO"
        assert "NotImplementedError" in claims[cid]["measured"]["error"]
    for cid in ("C3", "C8-PushT"):  # left to the default profile, saying why, whatever the notebooks hold
        assert claims[cid]["holds"] is None and claims[cid]["word"] == "not run"
        assert claims[cid]["measured"]["error"].startswith("not in the fast profile: the fast budget is too small")
    printed = capsys.readouterr().out
    assert "not run" in printed and " NO " not in printed
    assert "0/0 claims that ran hold" in printed and "not run" in printed.splitlines()[-1]
    report = (out / "report.md").read_text()
    assert "not run" in report and "**no**" not in report


def _usage_error(args: list[str], out: Path, capsys) -> str:
    """What ``course-il reproduce ARGS --out OUT`` prints to stderr as it exits with a usage error."""
    with pytest.raises(SystemExit):
        main(["reproduce", *args, "--out", str(out)])
    return capsys.readouterr().err


def test_seeds_option_is_validated(tmp_path, capsys):
    assert "--seeds takes integers" in _usage_error(["--seeds", "1,x"], tmp_path, capsys)
    assert "distinct" in _usage_error(["--seeds", "3,3"], tmp_path, capsys)


def test_list_names_every_experiment_and_its_claims(capsys):
    assert main(["reproduce", "--list"]) == 0
    out = capsys.readouterr().out
    assert "bc_mode_averaging" in out and "C1, C1b" in out and "C1-Highway" in out


def test_default_implementations_are_the_notebooks_without_solutions(tmp_path, monkeypatch, capsys):
    import shutil

    shutil.copytree(ROOT / "notebooks", tmp_path / "notebooks")
    monkeypatch.chdir(tmp_path)
    assert main(["reproduce", "--fast", "--no-tour", "--only", "bc_mode_averaging", "--out", "results", "--jobs", "1"]) == 0
    out = capsys.readouterr().out
    assert "implementations: notebooks/ (your own code" in out


def test_unknown_impl_folder_is_a_clear_error(tmp_path, capsys):
    assert main(["reproduce", "--impl", str(tmp_path / "nowhere"), "--out", str(tmp_path)]) == 2
    assert "not a folder of notebooks" in capsys.readouterr().err


def test_unknown_experiment_is_a_clear_error(tmp_path, capsys):
    assert main(["reproduce", "--only", "nope", "--out", str(tmp_path)]) == 2
    assert "unknown experiment nope" in capsys.readouterr().err


@pytest.mark.slow
@pytest.mark.requires_solutions("01_behavior_cloning")
def test_reference_solutions_reproduce_c1_and_c1b(tmp_path):
    out = tmp_path / "results"
    code = main(["reproduce", "--fast", "--no-tour", "--impl", str(ROOT / "solutions"), "--out", str(out),
                 "--only", "bc_mode_averaging", "--seeds", "20,21,22", "--json", str(tmp_path / "claims.json"),
                 "--jobs", "1"])
    assert code == 0
    claims = _claims(tmp_path / "claims.json")
    one = claims["C1"]["measured"]["one_demonstrator"]
    many = claims["C1"]["measured"]["many_demonstrators"]
    wide = claims["C1b"]["measured"]["many_demonstrators_4x_width"]
    assert one["rate"] >= 0.9 and many["rate"] <= 0.3 and wide["rate"] <= 0.3, (one, many, wide)
    assert claims["C1"]["holds"] and claims["C1b"]["holds"]
    for r in (one, many, wide):
        assert r["ci95"][0] <= r["rate"] <= r["ci95"][1]
        assert [s["seed"] for s in r["per_seed"]] == [20, 21, 22] and r["worst_seed"] in (20, 21, 22)
        assert r["worst_seed_rate"] in [s["rate"] for s in r["per_seed"]]
    assert one["worst_seed_rate"] == min(s["rate"] for s in one["per_seed"])
    assert many["worst_seed_rate"] == max(s["rate"] for s in many["per_seed"])  # the claim is that it stays low
    assert isinstance(many["worst_seed_fork_sides"], list)  # L/R counts per fork reached (often none)
    report = (out / "report.md").read_text()
    assert "C1b" in report and "c1_action_field.png" in report
    assert "Worst seed" in report and "sides per fork" in report and "Policy heads side by side" in report
    assert (out / "c1_action_field.png").stat().st_size > 10_000 and (out / "c1_rollouts.png").exists()


def test_worker_processes_give_the_same_claims_and_the_report_in_the_registrys_order(tmp_path):
    """Stub notebooks: every experiment fails fast in its worker, so this runs the pool, not the training."""
    SOME = ("pusht_heads", "bc_mode_averaging", "diffusion_vs_gmm", "gmm_obstacle")  # the last ends first
    runs = {}
    for jobs in ("1", "2"):
        out = tmp_path / jobs
        only = [a for name in SOME for a in ("--only", name)]
        assert main(["reproduce", "--fast", "--no-tour", "--impl", str(ROOT / "notebooks"), "--out", str(out),
                     "--json", str(out / "claims.json"), "--jobs", jobs, *only]) == 0
        payload = json.loads((out / "claims.json").read_text())
        runs[jobs] = ({cid: (c["holds"], c["measured"]) for cid, c in payload["claims"].items()},
                      list(payload["claims"]), list(payload["experiments"]), payload["jobs"])
    assert runs["1"][:3] == runs["2"][:3] and runs["2"][2] == [n for n in EXPERIMENTS if n in SOME]
    assert (runs["1"][3], runs["2"][3]) == (1, 2)


def test_jobs_follow_the_groups_that_share_trained_policies_longest_first():
    from course_il.reproduce import JOB_GROUPS, plan_jobs

    jobs = plan_jobs(list(EXPERIMENTS))
    assert sorted(n for job in jobs for n in job) == sorted(EXPERIMENTS)
    for group in JOB_GROUPS:
        assert tuple(n for n in group if n in EXPERIMENTS) in jobs  # in one worker, in their order
    assert jobs[:2] == [("pusht_heads",), ("gmm_highway", "diffusion_heads", "diffusion_vs_gmm")]  # unsharded
    assert plan_jobs(["diffusion_vs_gmm", "bc_highway"]) == [("diffusion_vs_gmm",), ("bc_highway",)]


def test_a_sharded_experiment_is_one_job_per_training_seed():
    from course_il.reproduce import Context, plan_jobs, shards
    from course_il.recipe import profile

    assert "pusht_heads" in shards()
    seeds_fn, _ = shards()["pusht_heads"]
    ctx = Context(impl=ROOT / "solutions", recipe=profile("default"), out_dir=ROOT / "results", profile="default")
    assert tuple(seeds_fn(ctx)) == (0, 1, 2)
    ctx.seeds_given = (40, 41, 42)
    assert tuple(seeds_fn(ctx)) == (40, 41, 42)
    jobs = plan_jobs(["bc_highway", "pusht_heads"], {"pusht_heads": (0, 1, 2)})
    assert jobs == [("pusht_heads@0",), ("pusht_heads@1",), ("pusht_heads@2",), ("bc_highway",)]  # 900 / 3 > 45


def test_a_fast_claim_that_points_the_right_way_is_indicative_not_no():
    from course_il.reproduce import Claim, holds_word

    short = Claim("C2-GMM", "goal", {}, False, "GMM 60% vs K=1 10%", points_right=True)
    wrong = Claim("C2-GMM", "goal", {}, False, "GMM 0% vs K=1 10%", points_right=False)
    assert holds_word(short, "fast") == "indicative (fast profile)"
    assert holds_word(short, "default") == holds_word(short, "full") == "NO"  # the claim's profiles: no excuse
    assert holds_word(wrong, "fast") == "NO"
    assert holds_word(Claim("x", "g", {}, True, "s"), "fast") == "yes"
    assert holds_word(Claim("x", "g", {}, None, "s"), "fast") == "not run"


def test_profile_options(tmp_path, capsys):
    assert "not allowed with argument" in _usage_error(["--fast", "--full"], tmp_path, capsys)
    assert "--jobs takes a whole number >= 1" in _usage_error(["--jobs", "0"], tmp_path, capsys)


def test_a_sharded_experiment_that_fails_says_why_as_in_one_worker(tmp_path):
    """Stub notebooks, the default profile: C8-PushT's seeds fail fast in their workers, and its claim is not
    run with the same reason as in one process; the time table names the seeds' jobs."""
    runs = {}
    for jobs in ("1", "2"):
        out = tmp_path / jobs
        assert main(["reproduce", "--no-tour", "--impl", str(ROOT / "notebooks"), "--out", str(out), "--json",
                     str(out / "claims.json"), "--jobs", jobs, "--only", "pusht_heads", "--only", "bc_highway"]) == 0
        payload = json.loads((out / "claims.json").read_text())
        runs[jobs] = {cid: (c["holds"], c["measured"]) for cid, c in payload["claims"].items()}
    assert runs["1"] == runs["2"] and runs["2"]["C8-PushT"][0] is None, runs
    assert "not done yet" in runs["2"]["C8-PushT"][1]["error"], runs
    assert "seeds in 3 jobs" in (tmp_path / "2" / "report.md").read_text()
