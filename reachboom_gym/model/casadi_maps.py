"""The torque models' RK4 map as CasADi functions: the planner's trajectory loops in one call each.

A closed-loop rollout of the planner steps one state 100 times through ``substeps`` RK4 steps; in
Python floats (:mod:`reachboom_gym.model.scalar`) one control period of the env's 12 substeps costs
~110 us, so a rollout costs ~12 ms. Here the same arithmetic is built once as a CasADi ``SX`` graph
(:func:`rk4_expr`, operation for operation the loop of :func:`~reachboom_gym.model.scalar.rk4_scalar`)
and a whole rollout runs in CasADi's virtual machine in one call (``mapaccum``; no C compiler is
involved). The results equal the float path bit for bit on IEEE-754 machines (``tests/model/
test_casadi_maps.py`` holds them to 1e-12 relative), so a plan rolled out here replays exactly on the
env's plant, which steps with the float path.

Functions return ``None`` where the float path must decide (a non-finite input, a step that leaves
the finite numbers): the callers then run the float path, whose behaviour (NaN propagation, the
``ValueError`` of a mass matrix that is not positive) is unchanged.
"""

from __future__ import annotations

from functools import lru_cache
from typing import Any

import casadi as ca
import numpy as np
from numpy.typing import NDArray

from reachboom_gym.model.params import BoomParams
from reachboom_gym.model.scalar import TorqueConstants, qdd_terms, torque_constants

FloatArray = NDArray[np.float64]

#: Closed-loop rollouts whose substep states :meth:`Rk4Maps.lookup` keeps (the planner's iterate and
#: its candidates).
MEMO_SIZE = 4


def _qdd(x: list[Any], u: list[Any], k: TorqueConstants, masses: list[Any]) -> tuple[Any, Any, Any]:
    m1, m2, m3, r1, r2, r3 = qdd_terms(
        x[0], x[1], x[2], x[3], x[4], x[5], u[0], u[1], u[2], k, ca.sin, ca.cos
    )
    masses += [m1, m2, m3]
    return r1 / m1, r2 / m2, r3 / m3


def rk4_expr(x: Any, u: Any, h: float, substeps: int, k: TorqueConstants, masses: list[Any]) -> list[Any]:
    """``substeps`` RK4 steps of length ``h`` s of the state x (6 SX) under a held input u (3 SX).

    Written in the order of :func:`reachboom_gym.model.scalar.rk4_scalar`, so that CasADi evaluates
    the same floating-point operations. Returns the 6 SX entries of the state after ``substeps * h`` s;
    appends the mass-matrix diagonal of every stage to ``masses`` (the float path stops where one is
    not positive).
    """
    q0, q1, q2, v0, v1, v2 = (x[i] for i in range(6))
    uu = [u[i] for i in range(3)]
    hh, h6 = 0.5 * h, h / 6.0
    for _ in range(substeps):
        a10, a11, a12 = _qdd([q0, q1, q2, v0, v1, v2], uu, k, masses)
        p0, p1, p2 = q0 + hh * v0, q1 + hh * v1, q2 + hh * v2
        b0, b1, b2 = v0 + hh * a10, v1 + hh * a11, v2 + hh * a12
        a20, a21, a22 = _qdd([p0, p1, p2, b0, b1, b2], uu, k, masses)
        p0, p1, p2 = q0 + hh * b0, q1 + hh * b1, q2 + hh * b2
        c0, c1, c2 = v0 + hh * a20, v1 + hh * a21, v2 + hh * a22
        a30, a31, a32 = _qdd([p0, p1, p2, c0, c1, c2], uu, k, masses)
        p0, p1, p2 = q0 + h * c0, q1 + h * c1, q2 + h * c2
        d0, d1, d2 = v0 + h * a30, v1 + h * a31, v2 + h * a32
        a40, a41, a42 = _qdd([p0, p1, p2, d0, d1, d2], uu, k, masses)
        q0 = q0 + h6 * (v0 + 2.0 * b0 + 2.0 * c0 + d0)
        q1 = q1 + h6 * (v1 + 2.0 * b1 + 2.0 * c1 + d1)
        q2 = q2 + h6 * (v2 + 2.0 * b2 + 2.0 * c2 + d2)
        v0 = v0 + h6 * (a10 + 2.0 * a20 + 2.0 * a30 + a40)
        v1 = v1 + h6 * (a11 + 2.0 * a21 + 2.0 * a31 + a41)
        v2 = v2 + h6 * (a12 + 2.0 * a22 + 2.0 * a32 + a42)
    return [q0, q1, q2, v0, v1, v2]


