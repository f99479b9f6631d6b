"""Torque-model SCP/MPC benchmarks (issue 6): the seeded convergence suite and the speed targets.

Every planner here is the user's: ``SCPPlanner.from_env(gym.make("ReachBoomTorque-v0", gravity=g))``
(:func:`user_planner`; the suite adds its iteration cap, cost tolerance and the bending constraint,
:func:`env_planner`), which plans at the env's own discretization (12 RK4 substeps per 0.1 s).

Convergence suite: per gravity preset, random start/goal pairs (seeded) that are both holdable at rest
with 10 % torque margin (see :func:`reachboom_gym.model.safety.is_holdable`); the ``lagrangian`` SCP
(defaults of :class:`policies.scp.ScpConfig` for torque models: SCvx trust region, L1 virtual
control, feedback rollouts, second-order term, joint-speed limits, bending-moment constraint) plans
each with at most 30 SCP iterations in total: from the inverse-dynamics guess
(:func:`inverse_dynamics_guess`) with all 30, and only if that ends early without converging
(``failed`` / ``infeasible``), from the gravity-hold guess with what is left. A case *converges* when
the planner says ``converged`` and re-simulating its inputs open loop through the env's plant (the
same RK4 discretization) from x0 lands within 1 cm (joint-space infinity norm of q, m or rad) of the
planned end point. Iteration counts and wall times are reported as distributions (median, p90, max)
and a histogram PNG.

The suite runs twice: with the default settings (the SCvx tail aids on: second-order correction and
tube back-off of the state limits from iteration 6, backtracking, interpolated shrinking of a rejected
step's radius, model curvature scaling, back-off rows for the bending moment; docs/scp_design.md) and
without the tail aids (:data:`NO_TAIL_AIDS`), for comparison.

Speed (:data:`USER_PATH`): the plan of the paper's reach task (mars), default, without the tail aids
and with the coarser ``substeps=1`` (timed interleaved; each row also records how its plan lands when
played on the env's 12-substep plant, :func:`play_on_plant`), beside the paper-style loop (cvxpy
rebuilt every iteration), and the warm RTI step of ``MPCPolicy.from_env`` (one QP per step).
"""

from __future__ import annotations

import json
import os
import time
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from reachboom_gym.model import GRAVITY_PRESETS, BoomParams, inverse_kinematics, rollout
from reachboom_gym.model.safety import is_holdable
from reachboom_gym.plotting import save_figure
from studies.benchmarks import Row, load_avg, median, percentile, row
from studies.report import Column, markdown_table

FloatArray = NDArray[np.float64]

#: Sampling box of the suite's joint positions (inside the joint ranges): rad, rad, m.
SAMPLE_LOW = (-0.9 * np.pi, -1.3, 0.1)
SAMPLE_HIGH = (0.9 * np.pi, 0.7, 1.9)
#: Fraction of the actuator limits a sampled start/goal may need to hold still.
HOLD_MARGIN = 0.9
#: Re-simulation tolerance of a dynamically feasible plan, m (or rad).
RESIM_TOL = 0.01
MAX_ITERATIONS = 30
#: Absolute cost-change stop of the suite's planner (the paper's 1e-6 needs ~2x the iterations in the
#: linear tail of SCP on the gravity-loaded torque models; 1e-4 changes J by < 1e-4 relative).
COST_TOL = 1e-4
#: Iterations of the first start (inverse-dynamics guess): all of them. A second start (gravity-hold
#: guess) only gets what an early failure (``failed`` / ``infeasible``) left over: splitting 15 + 15
#: threw away the first start's progress (measured on 30 earth pairs: 57 % vs 87 % converged).
FIRST_TRY = MAX_ITERATIONS
#: Planner overrides of the suite's second configuration (the SCvx tail aids off, for comparison).
NO_TAIL_AIDS: dict[str, Any] = {"tail_aids": False}
PAPER_START = (0.0, 0.0, 0.05)
PAPER_GOAL = (0.5, 0.5, 1.5)


