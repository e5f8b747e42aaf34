"""docs/instructors.md cannot rot: its laptop walkthrough and its Gradescope bundle are run, command by command.

Every ```bash block of the guide carries a marker on the line above it:

- ``<!-- run -->``: the blocks of a walkthrough (between ``<!-- walkthrough: NAME`` and
  ``<!-- end walkthrough -->``; NAME is ``laptop``, ``gradescope`` or ``reference``) are run in order, each by
  ``bash -euo pipefail`` in the folder the previous one ended in, starting in a copy of the
  repository's top folder (``autograder/``, and ``solutions/`` and ``notebooks/`` of notebook 01
  only, to keep it short); each must succeed, print what the ``<!-- output -->`` block under it
  shows, and leave the files the guide names;
- the ``reference`` walkthrough (``sudo .venv/bin/course-il grade --reference solutions/ ...``) runs
  where the test runs as root (``sudo .venv/bin/`` dropped), on two submissions the test puts in
  ``submissions/``: the sandbox must switch to an unprivileged user;
- ``<!-- not run: reason -->``: shown, not run, and the reason says why: the install (the test runs
  in the kit's installed venv), the formgrader (a web page),
  JupyterHub's commands (they need a hub, its Unix users and a shared exchange folder: instead the
  nbgrader subcommands, config options and JupyterLab plugins they name are checked to exist).

The laptop walkthrough (``course-il assign``, nbgrader autograde of two whole notebooks, feedback,
export, the batch ``course-il grade`` and its resume) takes about two and a half minutes on two busy
cores; the Gradescope bundle a few seconds.
"""

from __future__ import annotations

import csv
import io
import os
import re
import shutil
import subprocess
import sys
import zipfile
from dataclasses import dataclass, field
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
GUIDE = ROOT / "docs" / "instructors.md"
ASSIGNMENT = "01_behavior_cloning"
MARKER = re.compile(r"<!--\s*(run|output|not run(?: yet)?)\s*(?::\s*(.*?))?\s*-->")


@dataclass
class Block:
    lang: str
    code: str
    marker: str | None  # "run", "output", "not run", "not run yet" or None (no marker above it)
    reason: str
    line: int
    walkthrough: str | None  # the walkthrough it is part of (laptop, gradescope), or None
    output: list[str] = field(default_factory=list)  # the <!-- output --> block that follows, line by line


def guide_blocks(text: str) -> list[Block]:
    """The fenced blocks of the guide, each with the marker on the line above it (blank lines skipped)."""
    blocks: list[Block] = []
    lines = text.splitlines()
    inside, i = None, 0
    while i < len(lines):
        line = lines[i]
        start = re.match(r"<!--\s*walkthrough:\s*(\w+)", line)
        if start:
            inside = start.group(1)
        elif line.startswith("<!-- end walkthrough"):
            inside = None
        fence = re.match(r"^(\s*)```(\w*)\s*$", line)
        if fence:
            indent, lang = fence.groups()
            end = next(j for j in range(i + 1, len(lines)) if lines[j].strip() == "```")
            body = "\n".join(l[len(indent):] for l in lines[i + 1:end])
            above = next((lines[j] for j in range(i - 1, -1, -1) if lines[j].strip()), "")
            m = MARKER.fullmatch(above.strip())
            block = Block(lang, body, m.group(1) if m else None, (m.group(2) or "") if m else "", i + 1, inside)
            if block.marker == "output" and blocks:
                blocks[-1].output = [l for l in body.splitlines() if l.strip()]
            blocks.append(block)
            i = end
        i += 1
    return blocks


def test_every_bash_block_says_whether_it_is_run() -> None:
    blocks = [b for b in guide_blocks(GUIDE.read_text(encoding="utf-8")) if b.lang == "bash"]
    walk = [b for b in blocks if b.walkthrough == "laptop"]
    assert len([b for b in walk if b.marker == "run"]) >= 6, "the laptop walkthrough lost its commands"
    assert [b for b in blocks if b.walkthrough == "gradescope" and b.marker == "run"], "no Gradescope bundle command"
    for b in blocks:
        assert b.marker in ("run", "not run", "not run yet"), f"docs/instructors.md line {b.line}: a bash block " \
            "without <!-- run --> or <!-- not run: reason --> above it"
        assert b.marker == "run" or b.reason, f"docs/instructors.md line {b.line}: say why it is not run"
        assert b.marker != "run" or b.walkthrough, f"docs/instructors.md line {b.line}: only walkthroughs are run"
    # the output blocks follow a command that is run
    text_blocks = guide_blocks(GUIDE.read_text(encoding="utf-8"))
    for prev, b in zip(text_blocks, text_blocks[1:]):
        if b.marker == "output":
            assert prev.marker == "run", f"docs/instructors.md line {b.line}: an output block under a block not run"


