"""The paper reproduction: metric laws, and the measured value of every numeric claim on the paper's settings.

Where a claim does not hold as the paper words it, the test pins what we measured (and the verdict
``differs``); where it holds, the test asserts the measured property itself, not only the verdict.
"""

from __future__ import annotations

import json
import os
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from reachboom_gym.backends.dynamixel.config import DynamixelConfig, prototype_config_path
from reachboom_gym.config import ACTUATOR_LIMIT_PRESETS, PAPER_REACH_GOAL, PAPER_REACH_INIT
from reachboom_gym.model import inverse_kinematics
from studies.reproduction import (
    LEVELS,
    VERDICTS,
    PaperSettings,
    ReproductionReport,
    Trajectory,
    hardware_available,
    overshoot,
    path_ratio,
    printed_ik,
    progress_at,
    reproduce,
    saturated_fraction,
    settling_time,
    task_states,
)

BUDGET = os.environ.get("REACHBOOM_BUDGET", "full")
FIGURES = (
    "paper_fig3_paths",
    "paper_fig4_efforts",
    "paper_fig5_joints",
    "paper_fig6_pd_paths",
    "paper_fig7_pd_efforts",
    "paper_fig8_pd_joints",
    "paper_fig10_hw_joints",
    "paper_fig11_hw_loads",
)


# ----------------------------------------------------------------------------------------- metric laws
def test_saturated_fraction_counts_the_window() -> None:
    u = np.zeros((100, 3))
    u[:20, 0] = -0.075  # at the limit for the first 2 s
    u[:5, 1] = 0.075 * (1 - 1e-4)  # within rtol of it
    u[50, 2] = 0.49  # below: 2 % off
    lim = (0.075, 0.075, 0.5)
    assert saturated_fraction(u, lim, 0.1, 0, 2.0) == pytest.approx([1.0, 0.25, 0.0])
    assert saturated_fraction(u, lim, 0.1) == pytest.approx([0.2, 0.05, 0.0])
    assert saturated_fraction(u, lim, 0.1, 2.0) == pytest.approx([0.0, 0.0, 0.0])
    with pytest.raises(ValueError, match="window"):
        saturated_fraction(u, lim, 0.1, 20.0)
    with pytest.raises(ValueError, match="u_max"):
        saturated_fraction(u, (1.0, 1.0), 0.1)


@given(st.floats(0.05, 3.0), st.floats(0.01, 0.2))
def test_settling_time_of_an_exponential(rate: float, band: float) -> None:
    t = np.arange(0, 200) * 0.05
    e = np.exp(-rate * t)
    ts = settling_time(t, e, band)
    if np.isnan(ts):
        assert e[-1] > band  # still outside at the end
    else:
        k = int(round(ts / 0.05))
        assert np.all(e[k:] <= band) and (k == 0 or e[k - 1] > band)
        assert ts == pytest.approx(np.log(1 / band) / rate, abs=0.051)  # the continuous answer, on the grid


@given(st.floats(-2, 2), st.floats(0.1, 2), st.floats(0, 0.5), st.booleans())
def test_overshoot_is_direction_and_shift_invariant(
    y0: float, move: float, amount: float, down: bool
) -> None:
    s = np.linspace(0, 1, 50)
    shape = s + amount * np.sin(np.pi * s)  # overshoots by up to ~amount of the move
    y = y0 + (-move if down else move) * shape
    yg = y0 + (-move if down else move)
    a, frac, k = overshoot(y, y0, yg)
    a2, frac2, _ = overshoot(-(y - 3.0), -(y0 - 3.0), -(yg - 3.0))
    assert a == pytest.approx(a2) and frac == pytest.approx(frac2)
    assert frac == pytest.approx(a / move)
    assert a >= 0 and (amount > 0 or a == pytest.approx(0, abs=1e-12))
    mono = y0 + (yg - y0) * s
    assert overshoot(mono, y0, yg)[0] == 0.0


@given(st.lists(st.tuples(*[st.floats(-1, 1)] * 3), min_size=3, max_size=20))
def test_path_ratio_is_at_least_one(points: list[tuple[float, float, float]]) -> None:
    p = np.array(points)
    if np.linalg.norm(p[-1] - p[0]) < 1e-3:
        return
    assert path_ratio(p) >= 1 - 1e-12
    line = np.linspace(p[0], p[-1], 7)
    assert path_ratio(line) == pytest.approx(1.0)


@given(st.floats(-0.5, 0.5), st.floats(-0.5, 0.5), st.floats(0.2, 1.5))
def test_printed_ik_agrees_with_ours_when_z_exceeds_x(x: float, y: float, dz: float) -> None:
    p = np.array([x, y, x + dz])
    if not 0.05 <= np.linalg.norm(p) <= 2.0:
        return
    assert printed_ik(p) == pytest.approx(inverse_kinematics(p), abs=1e-9)


