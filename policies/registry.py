"""Policies by name, for scripts and the evaluation harness: ``make_policy("mpc", env)``.

Other packages add theirs with :func:`register_policy` (e.g. the learned policies).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np

from policies.base import env_config
from policies.estimation import EstimatingPolicy
from policies.mpc import MPCPolicy
from policies.open_loop import OpenLoopPolicy
from policies.pd import PDPolicy

PolicyFactory = Callable[..., Any]

#: Candidate actuation delays (control periods) of ``mpc_robust``'s filter bank (policies.estimation.
#: DelayBank): none, the hardware bus's one period, and up to a slow relayed link's 0.3 s (the study's
#: envelope). Measured on reset seeds 0-9: candidates 0-8 would also cover the stress grid's 0.5 and
#: 0.8 s (10/10 each, against 0-1/10 with 0-3), but friction 0.5 then falls from 10/10 to 7/10 (a
#: joint held by stiction reads as a long delay), so the bank stays at the envelope's delays.
ROBUST_DELAYS = (0, 1, 2, 3)

#: Relative back-off of the joint-speed limits of ``mpc_robust``: its MPC plans to (1 - margin) qd_max
#: and the wrapper keeps each command's speed demand |q̇_hat + u dt| there, so the estimate's error on
#: a perturbed plant (noise, hysteresis, friction compensation) stays within the true limit. Measured
#: on envelope cells (reset seeds 0-9, Mars, ideal plant): at 0.1 sensor noise 0.003 (30 steps beyond
#: a speed limit), hysteresis 0.5 and 1.0 (9, 19) violate and friction 0.5 reaches 8/10; at 0.2 those
#: are clean and 10/10 but hysteresis 1.0 (9 steps); at 0.3 that too is clean.
ROBUST_SPEED_MARGIN = 0.2


def _robust(env: Any, **kw: Any) -> EstimatingPolicy:
    """``mpc_robust``: the safe MPC, speed limits backed off by :data:`ROBUST_SPEED_MARGIN`, behind the
    delay bank with speed-cap identification and the speed-demand clip (:mod:`policies.estimation`)."""
    cfg = env_config(env)
    inner = MPCPolicy.from_env(env, speed_margin=ROBUST_SPEED_MARGIN, **kw)
    demand = (1.0 - ROBUST_SPEED_MARGIN) * np.asarray(cfg.params.qd_max)
    return EstimatingPolicy.from_env(
        env, inner, delays=ROBUST_DELAYS, identify_rate_caps=True, speed_demand_max=demand
    )


_REGISTRY: dict[str, PolicyFactory] = {
    "pd": PDPolicy.from_env,
    "pd_saturated": lambda env, **kw: PDPolicy.from_env(env, saturate=True, **kw),
    # SCP planned once per episode (the safe preset: joint-speed limits on); tracked on torque models
    "scp": OpenLoopPolicy.from_env,
    # SCP-MPC, the safe default (joint-speed limits, ranges and actuator limits are constraints)
    "mpc": MPCPolicy.from_env,
    # the recommended SCP-MPC on an uncertain plant: planning from a Kalman filter bank's estimate
    # (policies.estimation.DelayBank): actuation delay 0-3 periods identified online (MMAE) and
    # predicted through (Smith predictor), joint speed caps identified online, offset-free (input
    # disturbance estimated and compensated), speed limits backed off (ROBUST_SPEED_MARGIN)
    "mpc_robust": _robust,
    # the paper's problem (no joint-speed limits), for comparison: it asks the boom for more than the
    # deployer can (unsafe on the motors)
    "scp_paper": lambda env, **kw: OpenLoopPolicy.from_env(env, preset="paper", **kw),
    "mpc_paper": lambda env, **kw: MPCPolicy.from_env(env, preset="paper", **kw),
}


#: Revision of a registered policy whose behaviour changed under the same name: the robustness study
#: puts it in its cells' keys (``studies.robustness.StudyConfig.cells``), so a resumed study recomputes
#: the changed policy's cells instead of reusing results of the old one. Bump it with every change
#: of a policy's behaviour. mpc_robust 2: the delay bank and the speed-cap identification; 3: around the
#: safe MPC with the speed back-off and the speed-demand clip. mpc, scp 2: the safe preset (speed limits).
POLICY_VERSIONS: dict[str, int] = {"mpc_robust": 3, "mpc": 2, "scp": 2}


def policy_version(name: str) -> int | None:
    """The revision of policy ``name`` (:data:`POLICY_VERSIONS`), None for one never revised."""
    return POLICY_VERSIONS.get(name)


def register_policy(name: str, factory: PolicyFactory, overwrite: bool = False) -> None:
    """Register ``factory(env, **kwargs) -> policy`` under ``name``."""
    if not name or not isinstance(name, str):
        raise ValueError(f"policy name must be a non-empty string, got {name!r}")
    if name in _REGISTRY and not overwrite:
        raise ValueError(f"policy {name!r} is already registered (pass overwrite=True to replace it)")
    _REGISTRY[name] = factory


def policy_names() -> list[str]:
    """Registered policy names, sorted."""
    return sorted(_REGISTRY)


def make_policy(name: str, env: Any, **kwargs: Any) -> Any:
    """The policy ``name`` configured from ``env`` (see each policy's ``from_env``)."""
    try:
        factory = _REGISTRY[name]
    except KeyError:
        raise ValueError(f"unknown policy {name!r}; accepted: {policy_names()}") from None
    return factory(env, **kwargs)