def sample_pairs(params: BoomParams, n: int, seed: int) -> list[tuple[FloatArray, FloatArray]]:
    """``n`` seeded (x0, x_goal) pairs at rest, (6,) each, both holdable with :data:`HOLD_MARGIN`."""
    rng = np.random.default_rng(seed)
    margin = HOLD_MARGIN * np.asarray(params.torque_max)
    out: list[tuple[FloatArray, FloatArray]] = []
    while len(out) < n:
        q = rng.uniform(SAMPLE_LOW, SAMPLE_HIGH, size=(2, 3))
        if np.all(is_holdable(q, params, margin)):
            out.append((np.r_[q[0], 0.0, 0.0, 0.0], np.r_[q[1], 0.0, 0.0, 0.0]))
    return out


def default_constraints(params: BoomParams, model: str) -> tuple[Any, ...]:
    """The physical safety constraints that are on by default: the bending moment."""
    from policies.constraints import BendingMomentConstraint

    return (BendingMomentConstraint(params, model),)


def make_planner(params: BoomParams, model: str = "lagrangian", **overrides: Any) -> Any:
    """An SCP planner for a torque model with the XL430 limits and the default safety constraints."""
    from policies.scp import ScpConfig, SCPPlanner

    kw: dict[str, Any] = {
        "dynamics": model,
        "params": params,
        "u_max": params.torque_max,
        "max_iterations": MAX_ITERATIONS,
        "cost_tol": COST_TOL,
        "constraints": default_constraints(params, model),
    }
    kw.update(overrides)
    return SCPPlanner(ScpConfig(**kw))


def env_planner(gravity: str, **overrides: Any) -> Any:
    """The suite's planner on the user path: ``SCPPlanner.from_env(gym.make("ReachBoomTorque-v0",
    gravity=gravity))`` (the env's model, params, limits, dt and its 12 RK4 substeps per 0.1 s) with the
    suite's iteration cap, cost tolerance and the bending-moment constraint, then ``overrides``."""
    import gymnasium as gym

    import reachboom_gym.envs  # noqa: F401  (registers the envs)
    from policies.scp import SCPPlanner

    env = gym.make("ReachBoomTorque-v0", gravity=gravity)
    cfg = env.unwrapped.config  # type: ignore[attr-defined]
    env.close()
    kw: dict[str, Any] = {
        "max_iterations": MAX_ITERATIONS,
        "cost_tol": COST_TOL,
        "constraints": default_constraints(cfg.params, cfg.dynamics),
    }
    kw.update(overrides)
    return SCPPlanner.from_env(env, **kw)


def plan_case(planner: Any, x0: FloatArray, xg: FloatArray) -> dict[str, Any]:
    """Plan one case and check it: a JSON-able record (status, iterations, time, re-simulation error)."""
    c = planner.config
    t0 = time.perf_counter()
    res = planner.plan(x0, xg, initial=inverse_dynamics_guess(planner, x0, xg), max_iterations=FIRST_TRY)
    iterations, qps = res.iterations, len(res.qp_times)
    trace = list(getattr(planner, "last_trace", []))
    if res.status != "converged" and iterations < MAX_ITERATIONS:  # second start: gravity-hold guess
        second = planner.plan(
            x0, xg, initial=gravity_hold_guess(planner, x0), max_iterations=MAX_ITERATIONS - iterations
        )
        iterations += second.iterations
        qps += len(second.qp_times)
        if second.status == "converged":  # else the record keeps the first start's plan and status
            res, trace = second, list(getattr(planner, "last_trace", []))
    elapsed = time.perf_counter() - t0
    try:
        with np.errstate(all="ignore"):
            xs = rollout(x0, res.inputs, c.dt, c.params, c.dynamics, c.substeps)
        resim = float(np.max(np.abs(xs[-1, :3] - res.states[-1, :3])))
    except ValueError:  # an unconverged plan's inputs can drive the model through a singular state
        resim = float("inf")
    if not np.isfinite(resim):
        resim = float("inf")
    ok = bool(res.status == "converged" and resim <= RESIM_TOL)
    # a necessary condition: each joint covers its distance within the horizon at its speed limit
    qd_max = np.asarray(c.params.qd_max, dtype=float)
    reachable = bool(np.max(np.abs(xg[:3] - x0[:3]) / qd_max) <= c.N * c.dt)
    ratios = [float(t["ratio"]) for t in trace[-5:]]
    costs = list(res.costs)
    tail = (costs[-6] - costs[-1]) / abs(costs[-1]) if len(costs) >= 6 and costs[-1] != 0 else float("nan")
    return {
        "x0": x0.tolist(),
        "x_goal": xg.tolist(),
        "status": res.status,
        "converged": ok,
        "reachable": reachable,
        "iterations": int(iterations),
        "qp_solves": int(qps),
        "solve_time": float(elapsed),
        "cost": float(res.cost),
        "resim_error": resim,
        "goal_error": float(np.max(np.abs(res.states[-1, :3] - xg[:3]))),
        "constraint_max": {k: float(v) for k, v in res.constraint_max.items()},
        "message": res.message,
        "final_radius": float(res.next_trust_radius),
        "last_ratios": ratios,
        "cost_drop_last5": float(tail),
    }


