"""The SCP subproblem as a sparse QP with a fixed sparsity pattern, built once, updated in place.

Decision vector (one horizon of N steps, m extra constraint rows per stage)::

    z = [x_0 .. x_N (6 (N+1)), u_0 .. u_{N-1} (3 N), v+_0 .. v+_{N-1} (6 N), v-_0 .. (6 N), s (m (N+1))]

The virtual-control blocks v+ >= 0, v- >= 0 (v = v+ - v-, L1 penalty lambda 1^T (v+ + v-)) exist only
when virtual control is on; the slacks s >= 0 of the extra stage constraints (same penalty) only when
there are such constraints and virtual control is on. The problem is::

    minimize    1/2 z^T H z + h^T z
    subject to  x_0 = x_init,  x_{k+1} - A_k x_k - B_k u_k - v_k = c_k        (equality rows)
                Gx_k x_k + Gu_k u_k - s_k <= r_k                            (linearized g <= 0)
                z_lo <= z <= z_hi    (trust region, joint ranges, speed and actuator limits)

The pattern of every matrix is fixed at construction (dense 6x6 / 6x3 blocks for the torque models, the
double integrator's structural non-zeros for ``accel``); each SCP iteration writes new values into the
matrices' data arrays and new bounds, then calls the solver's ``update``. Two back ends: PIQP (interior
point, box bounds native) and OSQP (ADMM, bounds as identity rows, warm started, fixed
``adaptive_rho_interval`` so results repeat run to run).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
import scipy.sparse as sp
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]

#: Solver back ends of the fast path.
QP_SOLVERS: tuple[str, ...] = ("piqp", "osqp")
#: PIQP recomputes its data scaling on every this many updates (reuses it in between).
RESCALE_INTERVAL = 10


class _Pattern:
    """A CSC matrix built from triplets whose values can be rewritten in triplet order, in place."""

    def __init__(self, rows: IntArray, cols: IntArray, shape: tuple[int, int]) -> None:
        order = np.arange(1, rows.size + 1, dtype=float)
        mat = sp.coo_matrix((order, (rows, cols)), shape=shape).tocsc()
        if mat.nnz != rows.size:
            raise RuntimeError("duplicate entries in a QP sparsity pattern")
        mat.sort_indices()
        self.perm = mat.data.astype(np.int64) - 1  # csc data position -> triplet index
        self.matrix = mat
        self.matrix.data = np.zeros(rows.size)

    def set(self, values: FloatArray) -> None:
        """Write ``values`` (triplet order) into the CSC data array."""
        self.matrix.data[:] = values[self.perm]


@dataclass(frozen=True)
class QPSolution:
    """Raw solution of one subproblem.

    Attributes:
        status: ``solved``, ``infeasible`` (primal infeasible) or ``failed`` (anything else).
        z: primal solution (n,) (NaN if not solved).
        solver_status: the solver's own status string.
        iterations: solver iterations.
        solve_time: wall time of update + solve, s.
    """

    status: str
    z: FloatArray
    solver_status: str
    iterations: int
    solve_time: float


class SparseScpQP:
    """The SCP subproblem for one horizon, built once (see the module docstring).

    Args:
        n_steps: horizon N (number of inputs).
        n_con: rows m of extra stage constraints per stage (0 for none).
        virtual_control: add the L1-penalized virtual control v_k (6,) on every dynamics row.
        soft_constraints: add L1-penalized slacks on the extra stage constraints.
        a_mask, b_mask: boolean (6, 6) and (6, 3) structural non-zeros of A_k and B_k.
        solver: ``piqp`` or ``osqp``.
        eps: absolute and relative solver tolerance.
        max_iter: solver iteration cap.
    """

    def __init__(
        self,
        n_steps: int,
        n_con: int,
        virtual_control: bool,
        soft_constraints: bool,
        a_mask: NDArray[np.bool_],
        b_mask: NDArray[np.bool_],
        solver: str = "piqp",
        eps: float = 1e-8,
        max_iter: int = 200,
    ) -> None:
        if solver not in QP_SOLVERS:
            raise ValueError(f"unknown QP solver {solver!r}; accepted: {list(QP_SOLVERS)}")
        n = int(n_steps)
        self.N, self.m, self.solver = n, int(n_con), solver
        self.virtual_control = bool(virtual_control)
        self.soft = bool(soft_constraints and n_con > 0)
        self.nx, self.nu = 6 * (n + 1), 3 * n
        self.nv = 6 * n if self.virtual_control else 0
        self.ns = self.m * (n + 1) if self.soft else 0
        self.ix, self.iu = 0, self.nx
        self.ivp = self.nx + self.nu
        self.ivm = self.ivp + self.nv
        self.is_ = self.ivm + self.nv
        self.n = self.is_ + self.ns
        self.a_mask, self.b_mask = np.asarray(a_mask, bool), np.asarray(b_mask, bool)
        self._build_equalities()
        self._build_inequalities()
        self.H = sp.diags(np.ones(self.n), format="csc")  # values set by set_cost
        self.h = np.zeros(self.n)
        self.b_eq = np.zeros(6 * (n + 1))
        self.g_hi = np.zeros(self.m * (n + 1))
        self.lo = np.full(self.n, -np.inf)
        self.hi = np.full(self.n, np.inf)
        if self.nv:
            self.lo[self.ivp : self.is_] = 0.0
        if self.ns:
            self.lo[self.is_ :] = 0.0
        self.eps, self.max_iter = float(eps), int(max_iter)
        self._solver: Any = None
        self._updates = 0
        self._matrices_dirty = True
        self._cost_dirty = True

    # ----------------------------------------------------------------- structure
    def _build_equalities(self) -> None:
        n = self.N
        rows: list[IntArray] = []
        cols: list[IntArray] = []
        vals: list[FloatArray] = []
        # x_0 = x_init
        rows.append(np.arange(6))
        cols.append(np.arange(6))
        vals.append(np.ones(6))
        ks = np.arange(n)
        base = 6 + 6 * ks  # first row of dynamics block k
        # + x_{k+1}
        rows.append((base[:, None] + np.arange(6)).ravel())
        cols.append((self.ix + 6 * (ks[:, None] + 1) + np.arange(6)).ravel())
        vals.append(np.ones(6 * n))
        start = sum(r.size for r in rows)
        ai, aj = np.nonzero(self.a_mask)
        rows.append((base[:, None] + ai).ravel())
        cols.append((self.ix + 6 * ks[:, None] + aj).ravel())
        vals.append(np.zeros(n * ai.size))
        self._pos_a = start + np.arange(n * ai.size).reshape(n, ai.size)
        self._a_idx = (ai, aj)
        start += n * ai.size
        bi, bj = np.nonzero(self.b_mask)
        rows.append((base[:, None] + bi).ravel())
        cols.append((self.iu + 3 * ks[:, None] + bj).ravel())
        vals.append(np.zeros(n * bi.size))
        self._pos_b = start + np.arange(n * bi.size).reshape(n, bi.size)
        self._b_idx = (bi, bj)
        if self.nv:
            r6 = (base[:, None] + np.arange(6)).ravel()
            rows += [r6, r6]
            cols += [self.ivp + np.arange(6 * n), self.ivm + np.arange(6 * n)]
            vals += [-np.ones(6 * n), np.ones(6 * n)]
        self._eq_rows, self._eq_cols = np.concatenate(rows), np.concatenate(cols)
        self._eq_vals = np.concatenate(vals)
        self.A_eq = _Pattern(self._eq_rows, self._eq_cols, (6 * (n + 1), self.n))
        self.A_eq.set(self._eq_vals)

    def _build_inequalities(self) -> None:
        n, m = self.N, self.m
        ks = np.repeat(np.arange(n + 1), m)  # stage of each row
        r = np.arange(m * (n + 1))
        ku = np.minimum(ks, n - 1)  # the last stage reuses u_{N-1}
        rows = [np.repeat(r, 6), np.repeat(r, 3)]
        cols = [
            (self.ix + 6 * ks[:, None] + np.arange(6)).ravel(),
            (self.iu + 3 * ku[:, None] + np.arange(3)).ravel(),
        ]
        vals = [np.zeros(6 * r.size), np.zeros(3 * r.size)]
        if self.ns:
            rows.append(r)
            cols.append(self.is_ + r)
            vals.append(-np.ones(r.size))
        self._g_rows = np.concatenate(rows)
        self._g_cols = np.concatenate(cols)
        self._g_vals = np.concatenate(vals)
        self.G = _Pattern(self._g_rows, self._g_cols, (m * (n + 1), self.n))
        self.G.set(self._g_vals)

    # ----------------------------------------------------------------- values
    def set_dynamics(self, a: FloatArray, b: FloatArray, c: FloatArray, x_init: FloatArray) -> None:
        """Write A (N, 6, 6), B (N, 6, 3), c (N, 6) and x_init (6,) into the equality rows."""
        ai, aj = self._a_idx
        bi, bj = self._b_idx
        vals = self._eq_vals
        new_a = -a[:, ai, aj]
        new_b = -b[:, bi, bj]
        if not (np.array_equal(vals[self._pos_a], new_a) and np.array_equal(vals[self._pos_b], new_b)):
            vals[self._pos_a] = new_a
            vals[self._pos_b] = new_b
            self.A_eq.set(vals)
            self._matrices_dirty = True
        self.b_eq[:6] = x_init
        self.b_eq[6:] = c.reshape(-1)

    def set_constraints(self, gx: FloatArray, gu: FloatArray, rhs: FloatArray) -> None:
        """Write the linearized stage constraints Gx (N+1, m, 6), Gu (N+1, m, 3), rhs (N+1, m)."""
        if self.m == 0:
            return
        k = 9 * self.m * (self.N + 1)
        vals = self._g_vals
        vals[: 6 * self.m * (self.N + 1)] = gx.reshape(-1)
        vals[6 * self.m * (self.N + 1) : k] = gu.reshape(-1)
        self.G.set(vals)
        self._matrices_dirty = True
        self.g_hi[:] = rhs.reshape(-1)

    def set_cost(self, diag_h: FloatArray, h: FloatArray) -> None:
        """Set the Hessian diagonal (n,) and the linear term (n,)."""
        if not np.array_equal(self.H.data, diag_h):
            self.H.data[:] = diag_h
            self._cost_dirty = True
        self.h[:] = h

    def set_bounds(self, lo: FloatArray, hi: FloatArray) -> None:
        """Set bounds of x and u (the first nx + nu entries of z); the rest stay [0, inf)."""
        k = self.nx + self.nu
        self.lo[:k] = lo
        self.hi[:k] = hi

    # ----------------------------------------------------------------- solve
    def solve(self, warm: FloatArray | None = None) -> QPSolution:
        """Solve with the current values; ``warm`` is a primal guess (used by OSQP only)."""
        import time

        t0 = time.perf_counter()
        if self.solver == "piqp":
            out = self._solve_piqp()
        else:
            out = self._solve_osqp(warm)
        status, z, raw, iters = out
        return QPSolution(status, z, raw, iters, time.perf_counter() - t0)

    def _solve_piqp(self) -> tuple[str, FloatArray, str, int]:
        import piqp

        g_lo = np.full(self.g_hi.size, -np.inf)
        if self._solver is None:
            s = piqp.SparseSolver()
            s.settings.eps_abs = self.eps
            s.settings.eps_rel = self.eps
            s.settings.eps_duality_gap_abs = self.eps
            s.settings.eps_duality_gap_rel = self.eps
            s.settings.max_iter = self.max_iter
            s.settings.verbose = False
            if self.m:
                s.setup(
                    self.H, self.h, self.A_eq.matrix, self.b_eq, self.G.matrix, g_lo, self.g_hi,
                    self.lo, self.hi,
                )  # fmt: skip
            else:
                s.setup(self.H, self.h, self.A_eq.matrix, self.b_eq, x_l=self.lo, x_u=self.hi)
            self._solver = s
            self._updates = 0
        else:
            kw: dict[str, Any] = {"c": self.h, "b": self.b_eq, "x_l": self.lo, "x_u": self.hi}
            if self._cost_dirty:
                kw["P"] = self.H
            if self._matrices_dirty:
                kw["A"] = self.A_eq.matrix
                if self.m:
                    kw["G"] = self.G.matrix
            if self.m:
                kw["h_l"], kw["h_u"] = g_lo, self.g_hi
            # Ruiz scaling of the data costs ~2/3 of an update; the matrices drift slowly between SCP
            # iterations and MPC steps, so the scaling is recomputed every RESCALE_INTERVAL updates only
            # (it changes the conditioning, not the problem: tolerances apply to the unscaled residuals)
            self._updates += 1
            self._solver.settings.preconditioner_reuse_on_update = self._updates % RESCALE_INTERVAL != 0
            self._solver.update(**kw)
        self._matrices_dirty = self._cost_dirty = False
        st = self._solver.solve()
        name = st.name if hasattr(st, "name") else str(st)
        res = self._solver.result
        iters = int(res.info.iter)
        if st == piqp.PIQP_SOLVED:
            return "solved", np.array(res.x), name, iters
        status = "infeasible" if st == piqp.PIQP_PRIMAL_INFEASIBLE else "failed"
        return status, np.full(self.n, np.nan), name, iters

    def _osqp_matrix(self) -> tuple[IntArray, IntArray]:
        n_eq, n_g = 6 * (self.N + 1), self.m * (self.N + 1)
        rows = np.concatenate((self._eq_rows, n_eq + self._g_rows, n_eq + n_g + np.arange(self.n)))
        cols = np.concatenate((self._eq_cols, self._g_cols, np.arange(self.n)))
        return rows, cols

    def _solve_osqp(self, warm: FloatArray | None) -> tuple[str, FloatArray, str, int]:
        import osqp

        vals = np.concatenate((self._eq_vals, self._g_vals, np.ones(self.n)))
        lo = np.concatenate((self.b_eq, np.full(self.g_hi.size, -np.inf), self.lo))
        hi = np.concatenate((self.b_eq, self.g_hi, self.hi))
        if self._solver is None:
            rows, cols = self._osqp_matrix()
            self._osqp_pattern = _Pattern(rows, cols, (rows.max() + 1, self.n))
            self._osqp_pattern.set(vals)
            s = osqp.OSQP()
            s.setup(
                sp.triu(self.H, format="csc"), self.h, self._osqp_pattern.matrix, lo, hi,
                eps_abs=self.eps, eps_rel=self.eps, max_iter=max(self.max_iter, 20000), verbose=False,
                polishing=True, adaptive_rho_interval=25, warm_starting=True,
            )  # fmt: skip
            self._solver = s
        else:
            kw: dict[str, Any] = {"q": self.h, "l": lo, "u": hi}
            if self._matrices_dirty:
                self._osqp_pattern.set(vals)
                kw["Ax"] = self._osqp_pattern.matrix.data
            if self._cost_dirty:
                kw["Px"] = sp.triu(self.H, format="csc").data
            self._solver.update(**kw)
            if warm is not None:
                self._solver.warm_start(x=warm)
        self._matrices_dirty = self._cost_dirty = False
        res = self._solver.solve(raise_error=False)
        st = res.info.status_val
        name = str(res.info.status)
        iters = int(res.info.iter)
        if st == osqp.SolverStatus.OSQP_SOLVED:
            return "solved", np.array(res.x), name, iters
        infeasible = st in (
            osqp.SolverStatus.OSQP_PRIMAL_INFEASIBLE,
            osqp.SolverStatus.OSQP_PRIMAL_INFEASIBLE_INACCURATE,
        )
        return ("infeasible" if infeasible else "failed"), np.full(self.n, np.nan), name, iters
