"""SCP-MPC (RTI, one QP per step) on ReachBoomTorque-v0 reaches goals within every safety limit."""

from __future__ import annotations

import os

import gymnasium as gym
import numpy as np
import pytest

import reachboom_gym.envs  # noqa: F401  (registers the envs)
from policies.constraints import BendingMomentConstraint
from policies.mpc import MPCPolicy
from studies.benchmarks.torque_mpc import episode, run


@pytest.mark.slow
@pytest.mark.parametrize("gravity", ["earth", "mars"])
def test_mpc_reaches_goals_within_limits(gravity: str) -> None:
    # seed 2 started the teleporting cold plan (mars) and the 4.7 cm stall (earth seed 4) before the
    # cold-weight continuation and the arrival floor of 1; the full budget runs ten seeds per preset
    seeds = [0, 2] if os.environ.get("REACHBOOM_BUDGET", "full") == "small" else list(range(10))
    for seed in seeds:
        r = episode(gravity, seed)
        assert r["success"], (gravity, seed, r)
        assert r["action"] <= 1e-9  # |u| / u_max - 1 (applied)
        assert r["speed"] <= 1e-5  # |qd| / qd_max - 1 (the plant's, relative)
        assert r["bending"] <= 1e-6  # N*m above the buckling moment


def test_cold_plan_needs_an_exact_penalty() -> None:
    """From the retracted start, a virtual-control weight of 10 buys a boom teleport (|v|_1 ~ 1 m): the
    policy must refuse that plan; the default weight sequence finds a dynamically consistent one."""
    env = gym.make("ReachBoomTorque-v0", gravity="mars")
    cfg = env.unwrapped.config  # type: ignore[attr-defined]
    obs, _ = env.reset(seed=2)
    x = np.asarray(obs[:6], dtype=float)
    xg = np.r_[np.asarray(obs[6:9], dtype=float), 0.0, 0.0, 0.0]
    cons = (BendingMomentConstraint(cfg.params, cfg.dynamics),)
    weak = MPCPolicy.from_env(env, constraints=cons, cold_weights=(10.0,))
    res = weak.cold_plan(x, xg, weak.planner.config.N)
    assert res.status == "failed" and "no dynamically consistent" in res.message
    assert res.virtual_control_norm > 0.1
    act, _ = weak.predict(obs)  # refused plan -> the braking fallback, not the teleport's first input
    assert weak.last_info["fallback"] == "brake"
    good = MPCPolicy.from_env(env, constraints=cons)
    res = good.cold_plan(x, xg, good.planner.config.N)
    assert res.status in ("converged", "max_iterations"), res.message
    assert res.virtual_control_norm < 1e-6
    assert float(np.max(np.abs(good.planner.dynamics_defect(res.states, res.inputs)))) < 1e-6
    env.close()


def test_cold_weights_validated() -> None:
    env = gym.make("ReachBoomTorque-v0", gravity="mars")
    with pytest.raises(ValueError, match="cold_weights"):
        MPCPolicy.from_env(env, cold_weights=(10.0, -1.0))
    env.close()


def test_suite_rows_report_every_preset() -> None:
    rows = run("small")
    names = [r["name"] for r in rows]
    assert len(rows) == 8 and all("torque MPC" in n for n in names)
    for r in rows[::2]:
        assert 0.0 <= r["value"] <= 100.0 and r["unit"] == "%"
        assert np.isfinite(r["worst_speed"]) and np.isfinite(r["worst_bending_Nm"])


def test_write_results_makes_table_json_and_figure(tmp_path) -> None:  # type: ignore[no-untyped-def]
    from studies.benchmarks.torque_mpc import write_results

    eps = {"mars": [episode("mars", 0)]}
    write_results(eps, tmp_path)
    md = (tmp_path / "torque_mpc.md").read_text()
    assert "| mars | 1 | 1 (100 %)" in md, md
    assert (tmp_path / "torque_mpc.png").stat().st_size > 1000
    assert '"mars"' in (tmp_path / "torque_mpc.json").read_text()
