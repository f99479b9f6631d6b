"""Policies by name, for scripts and the evaluation harness: ``make_policy("mpc", env)``.

Other packages add theirs with :func:`register_policy` (e.g. the learned policies).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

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

#: Relative back-off of the joint-speed limits that ``mpc_robust_speed_limited`` plans to: the plan
#: keeps |qd| <= 0.9 qd_max, so the tracking error of a perturbed plant (a delay, a push, friction,
#: quantization: measured peak ratios 0.900-0.906 on the study's envelope) stays within the true limit.
ROBUST_SPEED_MARGIN = 0.1


def _robust_bank(env: Any, inner: Any) -> EstimatingPolicy:
    """``inner`` behind the delay bank with speed-cap identification (``mpc_robust``'s estimator)."""
    return EstimatingPolicy.from_env(env, inner, delays=ROBUST_DELAYS, identify_rate_caps=True)


_REGISTRY: dict[str, PolicyFactory] = {
    "pd": PDPolicy.from_env,
    "pd_saturated": lambda env, **kw: PDPolicy.from_env(env, saturate=True, **kw),
    "scp": OpenLoopPolicy.from_env,
    "mpc": MPCPolicy.from_env,
    "mpc_speed_limited": lambda env, **kw: MPCPolicy.from_env(env, speed_limits=True, **kw),
    "mpc_offset_free": lambda env, **kw: MPCPolicy.from_env(env, disturbance_gain=0.3, **kw),
    # SCP-MPC planning from a Kalman filter bank's estimate (policies.estimation.DelayBank): actuation
    # delay 0-3 periods identified online (MMAE) and predicted through (Smith predictor), joint speed
    # caps identified online, offset-free (input disturbance estimated and compensated)
    "mpc_robust": lambda env, **kw: _robust_bank(env, MPCPolicy.from_env(env, **kw)),
    # the same bank around the speed-limited MPC, with the speed limits backed off (ROBUST_SPEED_MARGIN)
    "mpc_robust_speed_limited": lambda env, **kw: _robust_bank(
        env, MPCPolicy.from_env(env, speed_limits=True, speed_margin=ROBUST_SPEED_MARGIN, **kw)
    ),
    # the same filter without the disturbance compensation (state estimation only)
    "mpc_kf": lambda env, **kw: EstimatingPolicy.from_env(
        env, MPCPolicy.from_env(env, **kw), compensate=False
    ),
}


#: Revision of a registered policy whose behaviour changed under the same name: the robustness study
#: puts it in its cells' keys (``studies.robustness.StudyConfig.cells``), so a resumed study recomputes
#: the changed policy's cells instead of reusing results of the old one. Bump it with every change
#: of a policy's behaviour. mpc_robust 2: the delay bank and the speed-cap identification.
POLICY_VERSIONS: dict[str, int] = {"mpc_robust": 2}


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
