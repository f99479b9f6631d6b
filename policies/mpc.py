"""Receding-horizon SCP (SCP-MPC), real-time-iteration style.

Every step re-plans from the measured state [q, qd] to [q_goal, 0]. The first step of an episode (or
after a goal change) is *cold*: a full SCP solve from the planner's initial guess. Every later step is
*warm*: the previous plan shifted by one step (last state and input repeated), its first state replaced
by the measurement, then ``iterations_per_step`` convex subproblems (1 = RTI, one QP), starting from the
trust radius the previous step's (adaptive) update left. The first input of the new plan is applied; it
lies within the actuator limits because they are variable bounds of the QP.

Which SCP machinery the closed loop runs (:mod:`policies.scp`). ``accel``: the paper's loop (fixed trust
region) cold, then one QP per step. Torque models (``from_env`` defaults): *multiple shooting*
(``feedback_rollout=False``, the QP's own iterate; the RTI steps never roll out either). The cold plan
runs the SCvx ratio test and adaptive trust region with virtual control (the weight continuation of
:data:`TORQUE_COLD_WEIGHTS`), hard state limits, and ends with one TV-LQR closed-loop rollout that must
stay within ``FEEDBACK_TOL`` of the plan; the warm steps are RTI with :data:`TORQUE_RTI_WEIGHT`. It leaves
out what the offline planner's single shooting adds: per-iterate feedback rollouts, the second-order
(Lagrangian curvature) term, soft state limits and the tail aids. Measured on ``ReachBoomTorque-v0``
(seeds 0-4 per gravity preset, docs/scp_design.md): without them 20/20 episodes at the goal within every
limit, warm step median 7-8 ms; with them (``feedback_rollout=True``) 19/20 and 19-36 ms: they stay out.

Safe by default (``from_env``, preset ``safe``): the planner's joint-speed limits (``params.qd_max``),
joint ranges and actuator limits are QP constraints for every dynamics model; for ``accel`` the speed
at the next stage is q̇ + u dt, so the applied input never asks a joint for more than its speed limit.
``preset="paper"`` plans the paper's problem (no speed limits). A measured state beyond a joint stop
(a noisy reading: the joint cannot be there) is projected into the range first, a velocity into the
stop dropped (``info["projected"]``).

Robust by default on the ``accel`` model (``from_env``, ``estimator=None``): the MPC plans from the
estimate of :mod:`policies.estimation` instead of the raw measurement. A Kalman filter bank (accel model
+ an input disturbance w per joint, one filter per candidate actuation delay of :data:`ROBUST_DELAYS`
periods, MMAE) filters the measured q, qd; the MPC plans from the most probable filter's state
propagated over that delay (Smith predictor) and subtracts the estimated w from its command (offset-free:
friction, an inner loop's offset, a mass error); joint speed caps are identified online; the planner's
joint-speed limits are backed off by :data:`ROBUST_SPEED_MARGIN` and each command's speed demand
|q̇_hat + u dt| is clipped there (the estimate's error stays inside the true limit). ``estimator=False``
is the bare loop on the measured state (no filter, no back-off: e.g. a study of what the estimator buys,
or the paper's reference). Torque models run the bare loop (the filter models the accel plant).

If a subproblem fails (infeasible or a solver error), the policy falls back: first to the shifted
previous plan (while it has inputs left), then to braking, u = -K_b qd (accel) or G(q) - K_b qd scaled
by the mass matrix (torque models), clipped to the limits. ``last_info`` (and ``infos[i]`` per
environment) says what happened at the latest step.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from policies.base import BasePolicy, FloatArray, env_config
from policies.estimation import EstimatingPolicy
from policies.scp import ScpConfig, SCPPlanner, ScpResult
from policies.scp.planner import project_state
from reachboom_gym.config import split_observation
from reachboom_gym.model import gravity_torque, mass_diagonal
from reachboom_gym.model.dynamics import TORQUE_MODELS

#: Default MPC horizon in seconds (the paper's 10 s planning window).
DEFAULT_HORIZON_S = 10.0
#: Stage weights of the torque-model MPC (positions 50x / 500x the paper's Q): with the paper's Q the
#: receding plan keeps postponing the costly move against gravity and the boom never deploys.
TORQUE_MPC_Q: tuple[float, ...] = (1.0, 1.0, 1.0, 0.01, 0.01, 0.01)
#: Longest RK4 substep of the torque-model MPC's model, s (one per period: the same episodes as 0.05 s,
#: at half the linearization cost; earth and mars seeds 0-9).
TORQUE_MPC_SUBSTEP_S = 0.1
#: PIQP tolerance of the torque-model MPC's QPs (one RTI QP is one step of an unfinished SQP; 1e-9
#: costs 2 interior-point iterations more for the same episodes).
TORQUE_MPC_QP_EPS = 1e-6
#: Virtual-control penalty of the torque-model MPC's RTI steps (at 10 an RTI step buys x_1 with virtual
#: control and applies a dynamically inconsistent input).
TORQUE_RTI_WEIGHT = 1e3
#: Virtual-control penalties of a torque-model cold plan, tried in order until a plan is dynamically
#: consistent (:meth:`MPCPolicy.cold_plan`): 1e3 from the guess, then the continuation 10 -> 1e3 -> 1e4.
#: The L1 penalty is exact only above the dynamics' multipliers (at 10 the plan can teleport the boom).
TORQUE_COLD_WEIGHTS: tuple[float, ...] = (1e3, 10.0, 1e3, 1e4)
#: Plan statuses the MPC applies: settled (at the goal or short of it: a receding plan moves towards a
#: goal beyond its horizon) or one unfinished iteration (RTI).
USABLE: tuple[str, ...] = ("converged", "goal_not_reached", "max_iterations")
#: Relative back-off of the joint-speed limits in the torque-model MPC's planner: the coarser RK4 model
#: lets the 12-substep plant overshoot a planned limit speed by up to 8e-4 relative.
TORQUE_MPC_SPEED_MARGIN = 0.01


#: Candidate actuation delays (control periods) of the default estimator's filter bank
#: (policies.estimation.DelayBank): none, the hardware bus's one period, and up to a slow relayed link's
#: 0.3 s (the robustness study's envelope). Measured on reset seeds 0-9: candidates 0-8 would also cover
#: the stress grid's 0.5 and 0.8 s (10/10 each, against 0-1/10 with 0-3), but friction 0.5 then falls
#: from 10/10 to 7/10 (a joint held by stiction reads as a long delay), so the bank stays at the
#: envelope's delays.
ROBUST_DELAYS: tuple[int, ...] = (0, 1, 2, 3)
#: Relative back-off of the joint-speed limits behind the estimator: the MPC plans to (1 - margin) qd_max
#: and each command's speed demand |q̇_hat + u dt| is kept there, so the estimate's error on a perturbed
#: plant (noise, hysteresis, friction compensation) stays within the true limit; (theta1, theta2, d3).
#: Measured on envelope cells (reset seeds 0-9, Mars): at 0.1 sensor noise 0.003 (30 steps beyond a
#: speed limit), hysteresis 0.5 and 1.0 (9, 19) violate and friction 0.5 reaches 8/10; at 0.2 those are
#: clean and 10/10 but hysteresis 1.0 (19 of 20 suite episodes, one step each at 1.014 qd_max). The boom
#: takes 0.3: under the prototype's hysteresis (level 1) the tip moves at g = 0.785-1.052 times the
#: deployer's speed along the stroke (the band's envelope slopes, ``HysteresisBackend.envelopes``), so
#: a tip planned at 0.8 qd_max asks the deployer for 0.8 / 0.785 > 1 in the first eighth of the stroke:
#: the motor saturates unseen, and where g jumps to 1.014 the tip leaves its limit. The deployer stays
#: unsaturated with (1 - margin) <= 0.785 and within the limit across a knot's jump (1.29x) with
#: (1 - margin) <= 0.775: 0.3 clears both with room for the estimate's error (hysteresis 1: 20/20 clean).
ROBUST_SPEED_MARGIN: tuple[float, float, float] = (0.2, 0.2, 0.3)


@dataclass
class _Memory:
    goal: FloatArray
    states: FloatArray
    inputs: FloatArray
    fallback_steps: int = 0
    steps: int = 0
    radius: float | None = None
    arrival: int | None = None
    info: dict[str, Any] = field(default_factory=dict)


class MPCPolicy(BasePolicy):
    """SCP-MPC (see the module docstring).

    Args:
        planner: the SCP planner (its ``N`` is the horizon).
        iterations_per_step: SCP iterations on warm steps (1 = RTI).
        cold_iterations: SCP iterations on a cold step (None: the planner's ``max_iterations``).
        brake_gain: K_b of the braking fallback, 1/s.
        arrival: ``receding`` (the goal stays a full horizon ahead: the paper's cost at every step) or
            ``fixed`` (shrinking horizon: the arrival time set at the cold step stays fixed, stages from
            it on get the terminal weight P, counted down each step to ``min_arrival_steps``). None:
            receding for accel, fixed for torque models, where a receding plan with the paper's weights
            keeps postponing the costly extension against gravity and never arrives (measured: 0.98 m
            short after 20 s on the Mars reach task; fixed arrival: reached at 10 s).
        min_arrival_steps: the floor of the fixed arrival countdown, steps (at most N). 1 (the
            default): once the countdown ends, every stage from the next one on carries the terminal
            weight. A floor of 10 made the plan postpone the last few cm forever, always "arriving in
            10 steps" because holding still costs less input effort (earth seed 4: 4.7 cm short after
            20 s; with 1: 0.3 mm).
        cold_weights: virtual-control penalties of a cold plan, tried in order (see
            :meth:`cold_plan`); None: the planner's own weight only (accel) or
            :data:`TORQUE_COLD_WEIGHTS` (torque models).
    """

    def __init__(
        self,
        planner: SCPPlanner,
        iterations_per_step: int = 1,
        cold_iterations: int | None = None,
        brake_gain: float = 1.0,
        arrival: str | None = None,
        min_arrival_steps: int = 1,
        cold_weights: tuple[float, ...] | None = None,
    ) -> None:
        super().__init__(planner.config.u_max, clip=True)
        if int(iterations_per_step) != iterations_per_step or iterations_per_step < 1:
            raise ValueError(f"iterations_per_step must be an integer >= 1, got {iterations_per_step!r}")
        if cold_iterations is not None and (int(cold_iterations) != cold_iterations or cold_iterations < 1):
            raise ValueError(f"cold_iterations must be an integer >= 1 or None, got {cold_iterations!r}")
        if not (np.isfinite(brake_gain) and brake_gain > 0):
            raise ValueError(f"brake_gain must be finite and > 0 (1/s), got {brake_gain!r}")
        if arrival is None:
            arrival = "fixed" if planner.config.torque else "receding"
        if arrival not in ("receding", "fixed"):
            raise ValueError(f"arrival must be 'receding', 'fixed' or None, got {arrival!r}")
        if int(min_arrival_steps) != min_arrival_steps or min_arrival_steps < 1:
            raise ValueError(f"min_arrival_steps must be an integer >= 1, got {min_arrival_steps!r}")
        self.arrival = arrival
        if cold_weights is None:
            cold_weights = TORQUE_COLD_WEIGHTS if planner.config.torque else ()
        cw = tuple(float(w) for w in cold_weights)
        if not all(np.isfinite(w) and w > 0 for w in cw):
            raise ValueError(f"cold_weights must be finite penalties > 0, got {cold_weights!r}")
        self.cold_weights = cw
        self._weighted: dict[float, SCPPlanner] = {}
        self.min_arrival_steps = min(int(min_arrival_steps), planner.config.N)
        self.planner = planner
        self.iterations_per_step = int(iterations_per_step)
        self.cold_iterations = cold_iterations
        self.brake_gain = float(brake_gain)
        self._mem: dict[int, _Memory] = {}
        self.last_info: dict[str, Any] = {}
        self.last_result: ScpResult | None = None
        #: the state estimator in front of the loop (None: the bare loop on the measured state); set
        #: by :meth:`from_env` or :meth:`with_estimator`
        self.estimator: EstimatingPolicy | None = None

    @classmethod
    def from_env(
        cls,
        env: Any,
        horizon_s: float = DEFAULT_HORIZON_S,
        iterations_per_step: int = 1,
        cold_iterations: int | None = None,
        brake_gain: float = 1.0,
        arrival: str | None = None,
        min_arrival_steps: int = 1,
        cold_weights: tuple[float, ...] | None = None,
        speed_margin: float | tuple[float, float, float] | None = None,
        preset: str = "safe",
        estimator: bool | None = None,
        **overrides: Any,
    ) -> MPCPolicy:
        """MPC with a planner from the env's config; horizon N = round(horizon_s / dt) unless ``N`` given.

        Args:
            env: a ReachBoom env (reads ``env.unwrapped.config`` only).
            horizon_s: horizon in seconds (default the paper's 10 s).
            iterations_per_step, cold_iterations, brake_gain, arrival, min_arrival_steps,
                cold_weights: as in the constructor.
            speed_margin: relative back-off of the planner's joint-speed limits, in [0, 1), one for
                all joints or (3,) per joint (it plans to
                (1 - speed_margin) qd_max; they bind with ``speed_limits``, on unless ``preset="paper"``);
                None: :data:`TORQUE_MPC_SPEED_MARGIN` for torque models, :data:`ROBUST_SPEED_MARGIN`
                for ``accel`` behind the estimator, 0 for the bare ``accel`` loop. Ignored when
                ``params`` is given.
            preset: the planner's settings preset (``safe`` or ``paper``, see
                :data:`policies.scp.config.PRESETS`).
            estimator: plan from the state estimate (the module docstring; the speed-demand clip at
                (1 - speed_margin) qd_max when the preset has speed limits); False: the bare loop on the
                measured state; None: on for ``accel``, off for torque models (True there raises).
            **overrides: :class:`ScpConfig` fields.

        Raises:
            ValueError: a bad argument (named), or ``estimator=True`` on a torque model.
        """
        cfg = env_config(env)
        if not (np.isfinite(horizon_s) and horizon_s > 0):
            raise ValueError(f"horizon_s must be finite and > 0 s, got {horizon_s!r}")
        overrides.setdefault("N", max(1, int(round(horizon_s / cfg.dt))))
        if cfg.dynamics in TORQUE_MODELS:
            overrides.setdefault("Q", TORQUE_MPC_Q)
            overrides.setdefault("feedback_rollout", False)  # multiple shooting (module docstring)
            overrides.setdefault("substeps", max(1, int(np.ceil(cfg.dt / TORQUE_MPC_SUBSTEP_S - 1e-9))))
            if overrides.get("solver", "piqp") == "piqp":
                overrides.setdefault("solver_eps", TORQUE_MPC_QP_EPS)
        if estimator not in (None, True, False):
            raise ValueError(f"estimator must be True, False or None, got {estimator!r}")
        if estimator and cfg.dynamics in TORQUE_MODELS:
            raise ValueError(
                f"estimator=True models the accel plant; env dynamics is {cfg.dynamics!r} (use None or False)"
            )
        estimate = cfg.dynamics == "accel" and estimator is not False
        if speed_margin is None:
            if cfg.dynamics in TORQUE_MODELS:
                speed_margin = TORQUE_MPC_SPEED_MARGIN
            else:
                speed_margin = ROBUST_SPEED_MARGIN if estimate else 0.0
        margin = np.broadcast_to(np.asarray(speed_margin, dtype=float), (3,))
        if not np.all((margin >= 0.0) & (margin < 1.0)):
            raise ValueError(f"speed_margin must be a number or 3 numbers in [0, 1), got {speed_margin!r}")
        if np.any(margin > 0.0):
            qd_max = (1.0 - margin) * np.asarray(cfg.params.qd_max)
            overrides.setdefault("params", cfg.params.replace(qd_max=tuple(qd_max)))
        planner = SCPPlanner(ScpConfig.from_env_config(cfg, preset, **overrides))
        pol = cls(planner, iterations_per_step, cold_iterations, brake_gain, arrival, min_arrival_steps,
                  cold_weights)  # fmt: skip
        if estimate:
            demand = None
            if planner.config.speed_limits:
                demand = np.asarray(planner.config.params.qd_max, dtype=float)
            pol.with_estimator(env, speed_demand_max=demand)
        return pol

    def with_estimator(self, env: Any, **kwargs: Any) -> MPCPolicy:
        """Put the default estimator in front of this loop (in place; returns self): the filter bank of
        :meth:`policies.estimation.EstimatingPolicy.from_env` for ``env`` with the candidate delays
        :data:`ROBUST_DELAYS` and speed-cap identification; ``kwargs`` override its arguments (e.g.
        ``speed_demand_max``, (3,) rad/s, rad/s, m/s). Raises ValueError on a torque-model env."""
        kwargs.setdefault("delays", ROBUST_DELAYS)
        kwargs.setdefault("identify_rate_caps", True)
        self.estimator = EstimatingPolicy.from_env(env, _BareLoop(self), **kwargs)
        return self

    @property
    def infos(self) -> dict[int, dict[str, Any]]:
        """Per-environment info of the latest step (index -> info)."""
        return {i: m.info for i, m in self._mem.items()}

    def _brake(self, x: FloatArray) -> FloatArray:
        c = self.planner.config
        if c.torque:
            m = mass_diagonal(x[:3], c.params, c.dynamics)
            u = gravity_torque(x[:3], c.params) - self.brake_gain * m * x[3:]
        else:
            u = -self.brake_gain * x[3:]
        return np.clip(u, -self.u_max, self.u_max)

    def act(self, x: FloatArray, x_goal: FloatArray, index: int = 0) -> FloatArray:
        """The input (3,) for measured state x (6,) and goal state x_goal (6,) of environment ``index``."""
        mem = self._mem.get(index)
        cold = mem is None or not np.array_equal(mem.goal, x_goal)
        n = self.planner.config.N
        x, projected = self._project(np.asarray(x, dtype=float))
        if cold:
            arrival = n if self.arrival == "fixed" else None
            res = self.cold_plan(x, x_goal, arrival)
        else:
            assert mem is not None
            xs = np.vstack((mem.states[1:], mem.states[-1:]))
            us = np.vstack((mem.inputs[1:], mem.inputs[-1:]))
            arrival = None if mem.arrival is None else max(self.min_arrival_steps, mem.arrival - 1)
            if self.iterations_per_step == 1 and self.planner.config.torque:  # RTI, fixed trust radius
                res = self.planner.rti_step(
                    x, x_goal, (xs, us), virtual_control_weight=TORQUE_RTI_WEIGHT, arrival_step=arrival
                )
            else:
                res = self.planner.plan(
                    x, x_goal, initial=(xs, us), max_iterations=self.iterations_per_step,
                    trust_radius=mem.radius, arrival_step=arrival,
                )  # fmt: skip
        self.last_result = res
        info: dict[str, Any] = {
            "status": res.status,
            "iterations": res.iterations,
            "solve_time": res.solve_time,
            "cold": cold,
            "cost": res.cost,
            "fallback": None,
            "arrival_step": arrival,
            "message": res.message,
            "projected": projected,
        }
        if res.status in USABLE:
            steps = 0 if mem is None or cold else mem.steps + 1
            mem = _Memory(x_goal.copy(), res.states, res.inputs, 0, steps, res.next_trust_radius, arrival)
            u = res.inputs[0]
        elif mem is not None and not cold and mem.fallback_steps + 1 < mem.inputs.shape[0]:
            mem.fallback_steps += 1
            mem.states = np.vstack((mem.states[1:], mem.states[-1:]))
            mem.inputs = np.vstack((mem.inputs[1:], mem.inputs[-1:]))
            mem.steps += 1
            mem.arrival = arrival
            u = mem.inputs[0]
            info["fallback"] = "shifted_plan"
        else:
            u = self._brake(x)
            info["fallback"] = "brake"
            mem = None
        if mem is not None:
            mem.info = info
            self._mem[index] = mem
        else:
            self._mem.pop(index, None)
        self.last_info = info
        return np.asarray(u, dtype=float)

    def _project(self, x: FloatArray) -> tuple[FloatArray, bool]:
        """x (6,) projected into the joint range (:func:`policies.scp.planner.project_state`)."""
        return project_state(x, self.planner.config.params)

    def _consistent(self, res: ScpResult) -> bool:
        """A usable cold plan: settled (at the goal or not) or out of iterations, with (near) zero virtual
        control and finite states."""
        c = self.planner.config
        if res.status not in USABLE or not np.all(np.isfinite(res.states)):
            return False
        return not c.virtual_control or res.virtual_control_norm <= c.virtual_control_tol * c.N

    def _with_weight(self, weight: float) -> SCPPlanner:
        if weight == self.planner.config.virtual_control_weight:
            return self.planner
        if weight not in self._weighted:
            self._weighted[weight] = SCPPlanner(replace(self.planner.config, virtual_control_weight=weight))
        return self._weighted[weight]

    def cold_plan(self, x: FloatArray, x_goal: FloatArray, arrival: int | None) -> ScpResult:
        """A full SCP plan from x (6,) to x_goal (6,), trying the ``cold_weights`` in order.

        The first weight plans from the planner's initial guess; each later one continues from the
        previous attempt's plan (the second restarts from the guess), until a plan is dynamically
        consistent (status in :data:`USABLE`, finite, with virtual control below
        ``virtual_control_tol * N``). If none is, the last attempt is returned with status ``failed``
        and a message saying so (the policy then brakes and re-plans cold on the next step).
        """
        weights = self.cold_weights or (self.planner.problem.vc_weight,)
        res: ScpResult | None = None
        tried: list[str] = []
        for i, w in enumerate(weights):
            keep = res is not None and np.all(np.isfinite(res.states)) and np.all(np.isfinite(res.inputs))
            initial = (res.states, res.inputs) if i >= 2 and res is not None and keep else None
            res = self._with_weight(w).plan(
                x, x_goal, initial=initial, max_iterations=self.cold_iterations, arrival_step=arrival
            )
            tried.append(f"{w:g}: {res.status}, |v|_1 = {res.virtual_control_norm:.2g}")
            if self._consistent(res):
                return replace(res, message=f"{res.message} (virtual-control weight {w:g})")
        assert res is not None
        note = "no dynamically consistent cold plan; " + "; ".join(tried)
        return replace(res, status="failed", message=note)

    def _predict(self, obs: FloatArray) -> FloatArray:
        if self.estimator is None:
            return self._predict_measured(obs)
        u, _ = self.estimator.predict(obs)
        self.last_info = self.estimator.last_info
        return np.asarray(u, dtype=float).reshape(obs.shape[0], 3)

    def _predict_measured(self, obs: FloatArray) -> FloatArray:
        """The bare loop's inputs (B, 3) for observations (B, 15), planning from their q, qd."""
        o = split_observation(obs)
        out = np.zeros((obs.shape[0], 3))
        for i in range(obs.shape[0]):
            x = np.concatenate((o["q"][i], o["qd"][i]))
            xg = np.concatenate((o["q_goal"][i], np.zeros(3)))
            out[i] = self.act(x, xg, i)
        return out

    def _reset_index(self, index: int) -> None:
        self._mem.pop(index, None)
        if self.estimator is not None:
            self.estimator._reset_index(index)

    def _reset_all(self) -> None:
        self._mem.clear()
        self.last_info = {}
        if self.estimator is not None:
            self.estimator.reset()  # also resets the bare loop through _BareLoop


class _BareLoop(BasePolicy):
    """The bare loop of an :class:`MPCPolicy` as the estimator's inner policy (planning from the
    observations it is handed, the estimate)."""

    def __init__(self, mpc: MPCPolicy) -> None:
        super().__init__(mpc.u_max, clip=True)
        self.mpc = mpc

    @property
    def last_info(self) -> dict[str, Any]:
        """The loop's info of the latest step."""
        return self.mpc.last_info

    def _predict(self, obs: FloatArray) -> FloatArray:
        return self.mpc._predict_measured(obs)

    def _reset_index(self, index: int) -> None:
        self.mpc._mem.pop(index, None)

    def _reset_all(self) -> None:
        self.mpc._mem.clear()