def test_printed_ik_loses_the_quadrant_when_x_exceeds_z() -> None:
    p = np.array([0.8, 0.3, 0.2])
    assert abs(printed_ik(p)[0] - inverse_kinematics(p)[0]) == pytest.approx(np.pi)


def test_progress_at_and_trajectory_properties() -> None:
    x0, xg = task_states(PAPER_REACH_INIT, PAPER_REACH_GOAL)
    s = np.linspace(0, 1, 11)[:, None]
    states = np.hstack(((1 - s) * x0[:3] + s * xg[:3], np.zeros((11, 3))))
    tr = Trajectory("line", 0.1, states, np.zeros((10, 3)), x0[:3], xg[:3])
    assert progress_at(tr, 0.5) == pytest.approx([0.5, 0.5, 0.5])
    assert tr.p_ee[0] == pytest.approx(PAPER_REACH_INIT) and tr.p_goal == pytest.approx(PAPER_REACH_GOAL)
    assert tr.distance[-1] == pytest.approx(0, abs=1e-12)
    with pytest.raises(ValueError, match="outside"):
        progress_at(tr, 5.0)


@pytest.mark.parametrize(
    "kw, match",
    [
        ({"N": 5}, "N"),
        ({"dt": -0.1}, "dt"),
        ({"rock_level": "gentle"}, "rock_level"),
        ({"pd_kp": 0.0}, "pd_kp"),
        ({"saturation_rtol": 0.7}, "saturation_rtol"),
        ({"timing_solvers": ("gurobi",)}, "solver"),
        ({"Q": (1.0, 1.0)}, "Q"),
    ],
)
def test_settings_reject_bad_values(kw: dict[str, object], match: str) -> None:
    with pytest.raises(ValueError, match=match):
        PaperSettings(**kw)  # type: ignore[arg-type]


def test_scp_config_rejects_an_unknown_level() -> None:
    with pytest.raises(ValueError, match="level"):
        PaperSettings().scp_config("gentle")


# ------------------------------------------------------------------------------ the paper's settings
@pytest.fixture(scope="module")
def report(tmp_path_factory: pytest.TempPathFactory) -> tuple[ReproductionReport, Path]:
    """One full reproduction on the authors' settings (figures and emulator replay included)."""
    out = tmp_path_factory.mktemp("paper")
    rep = reproduce(PaperSettings(), out_dir=out / "out", docs_dir=out / "repo", progress=False)
    return rep, out


def _values(rep: ReproductionReport, claim: str) -> dict[str, object]:
    return rep.claim(claim).values


@pytest.mark.slow
def test_claim_1_converges_within_10_iterations(report: tuple[ReproductionReport, Path]) -> None:
    rep, _ = report
    assert rep.claim("1").verdict == "holds"
    for lv in LEVELS:
        for solver, t in rep.metrics["levels"][lv]["timings"].items():
            assert t["status"] == "converged", (lv, solver)
            assert 2 <= t["iterations"] <= 3, (lv, solver)  # linear f_d: one step, then confirmation
            assert t["solve_time_s"] > 0
    assert set(rep.metrics["levels"]["strict"]["timings"]) == {"piqp", "cvxpy_rebuild"}


@pytest.mark.slow
def test_claim_2_saturation(report: tuple[ReproductionReport, Path]) -> None:
    rep, _ = report
    m = rep.metrics["levels"]
    assert m["strict"]["saturated_first_window"][:2] == [1.0, 1.0]
    assert m["moderate"]["saturated_first_window"][0] >= 0.9
    assert rep.claim("2a").verdict == "holds"
    # lenient: the note holds exactly, theta1 touches its limit at the first step only
    assert m["lenient"]["saturated_steps"] == [[0], []]
    assert rep.claim("2b").verdict == "differs"
    # strict is bang-bang on theta1 for the whole horizon, not only the first 2 s
    assert m["strict"]["saturated_after_window"][0] >= 0.8
    assert m["moderate"]["saturated_after_window"][:2] == [0.0, 0.0]
    assert rep.claim("2c").verdict == "differs"


@pytest.mark.slow
def test_claim_3_u3_identical_across_levels(report: tuple[ReproductionReport, Path]) -> None:
    rep, _ = report
    v = _values(rep, "3")
    assert v["u3_max_abs_difference"] <= 0.005  # 1 % of 0.5 m/s^2 (PIQP accuracy)
    assert v["u3_max_abs_difference_by_solver"]["cvxpy_rebuild"] <= 1e-5  # Clarabel: to the optimum
    assert rep.claim("3").verdict == "holds"
    d3 = _values(rep, "7")["d3_effort"]
    assert max(d3) - min(d3) <= 1e-3 * max(d3)  # so no d3/shoulder tradeoff
    assert rep.claim("7").verdict == "differs"


