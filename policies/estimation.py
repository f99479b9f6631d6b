"""State estimation for the policies: a Kalman filter with disturbance states, and a wrapper policy.

The planner's ``accel`` model is a double integrator per joint, q'' = u. Offset-free MPC (Pannocchia &
Rawlings 2003; Maeder, Borrelli & Morari 2009) augments it with disturbance states that the model
error is lumped into, estimates them with the state from the measurements, and plans with them:

- an *input* disturbance w (3,) in the action's units, q'' = u + w, constant up to a random walk. It
  lumps joint friction, a computed-torque inner loop's offset, a plant heavier or lighter than the
  model: everything that makes the joint accelerate differently from what was commanded. An output
  disturbance on the measured q could not be estimated: a constant offset on the measured q is
  indistinguishable from q itself ([[A - I, B_d], [C, C_d]] loses rank), which is why a direction-blind
  length calibration (the boom's hysteresis) cannot be estimated away.

Per joint the augmented state is z = [q, qd, w], the exact discretization over the period dt
with u held (:func:`accel_disturbance_model`), measured y = [q, qd] with white noise of std
(sigma_q, sigma_qd). :class:`KalmanFilter` is the plain linear filter (predict with the applied input,
update with the measurement; Joseph-form covariance update).

:class:`EstimatingPolicy` puts the filter in front of any policy: each step it updates the filter with
the observation's q, qd, hands the inner policy the observation with the *estimated* q, qd (and p_ee
recomputed from them), and applies u = u_inner - w_hat clipped to the actuator limits. For the matched
input disturbance of the accel model that is exactly "plan with the estimated disturbance": the model
x+ = A x + B (u + w_hat) under u = u_inner - w_hat is the nominal model under u_inner, so the MPC's plan
from the estimated state is the offset-free plan, and its steady-state target input is u_s = -w_hat
(reached without an offset while |w_hat| stays inside the limits; the limits are enforced by the clip).
It reads only the observation and the actions it returns; model, period and limits are passed in.

Two plant facts a disturbance state cannot absorb are identified online by :class:`DelayBank` (the
wrapper's filter is always a bank; with one candidate delay and no cap identification it is the plain
filter above):

- an *actuation delay* of d periods (the plant applies u[k-d]): integral action on an undelayed model
  fights it (the estimate chases the lag and the closed loop oscillates; the default MPC before the bank:
  15 % success at 0.3 s). The bank runs one filter per candidate d with the delayed-input model
  (predicting with the buffered command u[k-1-d]), weighs them by innovation likelihood (MMAE), and the
  wrapper hands the inner policy the most probable filter's state propagated d periods ahead with the
  commands already sent (a Smith predictor), the state its next command acts on. ``delays`` are the
  candidates (the wrapper's default: 0 only; the default MPC's: 0-3 periods, from none through the bus's
  one period to a slow link's 0.3 s);
- a *speed cap* (the deployer's no-load speed, paper Fig. 10): when the measured rate stays flat for a
  few periods while the model expects it to accelerate, the joint is capped at that speed; the filters
  then predict with the capped acceleration, so w does not wind up explaining the acceleration the
  actuator cannot give (``identify_rate_caps``; before it, the default MPC overshot the goal at half the
  no-load speed: 85 %).
>>> import gymnasium as gym, reachboom_gym                                        # doctest: +SKIP
>>> from policies.registry import make_policy
>>> policy = make_policy("mpc", gym.make("ReachBoom-v0"))   # MPC + filter bank + offset-free (default)

The default SCP-MPC (:meth:`policies.mpc.MPCPolicy.from_env` on the accel model, registry ``mpc``) runs
this wrapper in front of its loop (``MPCPolicy.estimator``): delays 0-3, cap identification, speed
back-off; ``mpc_bare`` is the loop without it.
"""

from __future__ import annotations

from collections import deque
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from policies.base import BasePolicy, FloatArray, clip_speed_demand, env_config
from reachboom_gym.config import OBS_SLICES
from reachboom_gym.model import forward_kinematics

_Q, _QD, _PEE = OBS_SLICES["q"], OBS_SLICES["qd"], OBS_SLICES["p_ee"]


def _positive_triple(name: str, value: ArrayLike, allow_zero: bool = False) -> FloatArray:
    arr = np.broadcast_to(np.asarray(value, dtype=float), (3,)).copy()
    ok = np.all(np.isfinite(arr)) and (np.all(arr >= 0) if allow_zero else np.all(arr > 0))
    if not ok:
        bound = ">= 0" if allow_zero else "> 0"
        raise ValueError(f"{name} must be a number or 3 numbers, finite and {bound}, got {value!r}")
    return arr