def _clone(dest: Path) -> Path:
    """What the walkthrough starts from: the top folder of a clone (notebook 01 only)."""
    dest.mkdir(parents=True)
    shutil.copytree(ROOT / "autograder", dest / "autograder", ignore=shutil.ignore_patterns("__pycache__"))
    for folder in ("solutions", "notebooks"):
        (dest / folder).mkdir()
        shutil.copyfile(ROOT / folder / f"{ASSIGNMENT}.ipynb", dest / folder / f"{ASSIGNMENT}.ipynb")
    return dest


def _env() -> dict[str, str]:
    env = dict(os.environ)
    env["PATH"] = os.pathsep.join([str(Path(sys.executable).parent), env.get("PATH", "")])  # `source .venv/bin/activate`
    env.update(OMP_NUM_THREADS="1", MKL_NUM_THREADS="1", OMP_WAIT_POLICY="PASSIVE", MPLBACKEND="Agg")
    env.pop("COURSE_IL_FAST", None)  # an instructor's shell does not set it; nbgrader sets NBGRADER_EXECUTION
    return env


def _run(block: Block, cwd: Path, env: dict[str, str], check_output: bool = True, timeout: float = 600) -> tuple[str, Path]:
    """Run one block as a shell script in ``cwd``; its output and the folder it ended in."""
    where = cwd.parent / ".cwd"
    script = f"{block.code}\npwd > {where}\n"
    proc = subprocess.run(["bash", "-euo", "pipefail", "-c", script], cwd=cwd, env=env, capture_output=True,
                          text=True, timeout=timeout)
    log = proc.stdout + proc.stderr
    assert proc.returncode == 0, f"docs/instructors.md line {block.line}: exit {proc.returncode}\n{block.code}\n{log[-3000:]}"
    assert "[ERROR]" not in log and "| ERROR]" not in log, f"line {block.line}: nbgrader reported an error\n{log[-3000:]}"
    for expected in block.output if check_output else ():
        assert " ".join(expected.split()) in " ".join(proc.stdout.split()), \
            f"docs/instructors.md line {block.line}: the guide says it prints {expected!r}; it printed\n{proc.stdout[-3000:]}"
    return log, Path(where.read_text().strip())


@pytest.mark.slow
@pytest.mark.requires_solutions
@pytest.mark.requires_nbgrader
def test_laptop_walkthrough(tmp_path: Path) -> None:
    clone = _clone(tmp_path / "course_il")
    course = tmp_path / "il-course"
    env = _env()
    run = [b for b in guide_blocks(GUIDE.read_text(encoding="utf-8")) if b.walkthrough == "laptop" and b.marker == "run"]
    cwd, logs = clone, {}
    for block in run:
        log, cwd = _run(block, cwd, env)
        logs[block.code] = log

        # what the guide says each step leaves behind
        if "course-il assign --course-dir" in block.code:
            assert (course / "nbgrader_config.py").read_bytes() == (ROOT / "autograder" / "nbgrader_config.py").read_bytes()
            assert (course / "gradebook.db").is_file()
            released = course / "release" / ASSIGNMENT / f"{ASSIGNMENT}.ipynb"
            assert released.read_bytes() == (ROOT / "notebooks" / f"{ASSIGNMENT}.ipynb").read_bytes()
            assert (course / "source" / ASSIGNMENT / f"{ASSIGNMENT}.ipynb").read_bytes() == \
                (ROOT / "solutions" / f"{ASSIGNMENT}.ipynb").read_bytes()
            assert f"release/{ASSIGNMENT}/{ASSIGNMENT}.ipynb" in log
        if "nbgrader autograde" in block.code:
            for student in ("reference", "blank"):
                assert (course / "autograded" / student / ASSIGNMENT / f"{ASSIGNMENT}.ipynb").is_file(), student
        if "generate_feedback" in block.code:
            for student in ("reference", "blank"):
                page = course / "feedback" / student / ASSIGNMENT / f"{ASSIGNMENT}.html"
                assert page.is_file() and f"{student}/{ASSIGNMENT}" in log, student
        if "extension list" in block.code:
            assert "nbgrader.server_extensions.formgrader" in log and "enabled" in log
        if "course-il grade" in block.code and "--csv" in block.code:
            with (course / "kit-grades.csv").open(newline="") as f:
                rows = list(csv.DictReader(f))
            points = {}
            for row in rows:
                points[row["student"]] = points.get(row["student"], 0) + float(row["points"])
            assert points == {"reference": 10, "blank": 0}, rows
            _run(block, cwd, env, check_output=False)  # a rerun grades nothing again (resume)
            with (course / "kit-grades.csv").open(newline="") as f:
                assert len(list(csv.DictReader(f))) == len(rows)
    # the walkthrough reached its end, and changed nothing in the clone's release
    assert "generate_feedback" in " ".join(logs) and "nbgrader export" in " ".join(logs)
    assert (clone / "notebooks" / f"{ASSIGNMENT}.ipynb").read_bytes() == (ROOT / "notebooks" / f"{ASSIGNMENT}.ipynb").read_bytes()