def convergence_suite(
    gravity: str,
    n: int,
    seed: int = 0,
    model: str = "lagrangian",
    progress: bool = False,
    **overrides: Any,
) -> list[dict[str, Any]]:
    """Run the seeded suite for one gravity preset: one record per case (see :func:`plan_case`).

    ``overrides``: ScpConfig fields on top of :func:`make_planner`'s (e.g. :data:`NO_TAIL_AIDS`)."""
    planner = env_planner(gravity, **({"dynamics": model} if model != "lagrangian" else {}), **overrides)
    pairs = sample_pairs(planner.config.params, n, seed)
    it: Any = pairs
    if progress:
        from tqdm import tqdm

        label = " no tail aids" if overrides.get("tail_aids") is False else ""
        it = tqdm(pairs, desc=f"SCP {model} {gravity}{label}", leave=False)
    return [plan_case(planner, x0, xg) for x0, xg in it]


def summarize(records: list[dict[str, Any]]) -> dict[str, Any]:
    """Convergence rate and iteration / time distributions of a list of case records.

    ``rate`` counts the pairs some plan could reach: a pair whose joint distance needs longer than the
    horizon (N dt) at the joint's speed limit is out of reach (``out_of_reach``), and the planner's honest
    answer there is ``goal_not_reached``; ``rate_all`` counts every pair."""
    iters = [r["iterations"] for r in records]
    times = [r["solve_time"] for r in records]
    conv = [r for r in records if r["converged"]]
    reach = [r for r in records if r.get("reachable", True)]
    return {
        "cases": len(records),
        "out_of_reach": len(records) - len(reach),
        "converged": len(conv),
        "rate": sum(r["converged"] for r in reach) / max(1, len(reach)),
        "rate_all": len(conv) / max(1, len(records)),
        "iterations": _dist([float(i) for i in iters]),
        "iterations_converged": _dist([float(r["iterations"]) for r in conv]),
        "qp_solves": _dist([float(r.get("qp_solves", r["iterations"])) for r in records]),
        "time_s": _dist(times),
        "max_resim_error": max((r["resim_error"] for r in records), default=float("nan")),
        "statuses": {
            s: sum(r["status"] == s for r in records) for s in sorted({r["status"] for r in records})
        },
    }


def _dist(xs: list[float]) -> dict[str, float]:
    if not xs:
        return {"median": float("nan"), "p90": float("nan"), "max": float("nan"), "mean": float("nan")}
    return {
        "median": median(xs),
        "p90": percentile(xs, 90),
        "max": float(max(xs)),
        "mean": float(np.mean(xs)),
    }


def paper_task(params: BoomParams) -> tuple[FloatArray, FloatArray]:
    """The paper's reach task as joint-space states at rest: x0, x_goal (6,)."""
    q0 = inverse_kinematics(np.asarray(PAPER_START), params)
    qg = inverse_kinematics(np.asarray(PAPER_GOAL), params)
    return np.r_[q0, 0.0, 0.0, 0.0], np.r_[qg, 0.0, 0.0, 0.0]


def _out_dir() -> Path:
    return Path(os.environ.get("REACHBOOM_RESULTS", "docs/results"))