@dataclass(frozen=True)
class LinearModel:
    """A discrete linear Gaussian model x+ = A x + B u + noise(Q), y = C x + noise(R).

    Attributes:
        A: (n, n); B: (n, m); C: (p, n); Q: process noise covariance (n, n); R: measurement noise
            covariance (p, p).
        state_names: names of the n states (for info and tests).
    """

    A: FloatArray
    B: FloatArray
    C: FloatArray
    Q: FloatArray
    R: FloatArray
    state_names: tuple[str, ...]

    @property
    def n(self) -> int:
        """State dimension."""
        return int(self.A.shape[0])

    def observable(self) -> bool:
        """True when (A, C) is observable (rank of the observability matrix is n)."""
        blocks, m = [], self.C
        for _ in range(self.n):
            blocks.append(m)
            m = m @ self.A
        return int(np.linalg.matrix_rank(np.vstack(blocks))) == self.n


def accel_disturbance_model(
    dt: float,
    sigma_q: ArrayLike,
    sigma_qd: ArrayLike,
    sigma_accel: ArrayLike,
    sigma_w: ArrayLike,
) -> LinearModel:
    """The accel double integrator of 3 joints augmented with input-disturbance states, discretized
    exactly.

    States, joint-major: for joint i ``q_i, qd_i, w_i``; w_i is the input disturbance (q_i'' = u_i +
    w_i). Process noise: white acceleration of std ``sigma_accel`` over the period (q, qd rows; the
    usual discrete white-noise acceleration model) and a random walk of w with per-period std
    ``sigma_w``.

    Args:
        dt: control period, s (> 0).
        sigma_q: measurement noise std of q (3,) or scalar, rad, rad, m.
        sigma_qd: measurement noise std of qd (3,) or scalar, rad/s, rad/s, m/s.
        sigma_accel: unmodelled acceleration std (3,) or scalar, rad/s^2, rad/s^2, m/s^2.
        sigma_w: per-period random-walk std of w (3,) or scalar, action units (>= 0).

    Returns:
        the model (n = 9 states, m = 3 inputs, p = 6 measurements ordered q (3), qd (3)).
    """
    if not (np.isfinite(dt) and dt > 0):
        raise ValueError(f"dt must be finite and > 0 s, got {dt!r}")
    sq, sv = _positive_triple("sigma_q", sigma_q), _positive_triple("sigma_qd", sigma_qd)
    sa = _positive_triple("sigma_accel", sigma_accel, allow_zero=True)
    sw = _positive_triple("sigma_w", sigma_w, allow_zero=True)
    k = 3
    n = 3 * k
    a, b, c, q = np.zeros((n, n)), np.zeros((n, 3)), np.zeros((6, n)), np.zeros((n, n))
    names: list[str] = []
    for i in range(3):
        o = k * i
        a[o : o + 3, o : o + 3] = [[1.0, dt, 0.5 * dt * dt], [0.0, 1.0, dt], [0.0, 0.0, 1.0]]
        b[o : o + 2, i] = [0.5 * dt * dt, dt]
        c[i, o] = 1.0
        c[3 + i, o + 1] = 1.0
        g = np.array([0.5 * dt * dt, dt])
        q[o : o + 2, o : o + 2] = sa[i] ** 2 * np.outer(g, g)
        q[o + 2, o + 2] = sw[i] ** 2
        names += [f"q{i}", f"qd{i}", f"w{i}"]
    r = np.diag(np.concatenate((sq**2, sv**2)))
    return LinearModel(a, b, c, q, r, tuple(names))


