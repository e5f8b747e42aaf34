"""course-il reproduce: the claims report, its JSON, and what it does with unfinished notebooks."""

import json
from pathlib import Path

import pytest

from course_il.cli import main

ROOT = Path(__file__).resolve().parents[1]


def _claims(path: Path) -> dict:
    payload = json.loads(path.read_text())
    assert set(payload) >= {"claims", "profile", "impl"}
    for cid, claim in payload["claims"].items():
        assert set(claim) == {"goal", "measured", "holds"}, cid
        assert isinstance(claim["holds"], bool) and claim["goal"]
    return payload["claims"]


def test_stub_notebooks_mark_claims_not_run(tmp_path, capsys):
    out = tmp_path / "results"
    code = main(["reproduce", "--fast", "--no-tour", "--impl", str(ROOT / "notebooks"), "--out", str(out),
                 "--json", str(tmp_path / "claims.json")])
    assert code == 0
    claims = _claims(tmp_path / "claims.json")
    assert set(claims) >= {"C1", "C1b"}
    for cid in ("C1", "C1b"):
        assert claims[cid]["holds"] is False
        assert "NotImplementedError" in claims[cid]["measured"]["error"]
    assert "not run" in capsys.readouterr().out
    assert "not run" in (out / "report.md").read_text()


def test_unknown_impl_folder_is_a_clear_error(tmp_path, capsys):
    assert main(["reproduce", "--impl", str(tmp_path / "nowhere"), "--out", str(tmp_path)]) == 2
    assert "not a folder of notebooks" in capsys.readouterr().err


def test_unknown_experiment_is_a_clear_error(tmp_path, capsys):
    assert main(["reproduce", "--only", "nope", "--out", str(tmp_path)]) == 2
    assert "unknown experiment nope" in capsys.readouterr().err


@pytest.mark.slow
def test_reference_solutions_reproduce_c1_and_c1b(tmp_path):
    out = tmp_path / "results"
    code = main(["reproduce", "--fast", "--no-tour", "--impl", str(ROOT / "solutions"), "--out", str(out),
                 "--json", str(tmp_path / "claims.json")])
    assert code == 0
    claims = _claims(tmp_path / "claims.json")
    one = claims["C1"]["measured"]["one_demonstrator"]
    many = claims["C1"]["measured"]["many_demonstrators"]
    wide = claims["C1b"]["measured"]["many_demonstrators_4x_width"]
    assert one["rate"] >= 0.9 and many["rate"] <= 0.3 and wide["rate"] <= 0.3, (one, many, wide)
    assert claims["C1"]["holds"] and claims["C1b"]["holds"]
    for r in (one, many, wide):
        assert r["ci95"][0] <= r["rate"] <= r["ci95"][1] and len(r["per_seed"]) == 3
    report = (out / "report.md").read_text()
    assert "C1b" in report and "c1_action_field.png" in report
    assert (out / "c1_action_field.png").stat().st_size > 10_000 and (out / "c1_rollouts.png").exists()