def run(budget: str) -> list[Row]:
    """Benchmark rows; the full budget also writes ``docs/results/torque.{json,md}`` and a histogram."""
    small = budget == "small"
    n = 4 if small else 100
    rows: list[Row] = []
    configs: dict[str, dict[str, list[dict[str, Any]]]] = {"default": {}, "no tail aids": {}}
    for label, overrides in (("default", {}), ("no tail aids", NO_TAIL_AIDS)):
        for g in GRAVITY_PRESETS:
            recs = convergence_suite(g, n, seed=6, progress=not small, **overrides)
            configs[label][g] = recs
            s = summarize(recs)
            base = label == "default"
            suffix = "" if base else ", no tail aids"
            rows.append(
                row(
                    "torque",
                    f"SCP lagrangian converged, {g} ({s['cases']} pairs, {s['out_of_reach']} out of reach at "
                    f"the speed limits{suffix})",
                    100 * s["rate"],
                    "%",
                    ">= 98 %" if base else "",
                    s["rate"] >= 0.98 if base else None,
                    iterations_median=s["iterations"]["median"],
                    iterations_max=s["iterations"]["max"],
                    qp_solves_median=s["qp_solves"]["median"],
                    time_median_s=s["time_s"]["median"],
                    time_p90_s=s["time_s"]["p90"],
                )
            )
    rows += _speed_rows(small)
    if not small:
        write_results(configs, rows, _out_dir())
    return rows


#: The user path every speed row of this suite times (the README's and the env's invitation).
USER_PATH = 'SCPPlanner.from_env(gym.make("ReachBoomTorque-v0", gravity="mars")).plan(x0, xg)'


def user_planner(gravity: str = "mars", **overrides: Any) -> Any:
    """``SCPPlanner.from_env(gym.make("ReachBoomTorque-v0", gravity=gravity), **overrides)``: the
    planner a user gets (the env's model, limits, dt and 12 RK4 substeps; ScpConfig defaults)."""
    import gymnasium as gym

    import reachboom_gym.envs  # noqa: F401  (registers the envs)
    from policies.scp import SCPPlanner

    env = gym.make("ReachBoomTorque-v0", gravity=gravity)
    env.close()
    return SCPPlanner.from_env(env, **overrides)


def play_on_plant(planner: Any, res: Any, x0: FloatArray, xg: FloatArray) -> dict[str, float]:
    """A plan played on ``ReachBoomTorque-v0``'s own plant (its dt and RK4 substeps, which may be finer
    than the planner's): open loop (the plan's inputs) and closed loop (its TV-LQR feedback about the
    plan, computed on the planner's model). Returns the end point's joint-space error (max over q, rad
    or m) of both and the closed loop's worst excess of the torque and speed limits (relative, <= 0
    safe)."""
    from reachboom_gym.envs.task import default_substeps
    from reachboom_gym.model import closed_loop_rollout

    c = planner.config
    plant = default_substeps(c.dynamics, c.dt)
    with np.errstate(all="ignore"):
        xo = rollout(x0, res.inputs, c.dt, c.params, c.dynamics, plant)
        a, b, _ = planner.problem.linearize(res.states, res.inputs)
        from policies.scp.rollouts import tvlqr_gains

        gains = tvlqr_gains(planner.problem, a, b)
        xc, uc = closed_loop_rollout(
            x0, res.states, res.inputs, gains, c.u_max, c.dt, c.params, c.dynamics, plant
        )
    return {
        "plant_substeps": float(plant),
        "open_loop_end_error": float(np.max(np.abs(xo[-1, :3] - xg[:3]))),
        "closed_loop_end_error": float(np.max(np.abs(xc[-1, :3] - xg[:3]))),
        "closed_loop_torque_excess": float(np.max(np.abs(uc) / np.asarray(c.u_max) - 1.0)),
        "closed_loop_speed_excess": float(np.max(np.abs(xc[:, 3:]) / np.asarray(c.params.qd_max) - 1.0)),
    }