class KalmanFilter:
    """The linear Kalman filter of a :class:`LinearModel` (one estimate; copy it for several).

    Use: :meth:`initialize` with the first measurement, then each period :meth:`predict` with the input
    that was applied and :meth:`update` with the new measurement.

    Args:
        model: the model.
        initial_std: prior std of the states the first measurement does not pin (n,) or scalar, in each
            state's unit (the measured states start at the measurement with the measurement's variance).
    """

    def __init__(self, model: LinearModel, initial_std: ArrayLike = 1.0) -> None:
        self.model = model
        s = np.broadcast_to(np.asarray(initial_std, dtype=float), (model.n,)).copy()
        if not np.all(np.isfinite(s)) or np.any(s <= 0):
            raise ValueError(f"initial_std must be finite and > 0 ({model.n} states), got {initial_std!r}")
        self.initial_std = s
        self.x: FloatArray = np.zeros(model.n)
        self.P: FloatArray = np.diag(s**2)
        self.initialized = False
        #: log density and normalized square of the latest update's innovation (0 before the first)
        self.log_likelihood = 0.0
        self.nis = 0.0

    def initialize(self, y: ArrayLike) -> FloatArray:
        """Start from measurement y (p,): measured states at y (least squares), the rest at 0."""
        y = self._measurement(y)
        m = self.model
        self.x = np.asarray(np.linalg.lstsq(m.C, y, rcond=None)[0], dtype=np.float64)
        p = np.diag(self.initial_std**2)
        measured = np.any(m.C != 0, axis=0)
        # measured states: the measurement's variance (a pure-state column of C) instead of the prior
        for j in np.flatnonzero(measured):
            rows = np.flatnonzero(m.C[:, j])
            if np.count_nonzero(m.C[rows[0]]) == 1:
                p[j, j] = m.R[rows[0], rows[0]]
                self.x[j] = y[rows[0]]
        self.P = p
        self.initialized = True
        return self.x.copy()

    def _measurement(self, y: ArrayLike) -> FloatArray:
        arr = np.asarray(y, dtype=float).reshape(-1)
        if arr.shape != (self.model.C.shape[0],) or not np.all(np.isfinite(arr)):
            raise ValueError(f"measurement must be {self.model.C.shape[0]} finite numbers, got {y!r}")
        return arr

    def predict(self, u: ArrayLike, Q: FloatArray | None = None) -> FloatArray:
        """Time update with the applied input u (m,); returns the predicted state (n,).

        Args:
            u: the input applied over the period.
            Q: process noise covariance (n, n) of this period (None: the model's).
        """
        uu = np.asarray(u, dtype=float).reshape(-1)
        if uu.shape != (self.model.B.shape[1],) or not np.all(np.isfinite(uu)):
            raise ValueError(f"u must be {self.model.B.shape[1]} finite numbers, got {u!r}")
        m = self.model
        self.x = m.A @ self.x + m.B @ uu
        self.P = m.A @ self.P @ m.A.T + (m.Q if Q is None else Q)
        return self.x.copy()

    def update(self, y: ArrayLike) -> FloatArray:
        """Measurement update with y (p,); returns the filtered state (n,). Joseph form for P.

        Also sets :attr:`nis`, the normalized innovation squared nu^T S^-1 nu of the innovation
        nu = y - C x_pred under its predicted covariance S = C P C^T + R (chi-square with p degrees of
        freedom when the model is right), and :attr:`log_likelihood`, its log density
        -(nu^T S^-1 nu + log det S + p log 2 pi) / 2."""
        yy = self._measurement(y)
        m = self.model
        s = m.C @ self.P @ m.C.T + m.R
        nu = yy - m.C @ self.x
        _, logdet = np.linalg.slogdet(s)
        self.nis = float(nu @ np.linalg.solve(s, nu))
        self.log_likelihood = -0.5 * (self.nis + float(logdet) + nu.size * float(np.log(2 * np.pi)))
        k = np.linalg.solve(s, m.C @ self.P).T
        self.x = self.x + k @ nu
        ikc = np.eye(m.n) - k @ m.C
        self.P = ikc @ self.P @ ikc.T + k @ m.R @ k.T
        return self.x.copy()

    def step(self, u_prev: ArrayLike | None, y: ArrayLike, Q: FloatArray | None = None) -> FloatArray:
        """One period: initialize on the first call (``u_prev`` ignored), else predict with ``u_prev``
        (and process noise ``Q``, None: the model's) and update with ``y``. Returns the filtered state."""
        if not self.initialized:
            return self.initialize(y)
        if u_prev is None:
            raise ValueError(
                "u_prev (the input applied since the last measurement) is needed after the first"
            )
        self.predict(u_prev, Q)
        return self.update(y)

    def reset(self) -> None:
        """Forget the estimate (the next :meth:`step` initializes from its measurement)."""
        self.x = np.zeros(self.model.n)
        self.P = np.diag(self.initial_std**2)
        self.initialized = False
        self.log_likelihood = 0.0
        self.nis = 0.0

    def indices(self, prefix: str) -> list[int]:
        """Indices of the states named ``prefix<i>`` for i = 0, 1, 2 (e.g. "q", "qd", "w")."""
        return [self.model.state_names.index(f"{prefix}{i}") for i in range(3)]


#: Periods of a flat measured rate against the model's acceleration that identify a speed cap.
_PLATEAU_PERIODS = 3