class Rk4Maps:
    """CasADi functions of one (params, model, dt, substeps): build with :func:`rk4_maps` (cached).

    Attributes:
        step: ``(x (6), u (3)) -> x+ (6)``, one control period (SX function).
        substep_states: ``(x (6), u (3)) -> (6, substeps + 1)``, the state at the start of each RK4
            substep and at the end of the period (columns), SX function.
    """

    def __init__(self, params: BoomParams, model: str, dt: float, substeps: int) -> None:
        k = torque_constants(params, model)
        h = dt / substeps
        x, u = ca.SX.sym("x", 6), ca.SX.sym("u", 3)
        masses: list[Any] = []
        xn = ca.vertcat(*rk4_expr(x, u, h, substeps, k, masses))
        self.step = ca.Function("rk4_step", [x, u], [xn, _smallest(masses)])
        cols, xx, masses = [x], x, []
        for _ in range(substeps):
            xx = ca.vertcat(*rk4_expr(xx, u, h, 1, k, masses))
            cols.append(xx)
        self.substep_states = ca.Function("rk4_substeps", [x, u], [ca.horzcat(*cols), _smallest(masses)])
        # one closed-loop step: u = clip(u_ref + K (x - x_ref), -u_max, u_max) in the order of
        # discretize.closed_loop_rollout's float loop, then the step function (a call: same operations)
        xr, ur, kk, um = ca.SX.sym("xr", 6), ca.SX.sym("ur", 3), ca.SX.sym("K", 18), ca.SX.sym("um", 3)
        dx = [x[m] - xr[m] for m in range(6)]
        ucl = []
        for j in range(3):
            acc: Any = 0.0
            for m in range(6):
                acc = acc + kk[6 * j + m] * dx[m]
            ucl.append(ca.fmin(ca.fmax(ur[j] + acc, -um[j]), um[j]))
        feedback = ca.Function("feedback", [x, xr, ur, kk, um], [ca.vertcat(*ucl)])
        mx = [ca.MX.sym(n, s) for n, s in (("x", 6), ("xr", 6), ("ur", 3), ("K", 18), ("um", 3))]
        u_mx = feedback(*mx)
        sub_mx, m_mx = self.substep_states(mx[0], u_mx)  # last column: step(x, u), operation for operation
        self._closed_step = ca.Function(
            "closed_step", mx, [sub_mx[:, substeps], u_mx, ca.vec(sub_mx[:, :substeps]), m_mx]
        )
        xo, uo = ca.MX.sym("x", 6), ca.MX.sym("u", 3)
        self._open_step = ca.Function("open_step", [xo, uo], list(self.step(xo, uo)))
        self._closed: dict[int, ca.Function] = {}
        self._open: dict[int, ca.Function] = {}
        self._maps: dict[tuple[str, int], ca.Function] = {}
        self._memo: list[tuple[FloatArray, FloatArray, FloatArray]] = []

    def _mapped(self, name: str, n: int) -> ca.Function:
        key = (name, n)
        if key not in self._maps:
            self._maps[key] = getattr(self, name).map(n)
        return self._maps[key]

    def steps(self, xs: FloatArray, us: FloatArray) -> FloatArray | None:
        """f_d of each row: xs (n, 6), us (n, 3) -> (n, 6); None if a result is not finite."""
        known = self.lookup(xs, us)
        if known is not None:
            return known[:, -1].copy()
        out, m = self._mapped("step", xs.shape[0])(xs.T, us.T)
        return _checked(np.array(out).T, m)

    def substeps(self, xs: FloatArray, us: FloatArray) -> FloatArray | None:
        """States at the start of each substep and the end, (n, substeps + 1, 6); None if not finite."""
        known = self.lookup(xs, us)
        if known is not None:
            return known
        n = xs.shape[0]
        raw, m = self._mapped("substep_states", n)(xs.T, us.T)  # (6, n * (substeps + 1)), (1, n)
        return _checked(np.array(raw).T.reshape(n, -1, 6), m)

    def rollout(self, x0: FloatArray, us: FloatArray) -> FloatArray | None:
        """Open-loop states (n + 1, 6) from x0 (6,) under us (n, 3); None if a state is not finite."""
        n = us.shape[0]
        if n == 0:
            return x0[None].copy()
        if n not in self._open:
            self._open[n] = self._open_step.mapaccum("open_loop", n)
        xs, m = self._open[n](x0, us.T)
        out = _checked(np.array(xs).T, m)
        return None if out is None else np.vstack((x0, out))

    def closed_loop(
        self, x0: FloatArray, xs_ref: FloatArray, us_ref: FloatArray, gains: FloatArray, u_max: FloatArray
    ) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
        """States (n + 1, 6), applied inputs (n, 3), the states at the start of every substep and the
        end of each period (n, substeps + 1, 6) and each period's smallest mass-matrix entry (n,) of the
        closed loop (not checked: the caller decides where the float path takes over).

        Args: x0 (6,), xs_ref (>= n, 6), us_ref (n, 3), gains (n, 3, 6), u_max (3,).
        """
        n = us_ref.shape[0]
        if n not in self._closed:
            self._closed[n] = self._closed_step.mapaccum("closed_loop", n, [0], [0])
        xs, us, sub, m = self._closed[n](
            x0, xs_ref[:n].T, us_ref.T, gains.reshape(n, 18).T, np.broadcast_to(u_max, (n, 3)).T
        )
        x_all = np.vstack((x0, np.array(xs).T))
        starts = np.array(sub).T.reshape(n, -1, 6)
        u_all = np.array(us).T
        sub_all = np.concatenate((starts, x_all[1:, None]), axis=1)
        mass = np.array(m).reshape(n)
        if np.all(np.isfinite(sub_all)) and np.all(mass > 0.0):
            self._remember(x_all[:-1], u_all, sub_all)
        return x_all, u_all, sub_all, mass

    def _remember(self, xs: FloatArray, us: FloatArray, sub: FloatArray) -> None:
        """Keep the substep states of a rollout (copies) for :meth:`lookup`; the last few only."""
        self._memo.insert(0, (xs.copy(), us.copy(), sub.copy()))
        del self._memo[MEMO_SIZE:]

    def lookup(self, xs: FloatArray, us: FloatArray) -> FloatArray | None:
        """The substep states (n, substeps + 1, 6) of a recent closed-loop rollout whose states (first n)
        and inputs equal xs (n, 6), us (n, 3) exactly, else None. The planner linearizes about and
        measures the defect of its rollouts: this skips integrating them a second time."""
        for mx, mu, sub in self._memo:
            if (
                mx.shape == xs.shape
                and mu.shape == us.shape
                and np.array_equal(mx, xs)
                and np.array_equal(mu, us)
            ):
                return sub
        return None


def _smallest(values: list[Any]) -> Any:
    out = values[0]
    for v in values[1:]:
        out = ca.fmin(out, v)
    return out


def _checked(out: FloatArray, masses: Any) -> FloatArray | None:
    """``out`` if it is finite and every mass-matrix entry on the way was > 0, else None."""
    ok = np.all(np.isfinite(out)) and np.all(np.array(masses) > 0.0)
    return out if ok else None


@lru_cache(maxsize=32)
def rk4_maps(params: BoomParams, model: str, dt: float, substeps: int) -> Rk4Maps:
    """The :class:`Rk4Maps` of a torque model (built once per argument tuple; params is frozen)."""
    return Rk4Maps(params, model, float(dt), int(substeps))
