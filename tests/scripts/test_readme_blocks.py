"""Every code block of README.md runs as printed, in a fresh copy of this checkout, and leaves it clean.

- The copy: the files ``git ls-files`` lists (with their working-tree content), committed to a new git
  repository under a temporary folder, so ``git status --porcelain`` after a block shows anything its
  commands wrote outside the git-ignored places (``out/``, ``runs/``). Python imports the copy's packages
  (``PYTHONPATH``), as an editable install of a fresh clone would.
- ``python`` blocks run as one script in the copy.
- ``bash`` blocks run command by command (one per line; ``#`` comments dropped, ``\\`` continuations
  joined), each with ``bash -c`` in the copy. Two parts are skipped, and only these: the
  ``pip install -e ".[all]" &&`` prefix of the Quickstart lines (the suite runs in an environment that
  has the install; the command after ``&&`` still runs), a bare ``pip install -e ".[extra]"`` line (likewise),
  and ``python -m pytest`` (the suite itself).
- Hardware: ``--emulate`` commands run as printed; a ``--port /dev/ttyUSB0`` command (the real boom) runs
  against a freshly started emulator (``python scripts/emulator.py``), whose pseudo-terminal replaces the
  device name.

No script honours ``REACHBOOM_BUDGET``: the README's commands run as printed (the hardware block's 13
real-time trials take a few minutes, hence its ``slow`` mark).
"""

from __future__ import annotations

import os
import re
import shlex
import shutil
import subprocess
import sys
from collections.abc import Iterator
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
README = ROOT / "README.md"
REAL_PORT = "/dev/ttyUSB0"
INSTALL = re.compile(r"^pip install -e \"\.\[all\]\" && ")
PIP_EXTRA = re.compile(r"^pip install -e \"\.\[\w+\]\"\s*(#.*)?$")
FENCE = re.compile(r"^```(?P<lang>\w*)\s*$")

#: Blocks that take more than 30 s (real-time episodes on the emulator).
SLOW = {"3-closed-loop-mpc-on-the-emulator-then-on-the-real-boom"}


def _slug(heading: str) -> str:
    return re.sub(r"[^a-z0-9]+", "-", heading.lstrip("#").strip().lower()).strip("-")


def readme_blocks(text: str) -> list[tuple[str, str, str]]:
    """``(id, language, code)`` of every fenced block in ``text``; the id is the slug of the heading above
    it (with ``-2``, ``-3`` ... for further blocks under the same heading)."""
    blocks: list[tuple[str, str, str]] = []
    heading, lang, code = "top", None, []
    seen: dict[str, int] = {}
    for line in text.splitlines():
        m = FENCE.match(line)
        if lang is None and m:
            lang, code = m["lang"], []
        elif lang is not None and line.startswith("```"):
            seen[heading] = seen.get(heading, 0) + 1
            n = seen[heading]
            blocks.append((heading if n == 1 else f"{heading}-{n}", lang, "\n".join(code) + "\n"))
            lang = None
        elif lang is not None:
            code.append(line)
        elif line.startswith("#"):
            heading = _slug(line)
    return blocks


def bash_commands(code: str) -> list[str]:
    """The command lines of a bash block as the README prints them: continuations joined, blank and
    comment-only lines dropped (bash itself ignores a trailing comment)."""
    joined = re.sub(r"\s*\\\n\s*", " ", code)
    return [line.strip() for line in joined.splitlines() if shlex.split(line, comments=True)]


def _params() -> Iterator[object]:
    for block_id, lang, code in readme_blocks(README.read_text()):
        marks: list[pytest.MarkDecorator] = []
        if block_id in SLOW:
            marks.append(pytest.mark.slow)
        yield pytest.param(lang, code, id=block_id, marks=marks)