class DelayBank:
    """Multiple-model adaptive estimation (MMAE) of an unknown actuation delay: one filter per candidate.

    The plant may apply each command d control periods late (a bus or link latency; d unknown, but
    one of ``delays``). Filter j assumes delay d_j: its time update uses the input the plant received
    over the last period, u[k-1-d_j], from the buffer of the commands sent (the standard delayed-input
    model: with the inputs known, augmenting the state with the d buffered inputs adds no uncertainty,
    so the buffer replaces the augmentation). Each period every filter is updated with the measurement
    and the posterior probability of its delay is multiplied by its innovation likelihood
    (:attr:`KalmanFilter.log_likelihood`, Magill 1965; Maybeck, *Stochastic Models, Estimation and
    Control* vol. 2, ch. 10) and renormalized, with a floor ``floor`` so a delay once ruled out can
    come back. The estimate is the most probable filter's (``best``); while every filter
    predicts the same (no input yet) the first candidate wins the tie.

    Measured on the robustness study's cells (reset seeds 0-9, the default ``mpc``): the delay cells end
    with the true delay in every episode (1, 2, 3); the other plants mostly with 0. Exceptions, which
    cost no episode there: after a push the bank can settle on a wrong delay (push 0.03 N*s: 8 of 10
    episodes end with 1-3; the impulse is a rate jump no candidate predicts, and near the goal the
    small commands give little evidence to move back), and the prototype's boom hysteresis (level 1)
    reads as one period of delay in 7 of 10 (its reversal lag is a delay of the measured length).

    :meth:`ahead` is the Smith-predictor step: the estimated state ``d`` periods from now, propagated
    with the commands already sent and not yet applied (u[k-d] .. u[k-1]); a command chosen now acts
    on that state.

    Args:
        filter_factory: makes one fresh :class:`KalmanFilter` (the same model for every candidate).
        delays: candidate delays, control periods (distinct integers >= 0).
        floor: lower bound of each posterior probability (0 <= floor < 1 / len(delays)).
        rate_cap_change: (3,) rate units, or None: no speed-cap identification (see
            :meth:`_identify_caps`).
    """

    def __init__(
        self,
        filter_factory: Any,
        delays: Sequence[int] = (0,),
        floor: float = 1e-3,
        rate_cap_change: ArrayLike | None = None,
    ) -> None:
        ds = tuple(int(d) for d in delays)
        if not ds or any(d != v or d < 0 for d, v in zip(ds, delays, strict=True)) or len(set(ds)) != len(ds):
            raise ValueError(f"delays must be distinct integers >= 0 (control periods), got {delays!r}")
        if not (np.isfinite(floor) and 0.0 <= floor < 1.0 / len(ds)):
            raise ValueError(f"floor must be in [0, 1/{len(ds)}), got {floor!r}")
        self.delays = ds
        self.floor = float(floor)
        self.filters: list[KalmanFilter] = [filter_factory() for _ in ds]
        self.probabilities: FloatArray = np.full(len(ds), 1.0 / len(ds))
        m = self.filters[0].model.B.shape[1]
        self._zero = np.zeros(m)
        #: commands sent, most recent first (u[k-1], u[k-2], ...)
        self.sent: deque[FloatArray] = deque(maxlen=max(ds) + 1)
        kf = self.filters[0]
        names = kf.model.state_names
        self._iqd = kf.indices("qd")
        self._iw = kf.indices("w") if all(f"w{i}" in names for i in range(3)) else None
        self.dt = float(kf.model.A[kf.indices("q")[0], self._iqd[0]])
        if rate_cap_change is None:
            self.rate_cap_change = None
        else:
            self.rate_cap_change = _positive_triple("rate_cap_change", rate_cap_change)
        #: identified joint speed caps (3,), inf where none was seen (see :meth:`_identify_caps`)
        self.rate_cap: FloatArray = np.full(3, np.inf)
        self._plateau = np.zeros(3, dtype=int)
        self._expected = np.zeros(3)
        self._v_last: FloatArray | None = None
        #: each filter's disturbance estimate (len(delays), 3) after the last few updates, newest last
        self._w_history: deque[FloatArray] = deque(maxlen=_PLATEAU_PERIODS)

    @property
    def best(self) -> int:
        """Index of the most probable candidate."""
        return int(np.argmax(self.probabilities))

    @property
    def delay(self) -> int:
        """The most probable delay, control periods."""
        return self.delays[self.best]

    @property
    def initialized(self) -> bool:
        """True once the first measurement was taken."""
        return self.filters[0].initialized

    @property
    def x(self) -> FloatArray:
        """The most probable filter's state (n,) (a view: projecting it changes that filter)."""
        return self.filters[self.best].x

    def _received(self, periods_ago: int) -> FloatArray:
        """The command sent ``periods_ago + 1`` periods ago (zeros before the first)."""
        return self.sent[periods_ago] if periods_ago < len(self.sent) else self._zero

    def _capped(self, z: FloatArray, u: FloatArray) -> FloatArray:
        """The input u (3,) as the plant applies it from state z under the identified speed caps: the
        model acceleration u + w clipped so that |qd| ends the period at most at the cap (the
        deployer's no-load speed law of the plant, ``DeployRateBackend``)."""
        if not np.any(np.isfinite(self.rate_cap)):
            return u
        w = np.zeros(3) if self._iw is None else z[self._iw]
        v, cap = z[self._iqd], self.rate_cap
        a = np.clip(u + w, (-cap - v) / self.dt, (cap - v) / self.dt)
        return np.where(np.isfinite(cap), a - w, u)

    def _identify_caps(self, y: FloatArray) -> None:
        """Speed-cap identification from the measured rates y[3:] (conditioned integration).

        A joint is on a speed cap when, for 3 periods in a row (``_PLATEAU_PERIODS``), the acceleration
        the best filter's model expected (its input plus its disturbance estimate) pushed the way the
        joint moves while the measured rate changed by less than a tenth of what that acceleration
        would have added, and together those periods should have changed the rate by at least
        ``rate_cap_change`` (a coarse rate reading, e.g. a quantized encoder's, stays flat while a weak
        acceleration builds up less than one step: that does not qualify). Noise (a rate that jitters)
        and stiction (a joint at rest) do not qualify; a joint slowed by friction does not either once
        its disturbance estimate has absorbed the friction (the model then expects no acceleration).
        The cap is the plateau speed; from then on the filters predict with :meth:`_capped`, so the
        disturbance estimate does not wind up explaining a speed the actuator cannot exceed, and what
        the plateau's periods wound into it is undone (each filter's w of that joint goes back to its
        value before the plateau)."""
        v = y[3:]
        if self.rate_cap_change is None or self._v_last is None or not self.sent:
            self._v_last = v.copy()
            return
        kf = self.filters[self.best]
        a = self._capped(kf.x, self._received(self.delay)) + (0.0 if self._iw is None else kf.x[self._iw])
        dv = v - self._v_last
        pushing = (np.sign(a) == np.sign(v)) & (v != 0)
        flat = np.abs(dv) <= 0.1 * np.abs(a) * self.dt
        on = pushing & flat
        self._plateau = np.where(on, self._plateau + 1, 0)
        self._expected = np.where(on, self._expected + np.abs(a) * self.dt, 0.0)
        hit = (self._plateau >= _PLATEAU_PERIODS) & (self._expected >= self.rate_cap_change)
        hit &= ~np.isfinite(self.rate_cap)
        self.rate_cap = np.where(hit, np.abs(v), self.rate_cap)
        self._v_last = v.copy()
        if np.any(hit) and self._iw is not None and len(self._w_history) == _PLATEAU_PERIODS:
            # the plateau's periods were the cap's doing: undo what they wound into w
            before = self._w_history[0]
            for j, f in enumerate(self.filters):
                iw = np.asarray(self._iw)[hit]
                f.x[iw] = before[j, hit]

    def step(self, y: ArrayLike) -> FloatArray:
        """Update every filter with measurement y (p,) and the posterior; returns the best state (n,)."""
        first = not self.initialized
        yy = np.asarray(y, dtype=float).reshape(-1)
        if not first:
            self._identify_caps(yy)
        loglik = np.zeros(len(self.delays))
        for j, (kf, d) in enumerate(zip(self.filters, self.delays, strict=True)):
            kf.step(None if first else self._capped(kf.x, self._received(d)), yy)
            loglik[j] = kf.log_likelihood
        if self._iw is not None:
            self._w_history.append(np.array([kf.x[self._iw] for kf in self.filters]))
        if not first and len(self.delays) > 1:
            logp = np.log(self.probabilities) + loglik
            p = np.exp(logp - logp.max())
            p /= p.sum()
            p = np.maximum(p, self.floor)
            self.probabilities = p / p.sum()
        return self.x.copy()

    def record(self, u: ArrayLike) -> None:
        """Remember the command u (m,) sent after the latest :meth:`step`."""
        self.sent.appendleft(np.asarray(u, dtype=float).reshape(-1).copy())

    def ahead(self, z: ArrayLike | None = None, periods: int | None = None) -> FloatArray:
        """The state ``periods`` (None: the best delay) ahead of z (None: the best estimate), (n,).

        z_{i+1} = A z_i + B u for the commands u[k-periods] .. u[k-1] that the plant applies next.
        """
        d = self.delay if periods is None else int(periods)
        out = np.array(self.x if z is None else z, dtype=float)
        m = self.filters[0].model
        for i in range(d - 1, -1, -1):
            out = m.A @ out + m.B @ self._capped(out, self._received(i))
        return out


