"""The SCP subproblem as a sparse QP with a fixed sparsity pattern, built once, updated in place.

Decision vector (one horizon of N steps, m constraint rows per stage)::

    z = [x_0 .. x_N (6 (N+1)), u_0 .. u_{N-1} (3 N), v+_0 .. v+_{N-1} (6 N), v-_0 .. (6 N), s (m (N+1))]

The virtual-control blocks v+, v- >= 0 (v = v+ - v-) exist only with virtual control, the slacks
s >= 0 only with virtual control and constraint rows. The problem::

    minimize    1/2 z^T H z + h^T z
    subject to  x_0 = x_init,  x_{k+1} - A_k x_k - B_k u_k - v_k = c_k        (equality rows)
                Gx_k x_k + Gu_k u_k - s_k <= r_k                            (linearized g <= 0)
                z_lo <= z <= z_hi    (trust region, joint ranges, speed and actuator limits)

Every pattern is fixed at construction (A_k, B_k and each constraint row store their structural
non-zeros only; H is diagonal or, with ``blocks``, has a dense 9x9 block per stage (x_k, u_k)); each
SCP iteration writes values into the data arrays and calls the solver's ``update``. Back ends: PIQP
(interior point, box bounds native) and OSQP (ADMM, bounds as identity rows, warm started, a fixed
``adaptive_rho_interval`` so results repeat run to run).
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Any

import numpy as np
import scipy.sparse as sp
from numpy.typing import NDArray

from policies.scp.config import QP_SOLVERS

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]
BoolArray = NDArray[np.bool_]

#: PIQP recomputes its Ruiz scaling every this many updates (~2/3 of an update's cost; the data drift
#: slowly between SCP iterations and MPC steps; tolerances apply to the unscaled residuals).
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
    """One solve: status (``solved``, ``infeasible`` or ``failed``), primal z (n,) (NaN unless solved),
    the solver's own status, its iterations, and the wall time of update + solve (s)."""

    status: str
    z: FloatArray
    solver_status: str
    iterations: int
    solve_time: float