@pytest.mark.requires_solutions
def test_gradescope_bundle(tmp_path: Path) -> None:
    clone = _clone(tmp_path / "course_il")
    cwd = clone
    for block in [b for b in guide_blocks(GUIDE.read_text(encoding="utf-8")) if b.walkthrough == "gradescope" and b.marker == "run"]:
        log, cwd = _run(block, cwd, _env(), timeout=300)
    with zipfile.ZipFile(clone / "bundle.zip") as bundle:
        names = bundle.namelist()
        assert {"setup.sh", "run_autograder", f"reference/{ASSIGNMENT}.ipynb"} <= set(names), names
        wheels = [n for n in names if n.endswith(".whl")]
        assert len(wheels) == 1, names
        with zipfile.ZipFile(io.BytesIO(bundle.read(wheels[0]))) as wheel:  # the kit, and no answer in it
            assert not [n for n in wheel.namelist() if n.startswith("solutions/") or n.endswith(".ipynb")]
            assert "autograder/checks_01.py" in wheel.namelist()
    assert f"{ASSIGNMENT}.ipynb" in log and "run_autograder" in log  # what `unzip -l` lists


def _hub_blocks() -> list[Block]:
    text = GUIDE.read_text(encoding="utf-8")
    section = text[text.index("## On JupyterHub"):text.index("## With Gradescope")]
    return [b for b in guide_blocks(section) if b.lang == "bash"]


@pytest.mark.requires_nbgrader
def test_jupyterhub_commands_name_what_exists(tmp_path: Path) -> None:
    """The hub's commands are not run (no hub here); what they name must exist in this nbgrader."""
    from nbgrader.apps import NbGraderApp
    from traitlets.config.loader import PyFileConfigLoader

    from nbgrader_course import unknown_options

    blocks = _hub_blocks()
    assert len(blocks) >= 2 and all(b.marker == "not run" for b in blocks)
    code = "\n".join(b.code for b in blocks)
    # every `nbgrader SUBCOMMAND` is one
    used = set(re.findall(r"^\s*nbgrader (\w+)", code, flags=re.M))
    assert used and used <= set(NbGraderApp.subcommands), used - set(NbGraderApp.subcommands)
    # the config written by the heredoc names known options only
    config = re.search(r"<<'EOF'\n(.*?)\nEOF", code, flags=re.S).group(1)
    (tmp_path / "nbgrader_config.py").write_text(config, encoding="utf-8")
    cfg = PyFileConfigLoader("nbgrader_config.py", path=str(tmp_path)).load_config()
    assert cfg.CourseDirectory.course_id == "course_il" and cfg.Exchange.root
    assert unknown_options(cfg) == []
    # and so does every other `c.Section.option = ...` the hub's commands write
    from traitlets.config import Config

    written = Config()
    for section, option in re.findall(r"\bc\.(\w+)\.(\w+)\s*=", code):
        written[section][option] = None
    assert len(written) >= 2 and unknown_options(written) == []
    # the JupyterLab plugins and the server extension it disables are nbgrader's
    plugins = set(re.findall(r"labextension disable .*?(@jupyter/nbgrader:[\w-]+)", code))
    shipped = " ".join(p.read_text(errors="replace") for p in
                       (Path(sys.prefix) / "share" / "jupyter" / "labextensions" / "@jupyter" / "nbgrader").rglob("*.js"))
    assert plugins and all(f'"{p}"' in shipped for p in plugins), plugins
    for ext in re.findall(r"server extension disable .*?(nbgrader\.server_extensions\.\w+)", code):
        __import__(ext)


@pytest.mark.slow
@pytest.mark.requires_solutions
@pytest.mark.skipif(not hasattr(os, "geteuid") or os.geteuid() != 0,
                    reason="course-il grade --reference runs student code as another user: it needs root")
def test_reference_grading_command(tmp_path: Path) -> None:
    from wrong.build import solved_release

    clone = _clone(tmp_path / "course_il")
    solved_release(clone / "submissions" / "alice" / f"{ASSIGNMENT}.ipynb")
    (clone / "submissions" / "bob").mkdir()
    shutil.copyfile(ROOT / "notebooks" / f"{ASSIGNMENT}.ipynb", clone / "submissions" / "bob" / f"{ASSIGNMENT}.ipynb")
    blocks = [b for b in guide_blocks(GUIDE.read_text(encoding="utf-8")) if b.walkthrough == "reference" and b.marker == "run"]
    assert blocks and all("sudo .venv/bin/course-il grade --reference" in b.code for b in blocks)
    cwd = clone
    for block in blocks:
        block.code = block.code.replace("sudo .venv/bin/course-il", "course-il")  # root already; the venv is on PATH
        log, cwd = _run(block, cwd, _env())
    with (clone / "grades.csv").open(newline="") as f:
        rows = list(csv.DictReader(f))
    points: dict[str, float] = {}
    for row in rows:
        points[row["student"]] = points.get(row["student"], 0) + float(row["points"])
    assert points == {"alice": 10, "bob": 0}, rows