#: Default tuning of the accel-model filter (``EstimatingPolicy.for_accel``), chosen on reset seeds 0-9
#: of a few robustness cells (friction 0.5, delay 2 and 3, hysteresis 2, deploy rate 2, sensor noise
#: 0.01, quantization 4x, push 0.03 N*s, nominal). Measurement stds: the worst sensor of the study's
#: envelope (vision-grade, 1 cm / 10 mrad, 0.1 m/s / rad/s; on a better sensor the filter trusts the
#: model more than it needs to). Unmodelled acceleration 0.5 u_max (std per period): with 0.13 u_max
#: the estimate lags a delayed plant (delay 2: 50 % success); with 2 u_max it is nearly the raw
#: measurement again. Disturbance random walk 0.3 u_max per period: Coulomb friction flips sign with the
#: joint rate and a slower estimate stick-slips around the goal (0.02-0.1 u_max: 50-60 % at friction
#: 0.5, 0.3: 100 %, 1.0: 100 % but sensor noise 0.01 falls to 80 %). What it cost on a single
#: undelayed filter: integral action fought a 3-period delay and a deploy-rate cap (the estimate wound
#: up while the plant could not follow); the delay bank and the cap identification (``DelayBank``)
#: remove both with this tuning unchanged (the default ``mpc``).
DEFAULT_SIGMA_Q = 0.01
DEFAULT_SIGMA_QD = 0.1
#: sigma_accel as a fraction of the actuator limit.
DEFAULT_ACCEL_RATE = 0.5
#: sigma_w as a fraction of the actuator limit (per control period).
DEFAULT_DISTURBANCE_RATE = 0.3
#: Speed-cap identification (``DelayBank``): the least rate change, as a fraction of the joint speed
#: limit, that the model expected over the plateau's periods while the measured rate stayed flat. 0.1
#: qd_max: 0.017 m/s on the boom (6 steps of a 1024-tick encoder's rate reading, 0.0026 m/s); on a
#: gimbal 0.1 rad/s, more than its acceleration limit builds up in 3 periods (0.0225 rad/s, below one
#: step of the XL430's own rate reading, 0.024 rad/s), so a gimbal plateau cannot be told from the
#: reading's resolution and is never declared a cap.
RATE_CAP_CHANGE_FRACTION = 0.1


