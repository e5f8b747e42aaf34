import subprocess
import sys

import pytest

from course_il.cli import COMMANDS, build_parser, main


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
    out = subprocess.run([sys.executable, "-m", "course_il", "--help"], capture_output=True, text=True, timeout=60)
    assert out.returncode == 0 and "reproduce" in out.stdout


def test_parser_builds_without_heavy_imports():
    # --help must stay fast: command modules import torch/nbgrader only inside run()
    code = "import sys; from course_il.cli import build_parser; build_parser(); print('nbgrader' in sys.modules)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert out.stdout.strip() == "False", out.stderr
    assert build_parser().prog == "course-il"