def _speed_rows(small: bool) -> list[Row]:
    params = BoomParams.with_gravity("mars")
    x0, xg = paper_task(params)
    rows: list[Row] = []
    reps = 3 if small else 21
    variants: tuple[tuple[str, dict[str, Any], str], ...] = (
        ("", {}, "<= 80 ms"),
        (", no tail aids", NO_TAIL_AIDS, ""),
        (", substeps=1 (coarser than the plant; not the default)", {"substeps": 1}, ""),
    )
    planners = [(label, user_planner("mars", **kw), target) for label, kw, target in variants]
    times: dict[str, list[float]] = {label: [] for label, _, _ in variants}
    results: dict[str, Any] = {}
    load0 = load_avg()
    for label, planner, _ in planners:  # warm-up: build the QP, the CasADi functions
        results[label] = planner.plan(x0, xg)
    for _ in range(reps):  # interleaved, so the shared machine's load hits every variant alike
        for label, planner, _ in planners:
            t0 = time.perf_counter()
            planner.plan(x0, xg)
            times[label].append(time.perf_counter() - t0)
    t_user = median(times[""])
    for (label, planner, target), (_, overrides, _) in zip(planners, variants, strict=True):
        res, t_med = results[label], median(times[label])
        played = play_on_plant(planner, res, x0, xg)
        rows.append(
            row(
                "torque",
                f"SCP plan paper task, lagrangian mars, user path{label}",
                1e3 * t_med,
                "ms",
                target,
                (t_med <= 0.080) if target else None,
                path=USER_PATH + ("" if not overrides else f", from_env(env, **{overrides})"),
                iterations=res.iterations,
                qp_solves=len(res.qp_times),
                cost=res.cost,
                status=res.status,
                min_ms=1e3 * min(times[label]),
                repeats=reps,
                load_avg_1min=load0,
                **played,
            )
        )
    slow = user_planner("mars", solver="cvxpy_rebuild")
    t0 = time.perf_counter()
    res_slow = slow.plan(x0, xg, max_iterations=2 if small else None)
    t_slow = time.perf_counter() - t0
    rows.append(
        row(
            "torque",
            "SCP plan paper task, user path with solver='cvxpy_rebuild' (paper-style)",
            1e3 * t_slow,
            "ms",
            "",
            None,
            iterations=res_slow.iterations,
            cost=res_slow.cost,
            speedup=t_slow
            / t_user
            * (1.0 if not small else results[""].iterations / max(1, res_slow.iterations)),
            load_avg_1min=load_avg(),
        )
    )
    rows += _mpc_rows(small)
    return rows


def mpc_step_times(steps: int, gravity: str = "mars", freeze_gc: bool = True) -> list[float]:
    """Wall times (s) of warm RTI MPC steps (1 QP each) on ReachBoomTorque-v0 from a seeded reset.

    Cold steps (the full SCP solve after a reset) are not counted. With ``freeze_gc`` the objects that
    exist after setup (env, policy, the first cold plan) are moved to Python's permanent GC generation
    before the loop, as a real-time control loop would: otherwise a generation-1 collection that scans
    them lands inside a step every ~50 steps (measured: up to 9 ms on a loaded machine).
    """
    import gc

    import gymnasium as gym

    import reachboom_gym.envs  # noqa: F401  (registers the envs)
    from policies.constraints import BendingMomentConstraint
    from policies.mpc import MPCPolicy

    env = gym.make("ReachBoomTorque-v0", gravity=gravity)
    cfg = env.unwrapped.config  # type: ignore[attr-defined]
    cons = (BendingMomentConstraint(cfg.params, cfg.dynamics),)
    pol = MPCPolicy.from_env(env, constraints=cons)
    obs, _ = env.reset(seed=0)
    out: list[float] = []
    frozen = False
    try:
        for _ in range(steps):
            t0 = time.perf_counter()
            act, _ = pol.predict(obs)
            dt = time.perf_counter() - t0
            if not pol.last_info.get("cold", True):
                out.append(dt)
            elif freeze_gc and not frozen:
                gc.collect()
                gc.freeze()
                frozen = True
            obs, _, term, trunc, _ = env.step(act)
            if term or trunc:
                obs, _ = env.reset()
    finally:
        if frozen:
            gc.unfreeze()
        env.close()
    return out


def _mpc_rows(small: bool) -> list[Row]:
    load0 = load_avg()
    steps = mpc_step_times(40 if small else 200)
    med, p99 = median(steps), percentile(steps, 99)
    facts = {"steps": len(steps), "load_avg_1min": load0, "gc": "frozen after setup"}
    name = "MPC step, MPCPolicy.from_env(ReachBoomTorque-v0 mars), warm"
    return [
        row("torque", f"{name} (median)", 1e3 * med, "ms", "<= 6 ms", med <= 6e-3, **facts),
        row("torque", f"{name} (p99)", 1e3 * p99, "ms", "<= 12 ms", p99 <= 12e-3, **facts),
    ]


def _spread(d: dict[str, float], scale: float = 1.0) -> str:
    """A :func:`_dist` as ``median / p90 / max`` (times ``scale``)."""
    return " / ".join(f"{scale * d[k]:.0f}" for k in ("median", "p90", "max"))