@pytest.mark.slow
def test_claim_4_convergence_and_overshoot(report: tuple[ReproductionReport, Path]) -> None:
    rep, _ = report
    m = rep.metrics["levels"]
    ee = [m[lv]["ee_settling_s"] for lv in LEVELS]
    assert ee[0] > ee[1] > ee[2] and rep.claim("4a").verdict == "holds"
    frac = {lv: m[lv]["overshoot_fraction"] for lv in LEVELS}
    assert frac["strict"][0] < 1e-3  # strict theta1 creeps in without overshoot
    assert all(0.01 <= f <= 0.05 for lv in ("moderate", "lenient") for f in frac[lv])
    assert rep.claim("4b").verdict == "differs"
    assert _values(rep, "4b")["no_midway_overshoot"] == ["strict theta1"]


@pytest.mark.slow
def test_claim_5_pd_against_scp(report: tuple[ReproductionReport, Path]) -> None:
    rep, _ = report
    pm = rep.metrics["pd"]
    x0, xg = task_states(PAPER_REACH_INIT, PAPER_REACH_GOAL)
    # PD's peak is its first input Kp (q_goal - q0); SCP's is the moderate limit
    expected = 5.0 * np.abs(xg[:3] - x0[:3]) / np.asarray(ACTUATOR_LIMIT_PRESETS["moderate"])
    assert pm["peak_ratio"] == pytest.approx(expected, rel=1e-4)
    assert min(pm["peak_ratio"]) > 15 and rep.claim("5a").verdict == "holds"
    ts_pd, ts_scp = pm["joint_settling_pd_s"], pm["joint_settling_scp_s"]
    assert all(a < b for a, b in zip(ts_pd, ts_scp, strict=True)) and rep.claim("5b").verdict == "holds"
    assert max(ts_pd) <= 3.5  # overdamped poles -1.38 and -3.62 1/s
    assert max(pm["overshoot_fraction_pd"]) < 1e-6 and rep.claim("5c").verdict == "holds"
    assert rep.claim("9").verdict == "holds"


@pytest.mark.slow
def test_claim_6_bounds_hold_over_the_horizon(report: tuple[ReproductionReport, Path]) -> None:
    rep, _ = report
    for lv in LEVELS:
        run = rep.levels[lv]
        assert np.all(np.abs(run.trajectory.inputs) <= run.u_max)
        assert max(rep.metrics["levels"][lv]["bound_usage"]) >= 0.999  # something is at its limit
        assert run.replay_error < 1e-5  # the env plays the plan exactly (float32 observations)
    assert rep.claim("6").verdict == "holds"


@pytest.mark.slow
@pytest.mark.hardware
def test_hardware_claims_on_the_emulator(report: tuple[ReproductionReport, Path]) -> None:
    rep, _ = report
    if not hardware_available():
        assert rep.hardware is None and rep.claim("10d").verdict == "not run"
        return
    hw = rep.hardware
    assert hw is not None
    hm = rep.metrics["hardware"]
    assert hm["info"]["torque_enabled_after"] == [0, 0, 0]
    assert hm["displacement_nominal"][0] == pytest.approx(0.1028, abs=1e-3)  # vs the paper's ~0.15
    assert hm["displacement_nominal"][1] == pytest.approx(-0.0132, abs=1e-3)  # vs ~0.02
    assert rep.claim("10a").verdict == "differs" and rep.claim("10c").verdict == "differs"
    # the deployer saturates at its 0.17 m/s and falls behind the 0.41 m/s plan
    assert hm["peak_speed_nominal"][2] > 0.4
    assert hm["peak_speed_measured"][2] == pytest.approx(0.17, abs=0.01)
    assert hm["d3_lag_max_m"] > 0.2 and rep.claim("10d").verdict == "holds"
    assert hm["max_tracking_error"][0] < 0.02  # theta1 follows (quantized velocity units)
    # one logged sample per control cycle of the prototype's loop over the whole replay
    rate = DynamixelConfig.from_toml(prototype_config_path()).rate_hz
    assert hw.t.size >= 0.9 * rate * hw.t[-1] and np.all(np.diff(hw.t) > 0)


@pytest.mark.slow
def test_outputs_json_tables_and_figures(report: tuple[ReproductionReport, Path]) -> None:
    rep, root = report
    out = root / "out"
    data = json.loads((out / "results.json").read_text())
    ids = [c["id"] for c in data["claims"]]
    assert {"1", "2a", "2b", "3", "4a", "4b", "5a", "5b", "6"} <= set(ids)
    assert all(c["verdict"] in VERDICTS and c["measured"] and c["rule"] for c in data["claims"])
    assert sum(data["summary"].values()) == len(ids)
    assert len(data["trajectories"]["moderate"]["inputs"]) == 100
    md = (out / "paper_claims.md").read_text()
    assert md.count("\n| ") >= len(ids) and "Where we differ" in md and "five entries" in md
    expected = FIGURES if rep.hardware is not None else FIGURES[:6]
    for name in expected:
        for folder in (out, root / "repo" / "docs" / "figures"):
            png = folder / f"{name}.png"
            assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and png.stat().st_size > 10_000, png
    docs_md = (root / "repo" / "docs" / "results" / "paper_claims.md").read_text()
    assert "](docs/figures/paper_fig3_paths.png)" in docs_md
