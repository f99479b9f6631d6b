"""Every script's front door: bad input -> one ``<script>: error:`` line and exit 2; a missing optional
dependency -> the ``pip install -e ".[extra]"`` that brings it (absence simulated for real: the module is
blocked in ``sys.modules`` of a fresh interpreter, so every ``import`` of it fails as on a bare install).
"""

from __future__ import annotations

import re
import subprocess
import sys
import tomllib
from pathlib import Path

import pytest

from reachboom_gym import cli

ROOT = Path(__file__).resolve().parents[2]


def _run(argv: list[str], block: tuple[str, ...] = ()) -> subprocess.CompletedProcess[str]:
    """Run ``scripts/<argv[0]>`` as ``__main__`` in a fresh interpreter with ``block`` made unimportable."""
    code = (
        "import runpy, sys\n"
        f"for m in {list(block)!r}:\n    sys.modules[m] = None\n"
        f"sys.argv = {['scripts/' + argv[0], *argv[1:]]!r}\n"
        "runpy.run_path(sys.argv[0], run_name='__main__')\n"
    )
    return subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True, timeout=300)


def _error_line(res: subprocess.CompletedProcess[str], script: str) -> str:
    """The one error line of a failed run (after argparse's usage lines, if any); no traceback."""
    assert res.returncode == 2, (res.returncode, res.stderr[-2000:])
    assert "Traceback" not in res.stderr, res.stderr[-2000:]
    lines = res.stderr.strip().splitlines()
    errors = [ln for ln in lines if ln.startswith(f"{script}: error:")]
    assert errors == [lines[-1]], res.stderr
    return lines[-1]


# (argv, text the error line must contain, whether argparse's usage lines may come first)
BAD_INPUT = [
    (["demo.py", "--duration", "-5", "--no-progress"], "-5", False),
    (["demo.py", "--horizon", "0", "--no-progress"], "horizon", False),
    (["train.py", "--max-minutes", "-1"], "max_minutes must be > 0, got -1", False),
    (["train.py", "--hyperparams", "learning_rate"], "key=value", False),
    (["evaluate.py", "--env-kwargs", '{"gravity":"jupiter"}'], "'jupiter'; accepted:", False),
    (["evaluate.py", "--env-kwargs", '{"gravty": "mars"}'], "gravty", False),
    (["evaluate.py", "--env", "ReachBoom-v9"], "ReachBoom", False),
    (["evaluate.py", "--policies", "lqr"], "lqr", True),
    (
        ["distill.py", "--bc-episodes", "0", "--out", "out/never"],
        "bc_episodes must be an integer >= 1",
        False,
    ),
    (["feasibility.py", "--gravity", "jupiter"], "jupiter", True),
    (["robustness.py", "--perturbations", "wind"], "wind", True),
    (["robustness.py", "--goals", "0"], "goals", True),
    (["benchmark.py", "--suites", "nope"], "nope", True),
    (["benchmark.py", "--budget", "small", "--docs"], "--budget small", True),
    (["learned_report.py", "--models", "nope"], "nope", True),
    (["reproduce_paper.py", "--timing-solvers", "nope", "--no-hardware"], "nope", True),
]


@pytest.mark.parametrize(("argv", "needle", "usage"), BAD_INPUT, ids=[" ".join(c[0]) for c in BAD_INPUT])
def test_bad_input_is_one_line(argv: list[str], needle: str, usage: bool) -> None:
    res = _run(argv)
    line = _error_line(res, argv[0])
    assert needle in line, line
    if not usage:  # a value the library refused: exactly one line, nothing else
        assert res.stderr.strip() == line


RL = ("torch", "stable_baselines3", "rl_zoo3")
MISSING = [
    (["evaluate.py", "--policies", "pd,learned:ppo", "--episodes", "1"], RL),
    (["evaluate.py", "--policies", "learned:distilled_mpc", "--episodes", "1"], ("torch",)),
    (["train.py", "--algo", "sac"], RL),
    (["distill.py", "--out", "out/never"], ("torch",)),
    (["learned_report.py", "--goals", "1"], ("torch",)),
    (["robustness.py", "--goals", "1"], RL),
]