@pytest.fixture(scope="module")
def clone(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A fresh git repository holding this checkout's tracked files (working-tree content)."""
    if shutil.which("git") is None:
        pytest.skip("git is not installed")
    listed = subprocess.run(["git", "ls-files", "-z"], cwd=ROOT, capture_output=True, text=True)
    if listed.returncode != 0:
        pytest.skip("not a git checkout")
    dst = tmp_path_factory.mktemp("clone")
    for rel in filter(None, listed.stdout.split("\0")):
        src = ROOT / rel
        if src.is_file():
            (dst / rel).parent.mkdir(parents=True, exist_ok=True)
            shutil.copy2(src, dst / rel)
    git = [
        "git",
        "-c",
        "user.name=test",
        "-c",
        "user.email=test@example.invalid",
        "-c",
        "commit.gpgsign=false",
    ]
    for cmd in (["init", "-q"], ["add", "-A"], ["commit", "-q", "-m", "clone"]):
        subprocess.run([*git, *cmd], cwd=dst, check=True, capture_output=True)
    return dst


def _env(clone: Path) -> dict[str, str]:
    env = dict(os.environ, PYTHONPATH=str(clone), MPLBACKEND="Agg")
    env.pop("PYTEST_XDIST_WORKER", None)
    return env


def _status(clone: Path) -> str:
    out = subprocess.run(
        ["git", "status", "--porcelain"], cwd=clone, capture_output=True, text=True, check=True
    )
    return out.stdout


def _run(cmd: str, clone: Path, timeout: float) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        ["bash", "-c", cmd], cwd=clone, env=_env(clone), capture_output=True, text=True, timeout=timeout
    )


def _run_on_emulator(cmd: str, clone: Path) -> subprocess.CompletedProcess[str]:
    """``cmd`` with :data:`REAL_PORT` replaced by the port of a freshly started emulator."""
    emu = subprocess.Popen(
        [sys.executable, "scripts/emulator.py"],
        cwd=clone,
        env=_env(clone),
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
    )
    try:
        assert emu.stdout is not None
        line = emu.stdout.readline()
        m = re.match(r"emulator port: (\S+)", line)
        assert m, f"the emulator printed {line!r}"
        return _run(cmd.replace(REAL_PORT, m[1]), clone, timeout=600)
    finally:
        emu.terminate()
        emu.wait(timeout=30)


def _commands(lang: str, code: str) -> list[str]:
    if lang == "python":
        return [shlex.join([sys.executable, "-c", code])]
    assert lang in ("bash", "sh", "console", ""), f"a README block in {lang!r}: teach this test to run it"
    cmds = []
    for cmd in bash_commands(code):
        cmd = INSTALL.sub("", cmd)
        if shlex.split(cmd, comments=True) == ["python", "-m", "pytest"]:
            continue  # the suite itself
        if PIP_EXTRA.match(cmd):
            continue  # an extra's install: the suite's environment has every extra
        cmds.append(cmd)
    return cmds


def test_readme_blocks_are_found() -> None:
    blocks = readme_blocks(README.read_text())
    langs = [lang for _, lang, _ in blocks]
    assert "python" in langs and "bash" in langs
    assert len({b for b, _, _ in blocks}) == len(blocks)
    assert SLOW <= {b for b, _, _ in blocks}


def test_bash_commands_join_continuations_and_drop_comments() -> None:
    code = 'python a.py --x 1 \\\n    --y "two words"   # a comment\n\n# only a comment\nb --z\n'
    assert bash_commands(code) == ['python a.py --x 1 --y "two words"   # a comment', "b --z"]


@pytest.mark.parametrize(("lang", "code"), list(_params()))
def test_readme_block_runs_as_printed(lang: str, code: str, clone: Path) -> None:
    before = _status(clone)
    cmds = _commands(lang, code)
    assert cmds, "a README block with nothing to run"
    for cmd in cmds:
        out = _run_on_emulator(cmd, clone) if REAL_PORT in cmd else _run(cmd, clone, timeout=600)
        assert out.returncode == 0, (
            f"{cmd}\n--- stdout\n{out.stdout[-3000:]}\n--- stderr\n{out.stderr[-3000:]}"
        )
    assert _status(clone) == before, f"the block wrote to tracked places:\n{_status(clone)}"
