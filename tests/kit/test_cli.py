import subprocess
import sys

import pytest

from autograder.cli import COMMANDS, build_parser, main


def test_top_level_help_lists_every_command(capsys):
    with pytest.raises(SystemExit) as exc:
        main(["--help"])
    assert exc.value.code == 0
    out = capsys.readouterr().out
    for name in COMMANDS:
        assert name in out


@pytest.mark.parametrize("name", COMMANDS)
def test_each_subcommand_has_help_with_an_example(name, capsys):
    with pytest.raises(SystemExit) as exc:
        main([name, "--help"])
    assert exc.value.code == 0
    out = capsys.readouterr().out
    assert f"course-il {name}" in out and "example" in out.lower()


def test_no_command_prints_help_and_exits_2(capsys):
    assert main([]) == 2
    assert "COMMAND" in capsys.readouterr().out


def test_console_script_entry_point_runs():
    out = subprocess.run([sys.executable, "-m", "autograder.cli", "--help"], capture_output=True, text=True, timeout=60)
    assert out.returncode == 0 and "reproduce" in out.stdout


def test_parser_builds_without_heavy_imports():
    # --help must stay fast: command modules import torch/nbgrader only inside run()
    code = "import sys; from autograder.cli import build_parser; build_parser(); print('nbgrader' in sys.modules)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert out.stdout.strip() == "False", out.stderr
    assert build_parser().prog == "course-il"


def test_install_steps_a_student_can_follow():
    from pathlib import Path

    root = Path(__file__).resolve().parents[2]
    readme = (root / "README.md").read_text()
    students = readme.split("## For students")[1].split("## For instructors")[0]
    # the venv, the Python version, and torch's CPU build (a plain `pip install torch` pulls GBs of CUDA)
    assert "python3 -m venv" in students and "Python 3.10" in students
    assert "pip install torch --index-url https://download.pytorch.org/whl/cpu" in students
    assert "course-il grade 01_behavior_cloning.ipynb" in students  # from the terminal JupyterLab opens in notebooks/
    # one way to build the wheel, everywhere
    docs = readme + (root / "docs" / "instructors.md").read_text()
    assert "python -m build" not in docs and "pip wheel --no-deps ." in docs
    assert "[instructor]" in docs  # how an instructor gets nbgrader's tools


def test_assign_without_nbgrader_says_how_to_get_it(monkeypatch, capsys):
    import importlib.util

    real = importlib.util.find_spec
    monkeypatch.setattr(importlib.util, "find_spec", lambda name, *a: None if name == "nbgrader" else real(name, *a))
    assert main(["assign", "--check"]) == 2
    assert "course_il[instructor]" in capsys.readouterr().err
