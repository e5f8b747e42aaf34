"""course-il reproduce: the claims report, its JSON, and what it does with unfinished notebooks."""

import json
from pathlib import Path

import pytest

from course_il.cli import main

ROOT = Path(__file__).resolve().parents[1]


def _claims(path: Path) -> dict:
    payload = json.loads(path.read_text())
    assert set(payload) >= {"claims", "profile", "impl", "seeds", "heads"}
    for cid, claim in payload["claims"].items():
        assert set(claim) == {"goal", "measured", "holds"}, cid
        assert claim["holds"] in (True, False, None) and claim["goal"]
    return payload["claims"]


def test_stub_notebooks_mark_claims_not_run(tmp_path, capsys):
    out = tmp_path / "results"
    code = main(["reproduce", "--fast", "--no-tour", "--impl", str(ROOT / "notebooks"), "--out", str(out),
                 "--json", str(tmp_path / "claims.json")])
    assert code == 0
    claims = _claims(tmp_path / "claims.json")
    assert set(claims) >= {"C1", "C1b"}
    for cid in ("C1", "C1b", "C1-Highway"):
        assert claims[cid]["holds"] is None  # not run: neither "yes" nor "NO"
        assert "NotImplementedError" in claims[cid]["measured"]["error"]
    printed = capsys.readouterr().out
    assert "not run" in printed and " NO " not in printed
    assert "0/0 claims that ran hold" in printed and "not run" in printed.splitlines()[-1]
    report = (out / "report.md").read_text()
    assert "not run" in report and "**no**" not in report


def test_seeds_option_is_validated(tmp_path, capsys):
    with pytest.raises(SystemExit):
        main(["reproduce", "--seeds", "1,x", "--out", str(tmp_path)])
    assert "--seeds takes integers" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        main(["reproduce", "--seeds", "3,3", "--out", str(tmp_path)])
    assert "distinct" in capsys.readouterr().err


def test_list_names_every_experiment_and_its_claims(capsys):
    assert main(["reproduce", "--list"]) == 0
    out = capsys.readouterr().out
    assert "bc_mode_averaging" in out and "C1, C1b" in out and "C1-Highway" in out


def test_default_implementations_are_the_notebooks_without_solutions(tmp_path, monkeypatch, capsys):
    import shutil

    shutil.copytree(ROOT / "notebooks", tmp_path / "notebooks")
    monkeypatch.chdir(tmp_path)
    assert main(["reproduce", "--fast", "--no-tour", "--only", "bc_mode_averaging", "--out", "results"]) == 0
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
                 "--only", "bc_mode_averaging", "--seeds", "20,21,22", "--json", str(tmp_path / "claims.json")])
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