SUITE_COLUMNS: list[Column] = [
    ("config", "config"), ("gravity", "gravity"), ("cases", "cases"),
    ("out of reach at the speed limits", lambda r: r.get("out_of_reach", 0)), ("converged", "converged"),
    ("rate (of the reachable)", "rate", lambda v: f"{100 * v:.0f} %"),
    ("iterations med / p90 / max", "iterations", _spread),
    ("QP solves med / max", "qp_solves", lambda d: f"{d['median']:.0f} / {d['max']:.0f}"),
    ("time (ms) med / p90 / max", "time_s", lambda d: _spread(d, 1e3)),
]  # fmt: skip
STATUS_COLUMNS: list[Column] = [
    ("config", "config"), ("gravity", "gravity"),
    ("statuses", "statuses", lambda d: ", ".join(f"{n} {v}" for n, v in d.items())),
    ("iterations of the converged, med / p90 / max", "iterations_converged", _spread),
    ("largest re-simulation error (cm)", "max_resim_error", lambda v: f"{100 * v:.2g}"),
]  # fmt: skip
UNCONVERGED_COLUMNS: list[Column] = [
    ("config", "config"), ("gravity", "gravity"), ("case", "case"), ("status", "status"),
    ("iterations", "iterations"), ("final radius", "final_radius", ".3g"),
    ("ratio (last 5)", lambda r: float(np.median(r["last_ratios"])) if r.get("last_ratios") else None, ".2f"),
    ("J drop, last 5", "cost_drop_last5", lambda v: f"{100 * v:.2f} %"),
]  # fmt: skip
ROW_COLUMNS: list[Column] = [
    ("benchmark", "name"), ("value", "value", ".4g"), ("unit", "unit"), ("target", "target"), ("ok", "ok"),
]  # fmt: skip

INTRO = f"""Seeded suite (seed 6): random start/goal pairs holdable with {100 * HOLD_MARGIN:.0f} % of the
XL430 torques, `lagrangian` model, <= {MAX_ITERATIONS} SCP iterations (linearizations) from the
inverse-dynamics guess (a gravity-hold restart only gets what an early failure left, and its plan is
recorded only if it converges). Converged = status
`converged` and open-loop re-simulation of the inputs within {RESIM_TOL * 100:g} cm of the planned end
point; the rate counts the pairs a plan could reach (out of reach: a joint needs longer than the
horizon N dt = 10 s at its speed limit, where the planner's answer is `goal_not_reached`). Two planner
configurations on the same pairs: `default` (the torque-model defaults of `ScpConfig`, tail aids on)
and `no tail aids` (`ScpConfig(tail_aids=False)`). Generated by
`python scripts/benchmark.py --suites torque`."""
PLANNER_NOTE = """The planner (`policies/scp/`): single shooting with a TV-LQR closed-loop rollout per
iterate, SCvx trust region, virtual control at 1e3, joint ranges and speed limits as L1 rows charged as
in the merit, the PSD part of the dynamics' Lagrangian curvature, the SCvx stationarity stop, and the
tail aids (correction QP and tube from iteration 6, backtracking, model curvature scaling, bending
back-off rows, interpolated shrinking); docs/scp_design.md gives the reasons for each. `iterations`
counts linearizations (the 30-iteration cap); the QP-solve column counts the correction QPs too."""
UNCONVERGED_NOTE = f"""Cases that did not converge: final trust radius, median SCvx ratio of the last five
subproblems, and how much J fell over the last five accepted iterations (a slow tail: still falling when
the {MAX_ITERATIONS} iterations ran out)."""
USER_PATH_NOTE = """The suite's planner is the user's: `SCPPlanner.from_env(gym.make("ReachBoomTorque-v0",
gravity=g))` with the suite's cap, cost tolerance and bending constraint, so it plans at the env's own
discretization (dt 0.1 s, 12 RK4 substeps) and re-simulation is on the env's plant, where a plan is exact
(each accepted iterate is a closed-loop rollout of that discretization). A coarser planner
(`from_env(env, substeps=1)`) is cheaper, but open loop on the 12-substep plant the loaded boom's
instability takes its plan metres off (the `substeps=1` speed row records how far); only with the plan's
TV-LQR feedback does it land (same row)."""


