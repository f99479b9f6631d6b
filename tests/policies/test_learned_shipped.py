"""Every shipped model loads, stays within the limits, and reproduces its reported held-out results.

``docs/results/learned.json`` (written by ``scripts/learned_report.py``) holds one record per policy and
held-out episode. Re-running the first few episodes of each shipped model must give the same success
flags and the same final errors up to what float32 arithmetic earns: the policies, the env and the goals
are deterministic and seeded, but the networks run in float32 through whatever kernels the machine's
torch / BLAS picks (see :data:`FINAL_ERROR_ATOL`).
"""

from __future__ import annotations

import json
import os
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

import reachboom_gym  # noqa: F401
from policies.evaluation import Episode, run_episode
from policies.learned import MODELS_DIR, LearnedPolicy, shipped_models

ROOT = Path(__file__).resolve().parents[2]
RESULTS = ROOT / "docs" / "results" / "learned.json"
N_EPISODES = 4 if os.environ.get("REACHBOOM_BUDGET", "full") == "small" else 20
MAX_BYTES = 5 * 1024 * 1024
#: Final end-effector errors (m) must agree to 1 um. The networks compute in float32 (a relative rounding
#: step of 6e-8) and another machine's kernels sum in another order, so actions differ in their last
#: bits; closed-loop feedback keeps that small (a fresh install measured 1.5e-8 m against the recorded
#: errors). 1e-6 m leaves 60x that margin yet stays 4 orders of magnitude below the cm-scale errors and
#: the 3 cm goal tolerance, so a changed model, env or goal suite (errors move by mm) still fails.
FINAL_ERROR_ATOL = 1e-6


def _records() -> dict[str, list[dict]]:
    data = json.loads(RESULTS.read_text())
    out: dict[str, list[dict]] = {}
    for r in data["episodes"]:
        out.setdefault(r["policy"], []).append(r)
    return out


def test_models_are_shipped_with_results() -> None:
    names = shipped_models()
    assert {"distilled_mpc", "sac", "sac_her", "ppo"} <= set(names)
    recorded = _records()
    for n in names:
        assert n in recorded, f"{n} has no held-out results in {RESULTS}"


@pytest.mark.parametrize("name", shipped_models())
def test_shipped_model_is_small(name: str) -> None:
    for f in (MODELS_DIR / name).iterdir():
        assert f.stat().st_size < MAX_BYTES, f"{f} is {f.stat().st_size} bytes"


@pytest.mark.slow
@pytest.mark.parametrize("name", shipped_models())
def test_shipped_model_reproduces_reported_episodes(name: str) -> None:
    env = gym.make("ReachBoom-v0")
    policy = LearnedPolicy.from_env(env, MODELS_DIR / name)
    reported = _records()[name][:N_EPISODES]
    got = [run_episode(env, policy, Episode(r["seed"]), name) for r in reported]
    assert [g.success for g in got] == [r["success"] for r in reported]  # flags: exactly
    np.testing.assert_allclose(
        [g.final_error for g in got], [r["final_error"] for r in reported], rtol=0, atol=FINAL_ERROR_ATOL
    )
    for g in got:
        assert g.limit_violations == 0
        assert np.all(np.asarray(g.peak_u) <= env.unwrapped.config.u_max_array)
