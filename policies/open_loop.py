"""Play an SCP plan: open loop (the paper's §5 and §6 experiments) or tracked with its TV-LQR gains."""

from __future__ import annotations

from dataclasses import replace
from typing import Any

import numpy as np

from policies.base import BasePolicy, FloatArray, env_config
from policies.scp import ScpConfig, SCPPlanner, ScpResult
from policies.scp.planner import project_state
from policies.scp.rollouts import tvlqr_gains
from reachboom_gym.config import split_observation
from reachboom_gym.model import gravity_torque

#: Relative back-off of the joint-speed limits a tracked torque-model plan is planned to (``from_env``):
#: the single-shooting plan rides its speed limits exactly, and tracking it on the plant crossed them
#: (earth seed 9: the boom by 6e-8 relative in 8 steps, float32 observations and the plant's substeps).
TRACKING_SPEED_MARGIN = 0.01


class OpenLoopPolicy(BasePolicy):
    """Plans once per episode from the first observation, then plays the plan's inputs.

    Open loop (``feedback=False``) it applies u_k as planned; tracking (``feedback=True``) it applies
    u_k + K_k (x - x_k), clipped to the actuator limits, with the TV-LQR gains K (N, 3, 6) the plan's
    closed-loop rollout computed (``ScpResult.gains``; computed here about the plan when the planner ran
    none). After the plan's N inputs it holds: zero acceleration (accel) or the gravity torque of the
    plan's final joint positions (torque models), plus K_{N-1} (x - x_N) when tracking. A plan that did
    not converge is still played (it is the best iterate) but ``last_result.status`` says so.

    When open loop is unsafe: whenever the plant is not exactly the planner's model. The gravity-loaded
    boom of the torque models is open-loop unstable (an inverted pendulum when it points up; the RK4
    map amplifies a 1e-10 defect by ~1e14 over 10 s on earth): replayed inputs of a converged plan with
    a 0 cm planned end ended 2-20 cm off in 11 of 20 earth goals, so torque models track by default.
    On the accel model open loop replays the plan exactly on the nominal plant, but any friction, delay
    or mass error accumulates uncorrected (the paper's Fig. 10 on hardware); track or use the MPC there.

    Args:
        planner: the planner used at each episode start.
        plan: an optional precomputed plan, played from the first step (then no planning happens).
        feedback: track the plan with its TV-LQR gains; None: on for torque models, off for ``accel``
            (the paper's open-loop replay).
    """

    def __init__(
        self, planner: SCPPlanner, plan: ScpResult | None = None, feedback: bool | None = None
    ) -> None:
        super().__init__(planner.config.u_max, clip=True)
        self.planner = planner
        self.feedback = planner.config.torque if feedback is None else bool(feedback)
        self._fixed = plan
        self._plans: dict[int, tuple[ScpResult, FloatArray | None]] = {}
        self._steps: dict[int, int] = {}
        self.last_result: ScpResult | None = plan

    @classmethod
    def from_env(
        cls,
        env: Any,
        preset: str = "safe",
        feedback: bool | None = None,
        speed_margin: float | None = None,
        **overrides: Any,
    ) -> OpenLoopPolicy:
        """An SCP policy with a planner read from the env's config, the settings ``preset`` (``safe`` or
        ``paper``, :data:`policies.scp.config.PRESETS`) and ``overrides`` (ScpConfig fields).

        ``feedback`` as in the constructor; ``speed_margin``: relative back-off in [0, 1) of the planned
        joint-speed limits (None: :data:`TRACKING_SPEED_MARGIN` when tracking a torque model, else 0;
        ignored when ``params`` is given)."""
        cfg = env_config(env)
        config = ScpConfig.from_env_config(cfg, preset, **overrides)
        track = config.torque if feedback is None else bool(feedback)
        if speed_margin is None:
            speed_margin = TRACKING_SPEED_MARGIN if track and config.torque else 0.0
        if not 0.0 <= speed_margin < 1.0:
            raise ValueError(f"speed_margin must be in [0, 1), got {speed_margin!r}")
        if speed_margin > 0.0 and "params" not in overrides:
            qd = tuple(float(v) for v in (1.0 - speed_margin) * np.asarray(cfg.params.qd_max))
            config = replace(config, params=cfg.params.replace(qd_max=qd))
        return cls(SCPPlanner(config), feedback=feedback)

    def gains(self, plan: ScpResult) -> FloatArray:
        """The tracking gains (N, 3, 6) of ``plan``: its own, else TV-LQR about it."""
        if plan.gains is not None:
            return plan.gains
        p = self.planner.problem
        a, b = p.linearize(plan.states, plan.inputs)[:2]
        return tvlqr_gains(p, a, b)

    def _hold(self, plan: ScpResult) -> FloatArray:
        c = self.planner.config
        if c.torque:
            return gravity_torque(plan.states[-1, :3], c.params)
        return np.zeros(3)

    def _input(self, plan: ScpResult, gains: FloatArray | None, k: int, x: FloatArray) -> FloatArray:
        n = plan.inputs.shape[0]
        u = plan.inputs[k] if k < n else self._hold(plan)
        if gains is not None:
            u = u + gains[min(k, n - 1)] @ (x - plan.states[min(k, n)])
        return np.asarray(u, dtype=float)

    def _predict(self, obs: FloatArray) -> FloatArray:
        o = split_observation(obs)
        out = np.zeros((obs.shape[0], 3))
        for i in range(obs.shape[0]):
            x = np.concatenate((o["q"][i], o["qd"][i]))
            if i not in self._plans:
                if self._fixed is not None:
                    plan = self._fixed
                else:
                    x0, _ = project_state(x, self.planner.config.params)  # a reading beyond a stop
                    plan = self.planner.plan(x0, np.concatenate((o["q_goal"][i], np.zeros(3))))
                self._plans[i], self._steps[i] = (plan, self.gains(plan) if self.feedback else None), 0
                self.last_result = plan
            (plan, gains), k = self._plans[i], self._steps[i]
            out[i] = self._input(plan, gains, k, x)
            self._steps[i] = k + 1
        return out

    def _reset_index(self, index: int) -> None:
        self._plans.pop(index, None)
        self._steps.pop(index, None)

    def _reset_all(self) -> None:
        self._plans.clear()
        self._steps.clear()
