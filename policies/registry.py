"""Policies by name, for scripts and the evaluation harness: ``make_policy("mpc", env)``.

Other packages add theirs with :func:`register_policy` (e.g. the learned policies).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from policies.mpc import MPCPolicy
from policies.open_loop import OpenLoopPolicy
from policies.pd import PDPolicy

PolicyFactory = Callable[..., Any]

_REGISTRY: dict[str, PolicyFactory] = {
    "pd": PDPolicy.from_env,
    "pd_saturated": lambda env, **kw: PDPolicy.from_env(env, saturate=True, **kw),
    # SCP planned once per episode (the safe preset: joint-speed limits on); tracked on torque models
    "scp": OpenLoopPolicy.from_env,
    # SCP-MPC, the safe and robust default (joint-speed limits, ranges and actuator limits are
    # constraints; on the accel model it plans from the Kalman filter bank's estimate of
    # policies.estimation: actuation delay 0-3 periods identified online (MMAE) and predicted through
    # (Smith predictor), joint speed caps identified online, offset-free (input disturbance estimated
    # and compensated), speed limits backed off (policies.mpc.ROBUST_SPEED_MARGIN))
    "mpc": MPCPolicy.from_env,
    # the same SCP-MPC on the measured state (no estimator, no back-off): what the estimator buys
    "mpc_bare": lambda env, **kw: MPCPolicy.from_env(env, estimator=False, **kw),
    # the paper's problem (no joint-speed limits) and loop (on the measured state), for comparison: it
    # asks the boom for more than the deployer can (unsafe on the motors)
    "scp_paper": lambda env, **kw: OpenLoopPolicy.from_env(env, preset="paper", **kw),
    "mpc_paper": lambda env, **kw: MPCPolicy.from_env(env, preset="paper", estimator=False, **kw),
}


#: Revision of a registered policy whose behaviour changed under the same name: the robustness study
#: puts it in its cells' keys (``studies.robustness.StudyConfig.cells``), so a resumed study recomputes
#: the changed policy's cells instead of reusing results of the old one. Bump it with every change
#: of a policy's behaviour. mpc, scp 2: the safe preset (speed limits); mpc 3: the estimator of the former
#: ``mpc_robust`` on by default (``mpc_bare`` is the loop without it).
POLICY_VERSIONS: dict[str, int] = {"mpc": 3, "scp": 2}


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