class SparseScpQP:
    """The SCP subproblem for one horizon, built once (see the module docstring).

    Args:
        n_steps: horizon N. n_con: constraint rows m per stage.
        virtual_control: add v_k (6,) on every dynamics row, and slacks on the constraint rows.
        a_mask, b_mask: structural non-zeros (6, 6), (6, 3) of A_k, B_k.
        g_mask: structural non-zeros (m, 9) of each stage's constraint row over (x_k, u_k).
        blocks: dense 9x9 Hessian blocks on each stage (x_k, u_k), k < N (else H is diagonal).
        solver: ``piqp`` or ``osqp``; eps: its absolute and relative tolerance; max_iter: its cap.
    """

    def __init__(
        self, n_steps: int, n_con: int, virtual_control: bool, a_mask: BoolArray, b_mask: BoolArray,
        g_mask: BoolArray, blocks: bool, solver: str = "piqp", eps: float = 1e-9, max_iter: int = 200,
    ) -> None:  # fmt: skip
        if solver not in QP_SOLVERS:
            raise ValueError(f"unknown QP solver {solver!r}; accepted: {list(QP_SOLVERS)}")
        n = self.N = int(n_steps)
        self.m, self.solver = int(n_con), solver
        self.nx, self.nu = 6 * (n + 1), 3 * n
        self.nv = 6 * n if virtual_control else 0
        self.ns = self.m * (n + 1) if virtual_control else 0
        self.ix, self.iu = 0, self.nx
        self.ivp = self.nx + self.nu
        self.is_ = self.ivp + 2 * self.nv
        self.n = self.is_ + self.ns
        self._build_equalities(np.asarray(a_mask, bool), np.asarray(b_mask, bool))
        self._build_inequalities(np.asarray(g_mask, bool).reshape(self.m, 9))
        self._build_hessian(blocks)
        self.h = np.zeros(self.n)
        self.b_eq = np.zeros(6 * (n + 1))
        self.g_hi = np.zeros(self.m * (n + 1))
        self.lo = np.full(self.n, -np.inf)
        self.hi = np.full(self.n, np.inf)
        self.lo[self.ivp :] = 0.0  # v+, v-, s >= 0
        self.eps, self.max_iter = float(eps), int(max_iter)
        self.last_y: FloatArray | None = None  # PIQP's equality duals of the last solved QP
        self._solver: Any = None
        self._updates = 0
        self._matrices_dirty = self._cost_dirty = True

    # ----------------------------------------------------------------- structure
    def _build_equalities(self, a_mask: BoolArray, b_mask: BoolArray) -> None:
        n = self.N
        ks = np.arange(n)
        base = 6 + 6 * ks  # first row of dynamics block k
        ai, aj = np.nonzero(a_mask)
        bi, bj = np.nonzero(b_mask)
        # rows: x_0; + x_{k+1}; - A_k x_k; - B_k u_k
        rows = [np.arange(6), (base[:, None] + np.arange(6)).ravel(), (base[:, None] + ai).ravel()]
        rows.append((base[:, None] + bi).ravel())
        cols = [np.arange(6), (self.ix + 6 * (ks[:, None] + 1) + np.arange(6)).ravel()]
        cols += [(self.ix + 6 * ks[:, None] + aj).ravel(), (self.iu + 3 * ks[:, None] + bj).ravel()]
        vals = [np.ones(6), np.ones(6 * n), np.zeros(n * ai.size), np.zeros(n * bi.size)]
        start = 6 + 6 * n
        self._pos_a = start + np.arange(n * ai.size).reshape(n, ai.size)
        self._pos_b = start + n * ai.size + np.arange(n * bi.size).reshape(n, bi.size)
        self._a_idx, self._b_idx = (ai, aj), (bi, bj)
        if self.nv:  # - v+ + v-
            r6 = (base[:, None] + np.arange(6)).ravel()
            rows += [r6, r6]
            cols += [self.ivp + np.arange(6 * n), self.ivp + self.nv + np.arange(6 * n)]
            vals += [-np.ones(6 * n), np.ones(6 * n)]
        self._eq_rows, self._eq_cols = np.concatenate(rows), np.concatenate(cols)
        self._eq_vals = np.concatenate(vals)
        self.A_eq = _Pattern(self._eq_rows, self._eq_cols, (6 * (n + 1), self.n))
        self.A_eq.set(self._eq_vals)

    def _build_inequalities(self, g_mask: BoolArray) -> None:
        n, m = self.N, self.m
        rn = m * (n + 1)
        ks = np.repeat(np.arange(n + 1), m)  # stage of each row
        r = np.arange(rn)
        ku = np.minimum(ks, n - 1)  # the last stage reuses u_{N-1}
        cols_all = np.concatenate(
            (self.ix + 6 * ks[:, None] + np.arange(6), self.iu + 3 * ku[:, None] + np.arange(3)), axis=1
        )  # (rows, 9)
        self._g_sel = g_mask[np.tile(np.arange(m), n + 1)]
        rows, cols = [np.broadcast_to(r[:, None], (rn, 9))[self._g_sel]], [cols_all[self._g_sel]]
        vals = [np.zeros(int(self._g_sel.sum()))]
        if self.ns:  # - s
            rows, cols, vals = rows + [r], cols + [self.is_ + r], vals + [-np.ones(rn)]
        self._g_rows, self._g_cols = np.concatenate(rows), np.concatenate(cols)
        self._g_vals = np.concatenate(vals)
        self.G = _Pattern(self._g_rows, self._g_cols, (rn, self.n))
        self.G.set(self._g_vals)

    def _build_hessian(self, blocks: bool) -> None:
        self._blk: IntArray | None = None
        if not blocks:
            self.H = sp.diags(np.ones(self.n), format="csc")
            return
        ks = np.arange(self.N)
        self._blk = np.concatenate(
            (self.ix + 6 * ks[:, None] + np.arange(6), self.iu + 3 * ks[:, None] + np.arange(3)), axis=1
        )  # (N, 9) unknowns of stage k
        covered = np.zeros(self.n, bool)
        covered[self._blk.ravel()] = True
        self._rest = np.flatnonzero(~covered)
        rows = np.concatenate((np.repeat(self._blk, 9, axis=1).ravel(), self._rest))
        cols = np.concatenate((np.tile(self._blk, (1, 9)).ravel(), self._rest))
        self._hpat = _Pattern(rows, cols, (self.n, self.n))
        self.H = self._hpat.matrix

    # ----------------------------------------------------------------- values
    def set_dynamics(self, a: FloatArray, b: FloatArray, c: FloatArray, x_init: FloatArray) -> None:
        """Write A (N, 6, 6), B (N, 6, 3), c (N, 6) and x_init (6,) into the equality rows."""
        (ai, aj), (bi, bj) = self._a_idx, self._b_idx
        vals = self._eq_vals
        new_a, new_b = -a[:, ai, aj], -b[:, bi, bj]
        if not (np.array_equal(vals[self._pos_a], new_a) and np.array_equal(vals[self._pos_b], new_b)):
            vals[self._pos_a], vals[self._pos_b] = new_a, new_b
            self.A_eq.set(vals)
            self._matrices_dirty = True
        self.b_eq[:6] = x_init
        self.b_eq[6:] = c.reshape(-1)

    def set_constraints(self, gx: FloatArray, gu: FloatArray, rhs: FloatArray) -> None:
        """Write Gx (N+1, m, 6), Gu (N+1, m, 3) (zero outside ``g_mask``) and rhs (N+1, m)."""
        if self.m == 0:
            return
        full = np.concatenate((gx.reshape(-1, 6), gu.reshape(-1, 3)), axis=1)
        self._g_vals[: int(self._g_sel.sum())] = full[self._g_sel]
        self.G.set(self._g_vals)
        self._matrices_dirty = True
        self.g_hi[:] = rhs.reshape(-1)

    def set_cost(self, diag_h: FloatArray, h: FloatArray, blocks: FloatArray | None = None) -> None:
        """Hessian diag(diag_h) (n,) plus, with ``blocks``, the stage blocks (N, 9, 9); linear term h."""
        if self._blk is None:
            if not np.array_equal(self.H.data, diag_h):
                self.H.data[:] = diag_h
                self._cost_dirty = True
        else:
            blk = np.zeros((self.N, 9, 9)) if blocks is None else np.array(blocks, dtype=float)
            blk[:, np.arange(9), np.arange(9)] += diag_h[self._blk]
            self._hpat.set(np.concatenate((blk.ravel(), diag_h[self._rest])))
            self._cost_dirty = True
        self.h[:] = h

    def set_bounds(self, lo: FloatArray, hi: FloatArray) -> None:
        """Bounds of x and u (the first nx + nu entries of z); v and s stay in [0, inf)."""
        k = self.nx + self.nu
        self.lo[:k], self.hi[:k] = lo, hi

    # ----------------------------------------------------------------- solve
    def solve(self, warm: FloatArray | None = None) -> QPSolution:
        """Solve with the current values; ``warm`` is a primal guess (used by OSQP only)."""
        t0 = time.perf_counter()
        status, z, raw, iters = self._solve_piqp() if self.solver == "piqp" else self._solve_osqp(warm)
        self._matrices_dirty = self._cost_dirty = False
        return QPSolution(status, z, raw, iters, time.perf_counter() - t0)

    def _solve_piqp(self) -> tuple[str, FloatArray, str, int]:
        import piqp

        g_lo = np.full(self.g_hi.size, -np.inf)
        if self._solver is None:
            s = self._solver = piqp.SparseSolver()
            for name in ("eps_abs", "eps_rel", "eps_duality_gap_abs", "eps_duality_gap_rel"):
                setattr(s.settings, name, self.eps)
            s.settings.max_iter, s.settings.verbose = self.max_iter, False
            if self.m:
                s.setup(self.H, self.h, self.A_eq.matrix, self.b_eq, self.G.matrix, g_lo, self.g_hi,
                        self.lo, self.hi)  # fmt: skip
            else:
                s.setup(self.H, self.h, self.A_eq.matrix, self.b_eq, x_l=self.lo, x_u=self.hi)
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
            self._updates += 1
            self._solver.settings.preconditioner_reuse_on_update = self._updates % RESCALE_INTERVAL != 0
            self._solver.update(**kw)
        st = self._solver.solve()
        res = self._solver.result
        name, iters = (st.name if hasattr(st, "name") else str(st)), int(res.info.iter)
        if st == piqp.PIQP_SOLVED:
            self.last_y = np.array(res.y, dtype=float)
            return "solved", np.array(res.x), name, iters
        self.last_y = None
        status = "infeasible" if st == piqp.PIQP_PRIMAL_INFEASIBLE else "failed"
        return status, np.full(self.n, np.nan), name, iters

    def _solve_osqp(self, warm: FloatArray | None) -> tuple[str, FloatArray, str, int]:
        import osqp

        vals = np.concatenate((self._eq_vals, self._g_vals, np.ones(self.n)))
        lo = np.concatenate((self.b_eq, np.full(self.g_hi.size, -np.inf), self.lo))
        hi = np.concatenate((self.b_eq, self.g_hi, self.hi))
        if self._solver is None:
            n_eq, n_g = 6 * (self.N + 1), self.m * (self.N + 1)
            rows = np.concatenate((self._eq_rows, n_eq + self._g_rows, n_eq + n_g + np.arange(self.n)))
            cols = np.concatenate((self._eq_cols, self._g_cols, np.arange(self.n)))
            self._osqp_pattern = _Pattern(rows, cols, (int(rows.max()) + 1, self.n))
            self._osqp_pattern.set(vals)
            s = self._solver = osqp.OSQP()
            s.setup(
                sp.triu(self.H, format="csc"), self.h, self._osqp_pattern.matrix, lo, hi,
                eps_abs=self.eps, eps_rel=self.eps, max_iter=max(self.max_iter, 20000), verbose=False,
                polishing=True, adaptive_rho_interval=25, warm_starting=True,
            )  # fmt: skip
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
        res = self._solver.solve(raise_error=False)
        st, name, iters = res.info.status_val, str(res.info.status), int(res.info.iter)
        if st == osqp.SolverStatus.OSQP_SOLVED:
            return "solved", np.array(res.x), name, iters
        bad = (osqp.SolverStatus.OSQP_PRIMAL_INFEASIBLE, osqp.SolverStatus.OSQP_PRIMAL_INFEASIBLE_INACCURATE)
        return ("infeasible" if st in bad else "failed"), np.full(self.n, np.nan), name, iters
