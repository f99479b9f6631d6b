"""The torque SCP on the user path (from_env, the env's 12 RK4 substeps): its plan replays on the env's
plant, and the cheap second-order term is close to the exact one."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import reachboom_gym.envs  # noqa: F401  (registers the envs)
from policies.scp import SCPPlanner
from policies.scp.subproblem import HESSIAN_METHOD, lagrangian_hessian
from reachboom_gym.backends.sim import SimBackend
from studies.benchmarks.torque import RESIM_TOL, paper_task, play_on_plant, user_planner


@pytest.fixture(scope="module")
def planned() -> tuple[SCPPlanner, object, np.ndarray, np.ndarray]:
    planner = user_planner("mars")
    x0, xg = paper_task(planner.config.params)
    return planner, planner.plan(x0, xg), x0, xg


def test_user_path_plans_at_the_envs_discretization_and_replays_on_its_plant(planned: tuple) -> None:
    planner, res, x0, xg = planned
    env = gym.make("ReachBoomTorque-v0", gravity="mars")
    assert planner.config.substeps == env.unwrapped.config.substeps == 12  # type: ignore[attr-defined]
    assert res.status == "converged"
    assert res.cost == pytest.approx(0.578767, rel=1e-5)
    played = play_on_plant(planner, res, x0, xg)
    assert played["plant_substeps"] == 12
    assert played["open_loop_end_error"] <= RESIM_TOL  # the inputs alone, open loop on the plant
    assert played["closed_loop_torque_excess"] <= 1e-9
    # step by step through the plant the env steps (its SimBackend, same config): the plan's states
    cfg = env.unwrapped.config  # type: ignore[attr-defined]
    plant = SimBackend(cfg.params, cfg.dynamics, cfg.dt, cfg.substeps)
    xs = [plant.reset(x0)]
    for u in res.inputs:
        xs.append(plant.step(u)[0])
    assert np.max(np.abs(np.array(xs) - res.states)) <= 1e-9


def test_second_order_methods_agree_with_the_exact_term_and_are_psd(planned: tuple) -> None:
    planner, res, _, _ = planned
    p = planner.problem
    a, b, _ = p.linearize(res.states, res.inputs)
    duals = planner._duals
    assert duals is not None
    blocks = {
        m: lagrangian_hessian(p, res.states, res.inputs, (a, b), duals, m)
        for m in ("exact", "coarse", "taylor")
    }
    scale = np.linalg.norm(blocks["exact"])
    assert scale > 0
    assert np.linalg.norm(blocks["coarse"] - blocks["exact"]) <= 1e-2 * scale  # measured 1e-4
    assert np.linalg.norm(blocks["taylor"] - blocks["exact"]) <= 0.3 * scale  # measured 0.11
    for h in blocks.values():
        assert np.min(np.linalg.eigvalsh(h)) >= -1e-9 * scale
    assert HESSIAN_METHOD in blocks
    with pytest.raises(ValueError, match="Hessian method"):
        lagrangian_hessian(p, res.states, res.inputs, (a, b), duals, "newton")