@pytest.mark.parametrize(("argv", "block"), MISSING, ids=[" ".join(c[0]) for c in MISSING])
def test_missing_rl_extra_names_the_install(argv: list[str], block: tuple[str, ...]) -> None:
    res = _run(argv, block)
    line = _error_line(res, argv[0])
    assert line.endswith('pip install -e ".[rl]"'), line
    assert res.stderr.strip() == line
    assert not (ROOT / "out" / "never").exists()


def test_learned_policy_without_torch_raises_the_hint() -> None:
    """The library itself (not only the scripts) names the extra when SB3 / torch are absent."""
    code = (
        "import sys\n"
        "sys.modules['torch'] = None\nsys.modules['stable_baselines3'] = None\n"
        "import gymnasium as gym, reachboom_gym\n"
        "from policies.learned import LearnedPolicy\n"
        "from reachboom_gym.cli import MissingDependency\n"
        "for name in ('ppo', 'distilled_mpc'):\n"
        "    try:\n"
        "        LearnedPolicy.from_env(gym.make('ReachBoom-v0'), name)\n"
        "    except ModuleNotFoundError as e:\n"
        "        assert isinstance(e, MissingDependency), type(e)\n"
        "        print(e)\n"
    )
    res = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True, timeout=120)
    assert res.returncode == 0, res.stderr
    lines = res.stdout.strip().splitlines()
    assert len(lines) == 2, res.stdout
    assert "ppo/model.zip needs the optional dependency stable-baselines3" in lines[0]
    assert "distilled_mpc/model.pt needs the optional dependency torch" in lines[1]
    assert all(ln.endswith('pip install -e ".[rl]"') for ln in lines)


def test_optional_dependencies_match_pyproject_extras() -> None:
    """Each hint names a distribution its extra really installs, and every runtime extra is covered."""
    extras = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]["optional-dependencies"]

    def names(extra: str) -> set[str]:
        return {re.split(r"[<>=!~\[; ]", r, maxsplit=1)[0].lower().replace("_", "-") for r in extras[extra]}

    for module, (dist, extra) in cli.OPTIONAL_DEPENDENCIES.items():
        assert dist.lower().replace("_", "-") in names(extra), (module, dist, extra)
    hinted = {d.lower().replace("_", "-") for d, _ in cli.OPTIONAL_DEPENDENCIES.values()}
    for extra in ("rl", "hardware", "cluster"):
        assert names(extra) <= hinted, (extra, names(extra) - hinted)


def _fail_in(errors: tuple[type[BaseException], ...], exc: BaseException) -> None:
    with cli.user_errors("prog.py", errors):
        raise exc


def test_user_errors_turns_value_errors_into_one_line(capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as info:
        _fail_in((), ValueError("speed must be > 0 m/s,\n  got -1"))
    assert info.value.code == 2
    assert capsys.readouterr().err == "prog.py: error: speed must be > 0 m/s, got -1\n"
    with pytest.raises(SystemExit):
        _fail_in((KeyError,), KeyError("config.toml: missing key [motor] id"))
    assert capsys.readouterr().err == "prog.py: error: config.toml: missing key [motor] id\n"


def test_user_errors_lets_bugs_through(monkeypatch: pytest.MonkeyPatch) -> None:
    with pytest.raises(TypeError):  # not declared a user error here
        _fail_in((), TypeError("bad operand"))
    with pytest.raises(ModuleNotFoundError):  # a module that is no optional dependency: a broken install
        _fail_in((), ModuleNotFoundError("No module named 'scipy'", name="scipy"))
    monkeypatch.setenv("REACHBOOM_TRACEBACK", "1")
    with pytest.raises(ValueError):  # asked for the traceback
        _fail_in((), ValueError("x"))


def test_require_names_the_extra(monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]) -> None:
    monkeypatch.setitem(sys.modules, "dynamixel_sdk", None)
    hint = r'the bus needs .*dynamixel-sdk: pip install -e "\.\[hardware\]"'
    with pytest.raises(cli.MissingDependency, match=hint):
        cli.require("dynamixel_sdk", "the bus")
    with pytest.raises(SystemExit):
        with cli.user_errors("run.py"):
            cli.require("dynamixel_sdk", "the bus")
    err = capsys.readouterr().err
    assert err.startswith("run.py: error: the bus needs the optional dependency dynamixel-sdk")
    assert cli.require("numpy", "anything").__name__ == "numpy"
