"""The subproblem written in cvxpy: the readable reference and test oracle of the fast QP path.

It states :class:`~policies.scp.subproblem.Subproblem` term by term (the cost, the scaled model, the
curvature blocks, virtual control, per-row slack weights, the trust region and limits as bounds), so a
planner with ``solver="cvxpy"`` runs the same algorithm as the fast path. Two ways to build it: compiled
once with ``cp.Parameter`` s (checked DPP, ``problem.is_dcp(dpp=True)``), then re-solved with new
values; or rebuilt from constants every iteration, as the paper's code does (``cvxpy_rebuild``).
"""

from __future__ import annotations

import time
from typing import Any

import cvxpy as cp
import numpy as np

from policies.scp.problem import FloatArray, Problem
from policies.scp.subproblem import Subproblem, SubSolution


class CvxpyBackend:
    """The subproblem in cvxpy (Clarabel) for m constraint rows per stage.

    Args:
        problem: the planner's problem. m: rows per stage. rebuild: a new problem every solve.
        blocks: include the curvature blocks (the compiled problem needs to know; a rebuilt one follows
            each :class:`Subproblem`).
    """

    def __init__(
        self, problem: Problem, m: int, rebuild: bool, blocks: bool, solver: str = "CLARABEL"
    ) -> None:
        c = problem.config
        self.problem, self.m, self.rebuild, self.blocks, self.solver = (
            problem,
            int(m),
            rebuild,
            blocks,
            solver,
        )
        self.vc = c.virtual_control
        if rebuild:
            return
        n, m = c.N, self.m
        self.par: dict[str, Any] = {
            "A": [cp.Parameter((6, 6)) for _ in range(n)], "B": [cp.Parameter((6, 3)) for _ in range(n)],
            "c": cp.Parameter((n, 6)), "x0": cp.Parameter(6),
            "xlo": cp.Parameter((n + 1, 6)), "xhi": cp.Parameter((n + 1, 6)),
            "ulo": cp.Parameter((n, 3)), "uhi": cp.Parameter((n, 3)),
            "Gx": [cp.Parameter((m, 6)) for _ in range(n + 1)] if m else [],
            "Gu": [cp.Parameter((m, 3)) for _ in range(n + 1)] if m else [],
            "rhs": cp.Parameter((n + 1, m)) if m else None,
            "wx": cp.Parameter((n + 1, 6), nonneg=True), "wxg": cp.Parameter((n + 1, 6)),
            "wu": cp.Parameter((n, 3), nonneg=True),
            "grad_x": cp.Parameter((n + 1, 6)), "grad_u": cp.Parameter((n, 3)),
            "lam": cp.Parameter(nonneg=True), "sw": cp.Parameter(m, nonneg=True) if m else None,
            "L": [cp.Parameter((9, 9)) for _ in range(n)] if blocks else [], "l": cp.Parameter((n, 9)),
        }  # fmt: skip
        self.prob, self.var, self.dyn = self._build(self.par)
        if not self.prob.is_dcp(dpp=True):  # type: ignore[call-arg]
            raise RuntimeError("the SCP subproblem is not DPP; cvxpy would recompile every solve")

    def _build(self, p: dict[str, Any]) -> tuple[cp.Problem, dict[str, Any], list[Any]]:
        """The problem from values ``p`` (Parameters or arrays, see :meth:`_values`)."""
        n, m = self.problem.config.N, self.m
        x, u = cp.Variable((n + 1, 6)), cp.Variable((n, 3))
        v = cp.Variable((n, 6)) if self.vc else None
        s = cp.Variable((n + 1, m), nonneg=True) if (self.vc and m) else None
        # s J + (1 - s) grad J . z, the scale folded into the weights (a product of Parameters is not DPP)
        cost = cp.sum_squares(cp.multiply(p["wx"], x) - p["wxg"]) + cp.sum_squares(cp.multiply(p["wu"], u))
        cost += cp.sum(cp.multiply(p["grad_x"], x)) + cp.sum(cp.multiply(p["grad_u"], u))
        for k, lk in enumerate(p["L"]):  # 1/2 dz^T H dz = 1/2 |L^T z - L^T zbar|^2
            cost += 0.5 * cp.sum_squares(lk @ cp.hstack((x[k], u[k])) - p["l"][k])
        dyn = []
        for k in range(n):
            rhs = p["A"][k] @ x[k] + p["B"][k] @ u[k] + p["c"][k]
            dyn.append(x[k + 1] == (rhs + v[k] if v is not None else rhs))
        cons = [
            x[0] == p["x0"],
            *dyn,
            x[1:] >= p["xlo"][1:],
            x[1:] <= p["xhi"][1:],
            u >= p["ulo"],
            u <= p["uhi"],
        ]
        if v is not None:
            cost += p["lam"] * cp.sum(cp.abs(v))
        if s is not None:
            cost += cp.sum(s @ p["sw"])
        for k in range(n + 1 if m else 0):
            lhs = p["Gx"][k] @ x[k] + p["Gu"][k] @ u[min(k, n - 1)]
            cons.append(lhs - s[k] <= p["rhs"][k] if s is not None else lhs <= p["rhs"][k])
        return cp.Problem(cp.Minimize(cost), cons), {"x": x, "u": u, "v": v, "s": s}, dyn

    def _values(self, sub: Subproblem) -> dict[str, Any]:
        """The numbers of ``sub`` in the form :meth:`_build` takes."""
        n, nx = self.problem.config.N, 6 * (self.problem.config.N + 1)
        sig, r = sub.model_scale, self.problem.r
        xlo, xhi = sub.lo[:nx].reshape(n + 1, 6).copy(), sub.hi[:nx].reshape(n + 1, 6).copy()
        xlo[0], xhi[0] = sub.x0, sub.x0  # row 0 is unused (x_0 is pinned by an equality)
        wx = np.sqrt(sig * sub.weights)
        blocks = sub.blocks if sub.blocks is not None else np.zeros((n, 9, 9))
        ev, vec = np.linalg.eigh(blocks)
        lt = np.swapaxes(vec * np.sqrt(np.maximum(ev, 0.0))[:, None, :], 1, 2)  # L^T, H = L L^T
        zbar = np.concatenate((sub.xs[:-1], sub.us), axis=1)
        return {
            "A": list(sub.a), "B": list(sub.b), "c": sub.c, "x0": sub.x0, "xlo": xlo, "xhi": xhi,
            "ulo": sub.lo[nx:].reshape(n, 3), "uhi": sub.hi[nx:].reshape(n, 3),
            "Gx": list(sub.gx) if self.m else [], "Gu": list(sub.gu) if self.m else [], "rhs": sub.rhs,
            "wx": wx, "wxg": wx * sub.x_goal, "wu": np.tile(np.sqrt(sig * r), (n, 1)),
            "grad_x": 2 * (1 - sig) * sub.weights * (sub.xs - sub.x_goal),
            "grad_u": 2 * (1 - sig) * r * sub.us,
            "lam": sub.vc_weight if self.vc else 0.0, "sw": sub.slack_weights,
            "L": list(lt) if (self.blocks or sub.blocks is not None) else [],  # rebuilt: as sub says
            "l": np.einsum("kij,kj->ki", lt, zbar),
        }  # fmt: skip

    def solve(self, sub: Subproblem) -> SubSolution:
        """Solve ``sub``; the multipliers are the dynamics rows' duals (sign as the fast path's)."""
        n = self.problem.config.N
        vals = self._values(sub)
        t0 = time.perf_counter()
        if self.rebuild:
            prob, var, dyn = self._build(vals)
        else:
            for key, par in self.par.items():
                pairs = zip(par, vals[key], strict=True) if isinstance(par, list) else [(par, vals[key])]
                for pk, vk in pairs:
                    if pk is not None:
                        pk.value = np.asarray(vk)
            prob, var, dyn = self.prob, self.var, self.dyn
        fail = SubSolution("failed", sub.xs, sub.us, float("nan"), np.zeros((n + 1, 0)), None, 0.0)
        try:
            prob.solve(solver=self.solver)
        except cp.SolverError:
            return fail
        t = time.perf_counter() - t0
        if prob.status in ("infeasible", "infeasible_inaccurate"):
            return SubSolution("infeasible", sub.xs, sub.us, float("nan"), fail.slacks, None, t)
        if prob.status != "optimal" or var["x"].value is None:
            return SubSolution("failed", sub.xs, sub.us, float("nan"), fail.slacks, None, t)
        xs = np.array(var["x"].value)
        xs[0] = sub.x0
        v_abs = float(np.sum(np.abs(var["v"].value))) if var["v"] is not None else 0.0
        slacks = np.array(var["s"].value) if var["s"] is not None else np.zeros((n + 1, self.m))
        duals: FloatArray = -np.array([np.asarray(d.dual_value, dtype=float) for d in dyn])  # as -y of PIQP
        return SubSolution("solved", xs, np.array(var["u"].value), v_abs, slacks, duals, t)
