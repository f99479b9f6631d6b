"""The SCP subproblem written in cvxpy: the readable reference and test oracle of the fast QP path.

Two ways to build it:

* compiled once with ``cp.Parameter`` s (A_k, B_k, c_k, x_0, goal, bounds, linearized constraints; the
  problem is checked to be DPP, ``problem.is_dcp(dpp=True)``), then re-solved with new values;
* rebuilt from constants every iteration, as the paper's code does (the benchmark's baseline).

Same problem as :mod:`policies.qp` (same variables, bounds, virtual control and slacks).
"""

from __future__ import annotations

import time
from typing import Any

import cvxpy as cp
import numpy as np
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]

_SOLVED = ("optimal",)
_INFEASIBLE = ("infeasible", "infeasible_inaccurate")


class CvxpySubproblem:
    """The convex SCP subproblem in cvxpy.

    Args:
        config: a resolved ``ScpConfig``.
        m: rows of extra stage constraints per stage.
        rebuild: build a new problem from constants at every solve (paper-style) instead of Parameters.
        solver: cvxpy solver name (Clarabel by default).
        slack_weights: L1 weight of each constraint row's slack (m,); None: the virtual-control weight.
        clean_rows: the first ``clean_rows`` rows' slacks count in the returned |s|_1 (None: all); the
            rest are the backed-off state-limit rows, whose slack a clean plan may use.
    """

    def __init__(
        self, config: Any, m: int, rebuild: bool = False, solver: str = "CLARABEL",
        slack_weights: FloatArray | None = None, clean_rows: int | None = None,
    ) -> None:  # fmt: skip
        self.config, self.m, self.rebuild, self.solver = config, int(m), bool(rebuild), solver
        lam = float(config.virtual_control_weight or 10.0)
        self.slack_weights = (
            np.full(self.m, lam) if slack_weights is None else np.asarray(slack_weights, float)
        )
        self.clean_rows = self.m if clean_rows is None else int(clean_rows)
        self.last_penalty = float("nan")  # lambda |v|_1 + w^T s of the last solve
        n = config.N
        self.vc = bool(config.virtual_control)
        if not rebuild:
            self.A = [cp.Parameter((6, 6)) for _ in range(n)]
            self.B = [cp.Parameter((6, 3)) for _ in range(n)]
            self.C = cp.Parameter((n, 6))
            self.x0 = cp.Parameter(6)
            self.xg = cp.Parameter(6)
            self.xlo, self.xhi = cp.Parameter((n + 1, 6)), cp.Parameter((n + 1, 6))
            self.ulo, self.uhi = cp.Parameter((n, 3)), cp.Parameter((n, 3))
            self.Gx = [cp.Parameter((self.m, 6)) for _ in range(n + 1)] if self.m else []
            self.Gu = [cp.Parameter((self.m, 3)) for _ in range(n + 1)] if self.m else []
            self.rhs = cp.Parameter((n + 1, self.m)) if self.m else None
            self.W = cp.Parameter((n + 1, 6), nonneg=True)  # square roots of the state weights
            self.WG = cp.Parameter((n + 1, 6))  # W * x_goal (a product of Parameters is not DPP)
            self.problem, self.X, self.U, self.V, self.S = self._build(
                self.A, self.B, self.C, self.x0, self.xg, self.xlo, self.xhi, self.ulo, self.uhi,
                self.Gx, self.Gu, self.rhs, (self.W, self.WG),
            )  # fmt: skip
            if not self.problem.is_dcp(dpp=True):  # type: ignore[call-arg]
                raise RuntimeError("the SCP subproblem is not DPP; cvxpy would recompile every solve")

    def _build(
        self, a: Any, b: Any, c: Any, x0: Any, xg: Any, xlo: Any, xhi: Any, ulo: Any, uhi: Any,
        gx: Any, gu: Any, rhs: Any, w: Any,
    ) -> tuple[cp.Problem, cp.Variable, cp.Variable, cp.Variable | None, cp.Variable | None]:  # fmt: skip
        cfg = self.config
        n, m = cfg.N, self.m
        X, U = cp.Variable((n + 1, 6)), cp.Variable((n, 3))
        V = cp.Variable((n, 6)) if self.vc else None
        S = cp.Variable((n + 1, m), nonneg=True) if (self.vc and m) else None
        sr = np.sqrt(np.asarray(cfg.R))
        w_sqrt, w_goal = w  # sqrt of the state weights (N+1, 6) and their product with x_goal
        cost = cp.sum_squares(cp.multiply(w_sqrt, X) - w_goal) + cp.sum_squares(cp.multiply(U, sr[None, :]))
        lam = float(cfg.virtual_control_weight or 10.0)
        cons = [X[0] == x0]
        for k in range(n):
            rhs_k = a[k] @ X[k] + b[k] @ U[k] + c[k]
            cons.append(X[k + 1] == (rhs_k + V[k] if V is not None else rhs_k))
        if V is not None:
            cost += lam * cp.sum(cp.abs(V))
        cons += [X[1:] >= xlo[1:], X[1:] <= xhi[1:], U >= ulo, U <= uhi]
        if m:
            for k in range(n + 1):
                ku = min(k, n - 1)
                lhs = gx[k] @ X[k] + gu[k] @ U[ku]
                cons.append(lhs - S[k] <= rhs[k] if S is not None else lhs <= rhs[k])
            if S is not None:
                cost += cp.sum(S @ self.slack_weights)
        return cp.Problem(cp.Minimize(cost), cons), X, U, V, S

    def solve(
        self, a: FloatArray, b: FloatArray, c: FloatArray, x0: FloatArray, xg: FloatArray,
        gx: FloatArray, gu: FloatArray, rhs: FloatArray, lo: FloatArray, hi: FloatArray,
        weights: FloatArray,
    ) -> tuple[str, FloatArray, FloatArray, float, float]:  # fmt: skip
        """Solve one subproblem; returns status, states (N+1, 6), inputs (N, 3), |v|_1 + |s|_1, time s.

        ``weights`` (N+1, 6) are the state-weight diagonals per stage (Q ..., P)."""
        n = self.config.N
        nx = 6 * (n + 1)
        xlo, xhi = lo[:nx].reshape(n + 1, 6), hi[:nx].reshape(n + 1, 6)
        ulo, uhi = lo[nx:].reshape(n, 3), hi[nx:].reshape(n, 3)
        t0 = time.perf_counter()
        if self.rebuild:
            gxl = list(gx) if self.m else []
            gul = list(gu) if self.m else []
            prob, X, U, V, S = self._build(
                list(a),
                list(b),
                c,
                x0,
                xg,
                xlo,
                xhi,
                ulo,
                uhi,
                gxl,
                gul,
                rhs if self.m else None,
                (np.sqrt(weights), np.sqrt(weights) * xg[None, :]),
            )
        else:
            for k in range(n):
                self.A[k].value = np.asarray(a[k])
                self.B[k].value = np.asarray(b[k])
            self.C.value, self.x0.value, self.xg.value = np.asarray(c), x0, xg
            self.W.value = np.sqrt(weights)
            self.WG.value = np.sqrt(weights) * xg[None, :]
            xlo_c, xhi_c = xlo.copy(), xhi.copy()
            xlo_c[0], xhi_c[0] = x0, x0  # row 0 is unused (x_0 is pinned by an equality)
            self.xlo.value, self.xhi.value = xlo_c, xhi_c
            self.ulo.value, self.uhi.value = ulo, uhi
            for k in range(n + 1 if self.m else 0):
                self.Gx[k].value, self.Gu[k].value = gx[k], gu[k]
            if self.m:
                self.rhs.value = rhs  # type: ignore[union-attr]
            prob, X, U, V, S = self.problem, self.X, self.U, self.V, self.S
        try:
            prob.solve(solver=self.solver)
        except cp.SolverError:
            return "failed", np.empty(0), np.empty(0), float("nan"), time.perf_counter() - t0
        t = time.perf_counter() - t0
        if prob.status in _INFEASIBLE:
            return "infeasible", np.empty(0), np.empty(0), float("nan"), t
        if prob.status not in _SOLVED or X.value is None:
            return "failed", np.empty(0), np.empty(0), float("nan"), t
        vn = float(np.sum(np.abs(np.asarray(V.value)))) if V is not None else 0.0
        self.last_penalty = float(self.config.virtual_control_weight or 10.0) * vn
        if S is not None:
            sv = np.asarray(S.value)
            self.last_penalty += float(np.sum(sv @ self.slack_weights))
            vn += float(np.sum(sv[:, : self.clean_rows]))
        return "solved", np.array(X.value), np.array(U.value), vn, t