class EstimatingPolicy(BasePolicy):
    """Any policy behind a Kalman filter bank, offset-free (see the module docstring).

    Args:
        inner: a policy with SB3's ``predict`` (and optionally ``reset``) acting on 15-float observations.
        filter_factory: a fresh :class:`KalmanFilter` per environment index, whose model has states named
            ``q<i>``, ``qd<i>``, ``w<i>`` (the input disturbance) and 6 measurements [q, qd].
        u_max: actuator limits (3,), the action's units.
        q_range: (q_min (3,), q_max (3,)) joint range (rad, rad, m) the estimate is projected into, or
            None. A joint cannot be beyond its stop, while a noisy reading at the stop can be (the
            boom starts retracted at d_min): a planner whose state bounds are the range would be handed
            an infeasible initial state.
        delays: candidate actuation delays, control periods, of the :class:`DelayBank` (default: none);
            the inner policy is handed the state the most probable delay ahead (Smith predictor).
        identify_rate_caps: identify joint speed caps online (see :meth:`DelayBank._identify_caps`);
            a plateau must contradict a rate change of :data:`RATE_CAP_CHANGE_FRACTION` * qd_max.
        qd_max: joint speed limits (3,) rad/s, rad/s, m/s (needed with ``identify_rate_caps``).
        speed_demand_max: (3,) rad/s, rad/s, m/s, or None: clip each command so the speed it asks of a
            joint from the state handed to the inner policy (the accel model's q̇ + u dt) stays within
            this. The compensated command u_inner - w_hat can ask for more than the inner plan's speed
            limits (friction compensation at the limit speed); this keeps it where the motor can follow.

    ``last_info`` adds the estimate of environment 0: ``x_hat`` (the state handed to the inner policy,
    (6,)), ``w_hat`` (3,), ``delay_hat`` (periods), ``delay_probabilities`` (len(delays),) and
    ``rate_cap`` (3,), inf where no cap was identified.
    """

    def __init__(
        self,
        inner: Any,
        filter_factory: Any,
        u_max: ArrayLike,
        q_range: tuple[ArrayLike, ArrayLike] | None = None,
        delays: Sequence[int] = (0,),
        identify_rate_caps: bool = False,
        qd_max: ArrayLike | None = None,
        speed_demand_max: ArrayLike | None = None,
    ) -> None:
        super().__init__(u_max, clip=True)
        self.rate_cap_change: FloatArray | None = None
        if identify_rate_caps:
            if qd_max is None:
                raise ValueError("identify_rate_caps needs qd_max (the joint speed limits, 3 numbers > 0)")
            self.rate_cap_change = RATE_CAP_CHANGE_FRACTION * _positive_triple("qd_max", qd_max)
        self.speed_demand_max = (
            None if speed_demand_max is None else _positive_triple("speed_demand_max", speed_demand_max)
        )
        probe = filter_factory()
        if not isinstance(probe, KalmanFilter) or probe.model.C.shape[0] != 6:
            raise ValueError("filter_factory must make KalmanFilters measuring [q (3), qd (3)]")
        DelayBank(filter_factory, delays)  # validates delays
        self.delays = tuple(int(d) for d in delays)
        if q_range is None:
            self.q_lo, self.q_hi = np.full(3, -np.inf), np.full(3, np.inf)
        else:
            self.q_lo = np.asarray(q_range[0], dtype=float).reshape(-1)
            self.q_hi = np.asarray(q_range[1], dtype=float).reshape(-1)
            if self.q_lo.shape != (3,) or self.q_hi.shape != (3,) or not np.all(self.q_lo < self.q_hi):
                raise ValueError(
                    f"q_range must be (q_min (3,), q_max (3,)) with q_min < q_max, got {q_range!r}"
                )
        if not callable(getattr(inner, "predict", None)):
            raise ValueError(f"inner must have predict(obs, ...), got {inner!r}")
        names = probe.model.state_names
        if not all(f"w{i}" in names for i in range(3)):
            raise ValueError("the filter needs input-disturbance states w0..w2 (offset-free compensation)")
        self.iq, self.iqd, self.iw = probe.indices("q"), probe.indices("qd"), probe.indices("w")
        self.dt = float(probe.model.A[self.iq[0], self.iqd[0]])
        self.inner = inner
        self.filter_factory = filter_factory
        self._filters: dict[int, DelayBank] = {}
        self._starts: set[int] = set()
        self.last_estimate: dict[int, FloatArray] = {}
        self._info: dict[str, Any] = {}

    @classmethod
    def for_accel(
        cls,
        inner: Any,
        dt: float,
        u_max: ArrayLike,
        *,
        sigma_q: ArrayLike = DEFAULT_SIGMA_Q,
        sigma_qd: ArrayLike = DEFAULT_SIGMA_QD,
        sigma_accel: ArrayLike | None = None,
        sigma_w: ArrayLike | None = None,
        q_range: tuple[ArrayLike, ArrayLike] | None = None,
        delays: Sequence[int] = (0,),
        identify_rate_caps: bool = False,
        qd_max: ArrayLike | None = None,
        speed_demand_max: ArrayLike | None = None,
    ) -> EstimatingPolicy:
        """The wrapper with the accel-model filter of :func:`accel_disturbance_model` (see its args);
        ``sigma_accel=None`` is :data:`DEFAULT_ACCEL_RATE` * u_max, ``sigma_w=None``
        :data:`DEFAULT_DISTURBANCE_RATE` * u_max; the initial std of the disturbance states is u_max.
        ``q_range``, ``delays``, ``identify_rate_caps``, ``qd_max``, ``speed_demand_max``: as in the
        constructor."""
        um = np.asarray(u_max, dtype=float).reshape(-1)
        if um.shape != (3,) or not np.all(np.isfinite(um)) or np.any(um <= 0):
            raise ValueError(f"u_max must be 3 finite numbers > 0, got {u_max!r}")
        sw = DEFAULT_DISTURBANCE_RATE * um if sigma_w is None else sigma_w
        sa = DEFAULT_ACCEL_RATE * um if sigma_accel is None else sigma_accel
        model = accel_disturbance_model(dt, sigma_q, sigma_qd, sa, sw)
        std = np.ones(model.n)
        std[2::3] = um
        return cls(
            inner, lambda: KalmanFilter(model, std), u_max, q_range, delays, identify_rate_caps, qd_max,
            speed_demand_max,
        )  # fmt: skip

    @classmethod
    def from_env(cls, env: Any, inner: Any = None, **kwargs: Any) -> EstimatingPolicy:
        """The accel-model wrapper around ``inner`` with the env's period, limits, joint range and speed
        limits (``qd_max``, used by ``identify_rate_caps``).

        Raises:
            ValueError: the env does not run the ``accel`` model (the filter's model) or no inner policy.
        """
        cfg = env_config(env)
        if cfg.dynamics != "accel":
            raise ValueError(f"the estimator models the accel plant; env dynamics is {cfg.dynamics!r}")
        if inner is None:
            raise ValueError("give the inner policy")
        kwargs.setdefault("q_range", (cfg.params.q_min, cfg.params.q_max))
        kwargs.setdefault("qd_max", cfg.params.qd_max)
        return cls.for_accel(inner, cfg.dt, cfg.u_max_array, **kwargs)

    @property
    def last_info(self) -> dict[str, Any]:
        """The inner policy's ``last_info`` (if any) plus the estimate of environment 0."""
        return {**dict(getattr(self.inner, "last_info", {}) or {}), **self._info}

    def _predict(self, obs: FloatArray) -> FloatArray:
        filtered = np.array(obs, dtype=float, copy=True)
        for i in range(obs.shape[0]):
            bank = self._filters.get(i)
            if bank is None:
                bank = self._filters[i] = DelayBank(
                    self.filter_factory, self.delays, rate_cap_change=self.rate_cap_change
                )
                self._starts.add(i)
            bank.step(np.concatenate((obs[i, _Q], obs[i, _QD])))
            for kf in bank.filters:
                self._project(kf.x)
            z = bank.x.copy()
            self.last_estimate[i] = z
            # Smith predictor: plan from the state the next command will act on
            zp = self._project(bank.ahead(z)) if bank.delay > 0 else z
            filtered[i, _Q] = zp[self.iq]
            filtered[i, _QD] = zp[self.iqd]
            filtered[i, _PEE] = forward_kinematics(zp[self.iq])
        starts = np.array([i in self._starts for i in range(obs.shape[0])])
        self._starts.clear()
        u, _ = self.inner.predict(filtered, episode_start=starts, deterministic=True)
        u = np.asarray(u, dtype=float).reshape(obs.shape[0], 3)
        w = np.array([self.last_estimate[i][self.iw] for i in range(obs.shape[0])])
        w = np.clip(w, -self.u_max, self.u_max)
        u = np.clip(u - w, -self.u_max, self.u_max)
        if self.speed_demand_max is not None:  # |qd_hat + u dt| <= speed_demand_max
            u = clip_speed_demand(u, filtered[:, _QD], self.speed_demand_max, self.dt, self.u_max)
        for i in range(obs.shape[0]):
            self._filters[i].record(u[i])
        b0 = self._filters[0]
        self._info = {
            "x_hat": filtered[0, :6].copy(),
            "w_hat": w[0].copy(),
            "delay_hat": b0.delay,
            "delay_probabilities": b0.probabilities.copy(),
            "rate_cap": b0.rate_cap.copy(),
        }
        return u

    def _project(self, z: FloatArray) -> FloatArray:
        """Clip the estimated q of state z (in place) into the joint range; at a stop, drop a rate
        pointing out of it. Returns z."""
        q, qd = z[self.iq], z[self.iqd]
        qc = np.clip(q, self.q_lo, self.q_hi)
        out = ((qc <= self.q_lo) & (qd < 0)) | ((qc >= self.q_hi) & (qd > 0))
        z[self.iq] = qc
        z[self.iqd] = np.where(out, 0.0, qd)
        return z

    def _reset_index(self, index: int) -> None:
        self._filters.pop(index, None)
        self.last_estimate.pop(index, None)

    def _reset_all(self) -> None:
        self._filters.clear()
        self.last_estimate.clear()
        self._starts.clear()
        self._info = {}
        if callable(getattr(self.inner, "reset", None)):
            self.inner.reset()


__all__ = [
    "KalmanFilter",
    "LinearModel",
    "EstimatingPolicy",
    "accel_disturbance_model",
]
