"""Sequential convex programming (paper §4) for every dynamics model, with the SCvx safeguards.

Problem (the paper's J, x_0 fixed)::

    minimize   (x_N - x_g)^T P (x_N - x_g) + sum_{k<N} (x_k - x_g)^T Q (x_k - x_g) + u_k^T R u_k
    subject to x_{k+1} = f_d(x_k, u_k),  |u_k| <= u_max,  q_min <= q_k <= q_max,
               (optional) |qd_k| <= qd_max,  (optional) g_j(x_k, u_k) <= 0  (:class:`StageConstraint`)

Each iteration linearizes f_d (exact RK4 Jacobians) and the constraints about the iterate and solves a
convex QP in an infinity-norm trust region. ``accel`` (f_d linear) runs the paper's loop: a fixed
radius, every step taken. Torque models run SCvx (Mao, Szmuk & Acikmese 2016) in single shooting:
every iterate is a TV-LQR closed-loop rollout of the subproblem's solution, the merit is J plus L1
penalties of virtual control and limit violations, and the ratio of its actual to its predicted
decrease accepts steps and sizes the radius. docs/scp_design.md explains each choice with its figures.

Modules, in reading order:

- :mod:`~policies.scp.config`: :class:`ScpConfig` (the settings), the constants, :class:`ScpResult`.
- :mod:`~policies.scp.problem`: f_d, J, the limits and the SCvx merit.
- :mod:`~policies.scp.subproblem`: the convex subproblem, its assembly, the fast backend;
  :mod:`~policies.scp.qp` the sparse QP under it; :mod:`~policies.scp.cvxpy_ref` the same in cvxpy.
- :mod:`~policies.scp.rollouts`: closed-loop rollouts and initial guesses.
- :mod:`~policies.scp.planner`: :class:`SCPPlanner` (``plan`` as named SCvx steps, ``rti_step``).
"""

from policies.scp.config import (
    PAPER_P,
    PAPER_Q,
    PAPER_R,
    SCP_SOLVERS,
    STATUSES,
    ScpConfig,
    ScpResult,
    StageConstraint,
    model_defaults,
)
from policies.scp.planner import PlanState, SCPPlanner

__all__ = [
    "PAPER_P",
    "PAPER_Q",
    "PAPER_R",
    "SCP_SOLVERS",
    "STATUSES",
    "PlanState",
    "SCPPlanner",
    "ScpConfig",
    "ScpResult",
    "StageConstraint",
    "model_defaults",
]