def suite_rows(data: dict[str, Any]) -> list[dict[str, Any]]:
    """One row per (configuration, gravity) of ``torque.json``'s ``summary`` (see :func:`summarize`)."""
    return [{"config": k, "gravity": g, **s} for k, by_g in data["summary"].items() for g, s in by_g.items()]


def unconverged_rows(data: dict[str, Any]) -> list[dict[str, Any]]:
    """One row per case of ``torque.json``'s ``cases`` that did not converge (see :func:`plan_case`)."""
    return [
        {"config": k, "gravity": g, "case": i, **r}
        for k, by_g in data["cases"].items()
        for g, recs in by_g.items()
        for i, r in enumerate(recs)
        if not r["converged"]
    ]


def render(data: dict[str, Any]) -> str:
    """``torque.md`` from the contents of ``torque.json`` (``summary``, ``rows``, ``cases``)."""
    blocks = [
        "## Torque-model SCP: convergence suite and speed",
        INTRO,
        markdown_table(suite_rows(data), SUITE_COLUMNS),
        "Statuses, and iterations of the converged cases:",
        markdown_table(suite_rows(data), STATUS_COLUMNS),
        PLANNER_NOTE,
        UNCONVERGED_NOTE,
        markdown_table(unconverged_rows(data), UNCONVERGED_COLUMNS),
        USER_PATH_NOTE,
        markdown_table(data["rows"], ROW_COLUMNS),
    ]
    return "\n\n".join(b if isinstance(b, str) else "\n".join(b) for b in blocks) + "\n"


def write_results(configs: dict[str, dict[str, list[dict[str, Any]]]], rows: list[Row], out: Path) -> None:
    """Write torque.json (all records), torque.md (:func:`render`) and torque_hist.png into ``out``.

    ``configs``: planner configuration label (``default``, ``no tail aids``) -> gravity -> case records.
    """
    out.mkdir(parents=True, exist_ok=True)
    summaries = {k: {g: summarize(r) for g, r in suites.items()} for k, suites in configs.items()}
    data = {"summary": summaries, "rows": rows, "cases": configs}
    (out / "torque.json").write_text(json.dumps(data, indent=1))
    (out / "torque.md").write_text(render(data))
    _histogram(configs, out / "torque_hist.png")


def rerender(out: Path) -> None:
    """Rewrite ``out/torque.md`` from ``out/torque.json`` (nothing re-run)."""
    (out / "torque.md").write_text(render(json.loads((out / "torque.json").read_text())))


def _histogram(configs: dict[str, dict[str, list[dict[str, Any]]]], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(len(configs), 2, figsize=(10, 3.4 * len(configs)), squeeze=False)
    bins = np.arange(0.5, MAX_ITERATIONS + 1.5)
    for row_axes, (k, suites) in zip(axes, configs.items(), strict=True):
        for g, recs in suites.items():
            row_axes[0].hist([r["iterations"] for r in recs], bins=bins, histtype="step", label=g, lw=1.5)
            row_axes[1].hist([1e3 * r["solve_time"] for r in recs], bins=30, histtype="step", label=g, lw=1.5)
        row_axes[0].set_xlabel(f"SCP iterations ({k})")
        row_axes[1].set_xlabel(f"plan time (ms) ({k})")
        for ax in row_axes:
            ax.set_ylabel("cases")
            ax.legend()
    fig.suptitle("Torque-model SCP (lagrangian) on the seeded suite")
    fig.tight_layout()
    save_figure(fig, path, dpi=120)


def inverse_dynamics_guess(planner: Any, x0: FloatArray, xg: FloatArray) -> tuple[FloatArray, FloatArray]:
    """The planner's quintic inverse-dynamics guess (``SCPPlanner.inverse_dynamics_guess``)."""
    return planner.inverse_dynamics_guess(x0, xg)


def gravity_hold_guess(planner: Any, x0: FloatArray) -> tuple[FloatArray, FloatArray]:
    """Gravity-compensating torques held from x0 and their open-loop rollout: (N+1, 6), (N, 3)."""
    from reachboom_gym.model import gravity_torque

    c = planner.config
    u = np.clip(gravity_torque(x0[:3], c.params), -np.asarray(c.u_max), np.asarray(c.u_max))
    us = np.tile(u, (c.N, 1))
    return rollout(x0, us, c.dt, c.params, c.dynamics, c.substeps), us
