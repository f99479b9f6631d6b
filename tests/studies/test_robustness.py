"""The robustness study: metrics (failure rate, CVaR), the grid, and a small study end to end."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from reachboom_gym.perturbations import PERTURBATIONS
from studies.robustness import (
    DEFAULT_COMBINED,
    DEFAULT_POLICIES,
    DEFAULT_STRESS_POLICIES,
    StudyConfig,
    combination_label,
    cvar,
    default_grid,
    make_study_policy,
    meets_target,
    run_cell,
    run_study,
    stress_grid,
    study_policies,
)

BUDGET = os.environ.get("REACHBOOM_BUDGET", "full")


@given(st.lists(st.floats(0, 10), min_size=1, max_size=50), st.floats(0.01, 1.0))
def test_cvar_laws(values: list[float], alpha: float) -> None:
    c = cvar(values, alpha)
    assert np.mean(values) - 1e-9 <= c <= max(values) + 1e-9
    assert cvar(values, 1.0) == pytest.approx(np.mean(values))
    assert cvar(values, 1e-6) == max(values)


def test_default_grid_is_big_enough() -> None:
    cfg = StudyConfig()
    assert len(cfg.policies) >= 5 and len(cfg.grid) >= 6 and cfg.goals >= 20
    assert all(len(v) == 3 for v in cfg.grid.values())
    envelope = len(cfg.policies) * (1 + sum(len(v) for v in default_grid().values()))
    stress = len(cfg.stress_policies) * sum(len(v) for v in stress_grid().values())
    combined = len(cfg.policies) * len(DEFAULT_COMBINED)
    assert len(cfg.cells()) == envelope + combined + stress
    assert sum(c["grid"] == "stress" for c in cfg.cells()) == stress > 0
    # at least three combinations of envelope levels, each of perturbations at their envelope levels
    assert len(DEFAULT_COMBINED) >= 3
    for combo in DEFAULT_COMBINED:
        assert len(combo) >= 2 and all(lv in PERTURBATIONS[n].levels for n, lv in combo)
    comb = [c for c in cfg.cells() if c["grid"] == "combined"]
    assert len(comb) == combined and all("level" not in c for c in comb)
    assert {c["perturbation"] for c in comb} == {combination_label(c) for c in DEFAULT_COMBINED}
    # the policy set: open-loop SCP, SCP-MPC, PD raw and saturated, and the learned policies
    assert {"scp", "mpc", "mpc_bare", "pd", "pd_saturated", "learned:distilled_mpc", "learned:ppo"} <= set(
        DEFAULT_POLICIES
    )
    assert set(cfg.stress_policies or ()) <= set(cfg.policies)
    assert cfg.stress_policies == DEFAULT_STRESS_POLICIES
    # a study of other policies runs the stress grid only for its own SCP-MPC variants
    assert StudyConfig(policies=("pd_saturated",)).stress_policies == ()
    assert StudyConfig(policies=("pd", "mpc")).stress_policies == ("mpc",)
    assert StudyConfig(policies=("pd", "mpc_bare")).stress_policies == ()
    assert all(c["policy"] == "pd_saturated" for c in StudyConfig(policies=("pd_saturated",)).cells())


def test_the_target_is_95_percent_and_zero_violations_of_any_kind() -> None:
    cell = {"success_rate": 0.95, "failure_rate": 0.0, "limit_violation_steps": 0}
    assert meets_target(cell) and not meets_target({**cell, "success_rate": 0.9})
    assert not meets_target({**cell, "failure_rate": 0.05})  # one episode with a violation, of any kind
    lost = {"success_rate": 0.9, "success_rate_recoverable": 1.0, "failure_rate": 0.1}
    assert not meets_target(lost) and not meets_target(lost, winnable_only=True)
    assert meets_target({**lost, "failure_rate_recoverable": 0.0}, winnable_only=True)
    assert meets_target(cell, winnable_only=True)  # no bound judged: every episode counts


def test_policy_lists_follow_the_registry(monkeypatch: pytest.MonkeyPatch) -> None:
    import policies.registry as registry

    assert study_policies() == DEFAULT_POLICIES
    assert DEFAULT_STRESS_POLICIES == ("mpc",)
    assert study_policies(["mpc", "learned:anything"]) == ("mpc", "learned:anything")
    monkeypatch.delitem(registry._REGISTRY, "mpc_paper")
    with pytest.raises(ValueError, match=r"unknown study policies \['mpc_paper'\]; registered: \[.*'mpc'"):
        study_policies()
    with pytest.raises(ValueError, match="nope"):
        study_policies(["pd", "nope"])


def test_combined_cells_are_checked() -> None:
    with pytest.raises(ValueError, match="at least two perturbations"):
        StudyConfig(combined=((("delay", 1.0),),))
    with pytest.raises(ValueError, match="'plant' stage"):
        StudyConfig(combined=((("plant_model", 0.1), ("param_mismatch", 0.1)),))
    with pytest.raises(ValueError, match="repeat"):
        StudyConfig(combined=((("delay", 1.0), ("push", 0.01)), (("push", 0.01), ("delay", 1.0))))


def test_a_level_cannot_be_in_both_grids() -> None:
    with pytest.raises(ValueError, match="both"):
        StudyConfig(grid={"delay": (1.0, 2.0)}, stress_grid={"delay": (2.0, 5.0)})


def test_bad_study_config_raises() -> None:
    with pytest.raises(ValueError, match="delay level"):
        StudyConfig(grid={"delay": (0.5,)})
    with pytest.raises(ValueError, match="unknown perturbation"):
        StudyConfig(grid={"wind": (1.0,)})
    with pytest.raises(ValueError, match="goals"):
        StudyConfig(goals=0)
    with pytest.raises(ValueError, match="unknown policy"):
        run_cell({**StudyConfig(policies=("nope",), grid={}, goals=1).cells()[0]})


def test_learned_policy_spec_is_pluggable_or_says_why_not() -> None:
    import gymnasium as gym

    env = gym.make("ReachBoom-v0")
    try:
        import policies.learned  # noqa: F401
    except ImportError:
        with pytest.raises(ValueError, match="policies.learned"):
            make_study_policy("learned:some/model.zip", env)
    else:
        with pytest.raises(ValueError, match="no model"):
            make_study_policy("learned:/nonexistent/model.zip", env)


@pytest.mark.slow
def test_small_study_end_to_end(tmp_path: Path) -> None:
    goals = 3 if BUDGET == "small" else 10
    cfg = StudyConfig(
        policies=("mpc", "pd", "pd_saturated"),
        grid={"delay": (2.0,), "push": (0.03,)},
        stress_grid={"push": (0.3,)},
        stress_policies=("pd_saturated",),
        combined=((("sensor_noise", 0.003), ("delay", 1.0)),),
        goals=goals,
    )
    study = run_study(cfg, tmp_path / "cells.jsonl", workers=2, progress=False)
    assert len(study.rows) == 3 * 4 + 1
    assert study.row("pd_saturated", "push", 0.3)["grid"] == "stress"
    combo = study.row("mpc", "delay=1,sensor_noise=0.003")
    assert combo["grid"] == "combined" and combo["level"] is None
    assert combo["perturbations"] == [["sensor_noise", 0.003], ["delay", 1.0]]
    mpc = study.row("mpc", "nominal", 0.0)
    assert mpc["success_rate"] == 1.0 and mpc["limit_violation_steps"] == 0
    # the paper's raw PD asks for more than the actuators give; saturated PD never does
    assert study.row("pd", "nominal", 0.0)["limit_violation_episodes"] > 0
    assert study.row("pd_saturated", "nominal", 0.0)["limit_violation_steps"] == 0
    for r in study.rows:
        worst_kind = max(
            r[k] for k in ("limit_violation_episodes", "range_violation_episodes", "speed_violation_episodes")
        )
        assert r["failure_rate"] >= worst_kind / r["episodes"]
        assert (r["peak_speed_ratio"] > 1.0) == (r["speed_violation_episodes"] > 0)
        assert r["final_error_mean"] - 1e-12 <= r["cvar_final_error"] <= r["final_error_max"] + 1e-12
    paths = study.write(tmp_path / "r.json", tmp_path / "r.md", tmp_path / "fig", wall_time_s=1.0)
    names = {p.name for p in paths}
    assert {"robustness_success.png", "robustness_violations.png", "robustness_cvar.png"} <= names
    assert "robustness_breaking_points.png" in names
    assert all(p.stat().st_size > 1000 for p in paths)
    md = (tmp_path / "r.md").read_text()
    assert "## Breaking points" in md and "| push | 0.3 |" in md and "*envelope*" in md
    assert (
        "| default | push | 0.03 | mpc |" in md
        and "| combined | delay=1,sensor_noise=0.003 | – | mpc |" in md
    )
    assert "## Combined perturbations" in md and "| delay=1,sensor_noise=0.003 |" in md
    # the violations table counts the mpc cells without any violation, from the same rows
    mpc_rows = [r for r in study.rows if r["policy"] == "mpc" and r["grid"] == "default"]
    clean = sum(r["failure_rate"] == 0.0 for r in mpc_rows)
    assert "### Violations over the envelope" in md and f"| mpc | {clean} / {len(mpc_rows)} |" in md


def test_physical_bounds_agree_with_what_happened() -> None:
    """A push that leaves a joint faster than it can brake before its stop must end out of range."""
    goals = 4 if BUDGET == "small" else 10
    cell = StudyConfig(
        policies=("pd_saturated",), grid={"push": (0.3,)}, stress_grid={}, goals=goals
    ).cells()[1]
    out = run_cell(cell)
    m, eps = out["metrics"], out["episodes"]
    judged = [e for e in eps if e["recoverable"] is not None]
    assert judged and m["unrecoverable_episodes"] == sum(not e["recoverable"] for e in judged) >= 1
    for e in judged:
        if e["unavoidable_exit"]:
            assert e["left_range"] and not e["success"], e
    assert 0.0 <= m["success_rate_recoverable"] <= 1.0
    # an Earth plant under the Mars model: the unholdable goals are those whose gravity load exceeds
    # the XL430 stall torque, computed here independently of the study
    from reachboom_gym.model import BoomParams, gravity_torque
    from reachboom_gym.perturbations import make_env

    cell = StudyConfig(
        policies=("pd_saturated",), grid={"gravity_mismatch": (1.636,)}, stress_grid={}, goals=goals
    )
    out = run_cell(cell.cells()[1])
    env = make_env("gravity_mismatch", 1.636, gravity="mars")
    earth = BoomParams.with_gravity("mars").replace(gravity=BoomParams.with_gravity("mars").gravity * 2.636)
    expected = 0
    for seed in range(goals):
        obs, _ = env.reset(seed=seed)
        tau = gravity_torque(obs[6:9].astype(float), earth)
        expected += bool(np.any(np.abs(tau) > np.asarray(earth.torque_max)))
    assert out["metrics"]["unholdable_goal_episodes"] == expected


def test_safety_is_judged_on_the_true_state_not_the_noisy_observation() -> None:
    from reachboom_gym.perturbations import make_env
    from studies.robustness import TrueStateRecorder, violation_kinds

    env = TrueStateRecorder(make_env("sensor_noise", 0.003, seed=0, gravity="mars"))
    obs, _ = env.reset(seed=0)  # at rest, retracted: d3 = 0.05 m, the lower limit
    observed = [obs[:6].astype(float)]
    for _ in range(30):
        obs, *_ = env.step(np.zeros(3))
        observed.append(obs[:6].astype(float))
    params = env.unwrapped.config.params
    true = violation_kinds(env.states, params, env.violation_steps)
    noisy = violation_kinds(observed, params)
    assert np.array_equal(env.states[-1], env.unwrapped.state)
    assert not true["left_range"] and true["violation_steps"] == 0 and true["peak_speed_ratio"] == 0.0
    assert noisy["left_range"]  # the noisy reading dips below 0.05 m


def test_a_revised_policy_is_recomputed_not_resumed(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    import policies.registry as registry
    from studies.sweep import cell_key

    cfg = StudyConfig(
        policies=("pd", "pd_saturated"), grid={"delay": (1.0,)}, stress_grid={}, combined=(), goals=1
    )
    first = run_study(cfg, tmp_path / "cells.jsonl", workers=1, progress=False)
    assert first.computed == 4
    keys = {c["policy"]: cell_key(c) for c in cfg.cells() if c["perturbation"] == "nominal"}
    # pd is revised: its cells get a new key, so resuming recomputes them and keeps pd_saturated's
    monkeypatch.setitem(registry.POLICY_VERSIONS, "pd", 7)
    cells = cfg.cells()
    assert all(c.get("policy_version") == 7 for c in cells if c["policy"] == "pd")
    assert all("policy_version" not in c for c in cells if c["policy"] == "pd_saturated")
    new_keys = {c["policy"]: cell_key(c) for c in cells if c["perturbation"] == "nominal"}
    assert new_keys["pd"] != keys["pd"] and new_keys["pd_saturated"] == keys["pd_saturated"]
    again = run_study(cfg, tmp_path / "cells.jsonl", workers=1, progress=False)
    assert again.computed == 2 and len(again.rows) == 4
    # the study's own revised policy carries its version
    assert registry.policy_version("mpc") == registry.POLICY_VERSIONS["mpc"] >= 3


def test_violations_of_every_kind_are_judged_on_the_true_state() -> None:
    """Speed demand counts although the (saturating) plant kept the rate at its limit; a stop contact
    counts although the state is in range."""
    from reachboom_gym.model import BoomParams
    from studies.robustness import violation_kinds

    p = BoomParams()
    vmax = p.qd_max[2]
    states = np.zeros((3, 6))
    states[:, 2] = 1.0
    states[1:, 5] = [vmax - 0.01, vmax]  # the motor saturates the boom at exactly its limit
    applied = np.array([[0.0, 0.0, 0.5 * 0.1 / 0.1], [0.0, 0.0, 0.5]])
    k = violation_kinds(states, p, 0, applied, np.zeros((2, 3)), dt=0.1)
    assert not k["over_speed"] and k["peak_speed_ratio"] == pytest.approx(1.0)
    assert k["speed_demand"] and k["violation_steps"] == 1  # only the second command asks too much
    assert not k["left_range"] and k["first_range_step"] is None
    contact = np.array([[0, 0, 0], [0, 0, -1]])
    k = violation_kinds(states, p, 0, np.zeros((2, 3)), contact, dt=0.1)
    assert k["left_range"] and k["first_range_step"] == 2 and k["violation_steps"] == 1
    assert not k["speed_demand"]
    assert violation_kinds(states, p, violation_steps=2)["violation_steps"] == 2  # the env's flags count


def test_a_sag_onto_the_stop_before_the_first_command_arrives_is_unwinnable() -> None:
    """A heavier plant behind a one-period delay sags onto d_min at step 1 whatever the policy sends:
    those episodes are flagged (early_contact), the others are not."""
    goals = 6 if BUDGET == "small" else 20
    cfg = StudyConfig(
        policies=("pd_saturated",),
        grid={},
        stress_grid={},
        combined=((("delay", 1.0), ("param_mismatch", 0.3)),),
        goals=goals,
    )
    out = run_cell(cfg.cells()[1])
    eps, m = out["episodes"], out["metrics"]
    sagged = [e for e in eps if e["first_range_step"] == 1]
    assert sagged and len(sagged) < len(eps)
    for e in eps:
        assert e["early_contact"] == (e["first_range_step"] == 1)
        assert e["recoverable"] is not e["early_contact"]
    assert m["early_contact_episodes"] == m["unrecoverable_episodes"] == len(sagged)
    assert m["failure_rate_recoverable"] <= m["failure_rate"]


def test_the_stored_study_re_renders_from_its_rows() -> None:
    """docs/results/robustness.json through the one renderer: every table comes from the rows."""
    import json

    from studies.robustness import StudyResult, study_markdown, study_summary_markdown

    path = Path(__file__).resolve().parents[2] / "docs" / "results" / "robustness.json"
    study = StudyResult.from_dict(json.loads(path.read_text()))
    md = study_markdown(study)
    for pol in study.config.policies:
        if pol.startswith("mpc"):
            rows = [r for r in study.rows if r["policy"] == pol and r["grid"] == "default"]
            met = f"{sum(meets_target(r) for r in rows)} / {len(rows)}"
            assert f"| {pol} | {met} |" in md
    assert sum(ln.startswith(("| default |", "| stress |", "| combined |")) for ln in md.splitlines()) == len(
        study.rows
    )
    summary = study_summary_markdown(study)
    assert "### Target" in summary and "### Breaking points (stress grid, success)" in summary
    assert "## All metrics" not in summary
