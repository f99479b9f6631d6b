"""Extend/retract hysteresis of the boom length, fitted to the prototype's measured curves.

Data: ``reachboom_gym/backends/dynamixel/data/{extending,retracting}.csv`` (boom length vs deployer
motor ticks, measured on the ReachBot prototype while deploying and while retracting; copied from the
authors' public ReachBotSim repository, see that folder's README). At the same tick count the boom is
up to ~9 cm longer on the way in than on the way out.

The fit (:func:`fit_hysteresis`):

1. the *motor length* m(ticks) = a * ticks + b is the least-squares line through both files (what a
   linear encoder calibration reports);
2. the offsets of the measured lengths from it, e(s) = L_extend - m and r(s) = L_retract - m, are
   least-squares piecewise-linear functions of the stroke fraction s = (ticks - t_min) / (t_max -
   t_min) on ``knots`` evenly spaced knots;
3. they are kept as a centre c(s) = (e + r) / 2 and a half-width w(s) = max((r - e) / 2, 0).

The model (:class:`HysteresisBackend`) is a play operator with those envelopes: the true boom length d
stays inside [m + level (c - w), m + level (c + w)]: while the motor deploys, d rides the lower
envelope; after a reversal it stays put until the motor has crossed the band, then rides the upper
one. ``level`` scales the measured offsets (1 = the prototype; 0 = d equals the motor length). The
stroke fraction of the env's boom is s = (m - d_min) / (d_max - d_min), so the prototype's curve shape is
stretched over the env's 0.05-2.0 m stroke with its offsets kept in metres.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
from numpy.typing import NDArray

from reachboom_gym.backends.base import Backend
from reachboom_gym.config import OBS_SLICES
from reachboom_gym.model import forward_kinematics
from reachboom_gym.perturbations.backends import BackendDecorator, FloatArray, _require_accel, find_backend

DEFAULT_KNOTS = 9


@dataclass(frozen=True)
class HysteresisFit:
    """A fitted hysteresis band.

    Attributes:
        knots: stroke fractions of the knots (K,), 0..1.
        centre: c at the knots (K,), m.
        half_width: w at the knots (K,), m (>= 0).
        slope, intercept: motor length m = slope * ticks + intercept (m/tick, m).
        tick_range: (t_min, t_max) of the data.
        rms_residual: RMS of the fit residuals over both files, m.
        source: where the data came from.
    """

    knots: tuple[float, ...]
    centre: tuple[float, ...]
    half_width: tuple[float, ...]
    slope: float
    intercept: float
    tick_range: tuple[float, float]
    rms_residual: float
    source: str

    def band(self, s: float) -> tuple[float, float, float, float]:
        """(c, w, dc/ds, dw/ds) at stroke fraction s (clipped to [0, 1]), m and m per unit s."""
        k = self.knots
        s = min(max(s, 0.0), 1.0)
        i = min(int(s * (len(k) - 1)), len(k) - 2)
        t = (s - k[i]) / (k[i + 1] - k[i])
        span = k[i + 1] - k[i]
        c0, c1, w0, w1 = self.centre[i], self.centre[i + 1], self.half_width[i], self.half_width[i + 1]
        return c0 + t * (c1 - c0), w0 + t * (w1 - w0), (c1 - c0) / span, (w1 - w0) / span


def _hat_basis(s: NDArray[np.float64], knots: NDArray[np.float64]) -> NDArray[np.float64]:
    """Piecewise-linear (hat) basis (n, K) on evenly spaced knots."""
    h = knots[1] - knots[0]
    return np.clip(1.0 - np.abs(s[:, None] - knots[None, :]) / h, 0.0, None)


def fit_hysteresis(
    extend: tuple[NDArray[np.float64], NDArray[np.float64]],
    retract: tuple[NDArray[np.float64], NDArray[np.float64]],
    knots: int = DEFAULT_KNOTS,
    source: str = "",
) -> HysteresisFit:
    """Fit the band to (ticks (n,), lengths (n,) m) of the extending and retracting passes.

    Raises:
        ValueError: fewer than 2 knots or fewer points than knots in a file.
    """
    if int(knots) != knots or knots < 2:
        raise ValueError(f"knots must be an integer >= 2, got {knots!r}")
    te, le = (np.asarray(a, dtype=float) for a in extend)
    tr, lr = (np.asarray(a, dtype=float) for a in retract)
    if min(te.size, tr.size) < knots:
        raise ValueError(f"need at least {knots} points per file, got {te.size} and {tr.size}")
    t_all, l_all = np.concatenate((te, tr)), np.concatenate((le, lr))
    slope, intercept = np.polyfit(t_all, l_all, 1)
    t_min, t_max = float(t_all.min()), float(t_all.max())
    kn = np.linspace(0.0, 1.0, int(knots))

    def offsets(t: NDArray[np.float64], length: NDArray[np.float64]) -> tuple[NDArray[np.float64], float]:
        s = (t - t_min) / (t_max - t_min)
        a = _hat_basis(s, kn)
        y = length - (slope * t + intercept)
        coef, *_ = np.linalg.lstsq(a, y, rcond=None)
        return coef, float(np.sum((a @ coef - y) ** 2))

    e, sse_e = offsets(te, le)
    r, sse_r = offsets(tr, lr)
    rms = math.sqrt((sse_e + sse_r) / (te.size + tr.size))
    return HysteresisFit(
        knots=tuple(kn.tolist()),
        centre=tuple((0.5 * (e + r)).tolist()),
        half_width=tuple(np.maximum(0.5 * (r - e), 0.0).tolist()),
        slope=float(slope),
        intercept=float(intercept),
        tick_range=(t_min, t_max),
        rms_residual=rms,
        source=source,
    )


def data_dir() -> Path:
    """The package folder holding the prototype's calibration CSVs."""
    return Path(__file__).resolve().parents[1] / "backends" / "dynamixel" / "data"


@lru_cache(maxsize=4)
def prototype_fit(folder: str | None = None, knots: int = DEFAULT_KNOTS) -> HysteresisFit:
    """The band fitted to ``extending.csv`` / ``retracting.csv`` in ``folder`` (default: the package's)."""
    from reachboom_gym.backends.dynamixel.calibration import read_calibration_csv

    d = Path(folder) if folder is not None else data_dir()
    ext = read_calibration_csv(d / "extending.csv")
    ret = read_calibration_csv(d / "retracting.csv")
    return fit_hysteresis(ext, ret, knots, source=str(d))


class HysteresisBackend(BackendDecorator):
    """Boom-length hysteresis between the deployer motor and the boom tip (see the module docstring).

    The inner ``accel`` backend integrates the *motor* length m; this backend reports the true boom
    length d (the play operator) and its rate, and puts the motor's in ``info`` (``motor_d3``, m, and
    ``motor_d3_rate``, m/s). At reset the motor is placed so that d = x0's d3 sits mid-band, the motor
    kept within d_range (where that is impossible, e.g. x0 at d_min when the band's centre lies above the
    motor length, the tip starts on the band's nearest envelope instead of at x0's d3).

    Args:
        inner: an ``accel`` backend.
        level: scale of the measured offsets (>= 0; 1 = the prototype).
        d_range: (d_min, d_max) of the env's boom, m (maps motor length to stroke fraction).
        fit: the band (default :func:`prototype_fit`).
    """

    def __init__(
        self,
        inner: Backend,
        level: float,
        d_range: tuple[float, float] = (0.05, 2.0),
        fit: HysteresisFit | None = None,
    ) -> None:
        super().__init__(inner)
        _require_accel(inner, "HysteresisBackend")
        if not (math.isfinite(level) and level >= 0):
            raise ValueError(f"hysteresis level must be finite and >= 0, got {level!r}")
        lo, hi = float(d_range[0]), float(d_range[1])
        if not lo < hi:
            raise ValueError(f"d_range must be (d_min, d_max) with d_min < d_max, got {d_range!r}")
        self.level = float(level)
        self.d_range = (lo, hi)
        self.fit = fit or prototype_fit()
        self._d = 0.0
        self._motor = np.zeros(6)

    @property
    def motor_state(self) -> FloatArray:
        """The motor-side state (6,): the joints with the boom's motor length m and rate (a copy)."""
        return self._motor.copy()

    def calibrated(self, m: float, m_rate: float) -> tuple[float, float]:
        """The length (m) and rate (m/s) that the best single calibration (the band's centre) reads."""
        lo, hi = self.d_range
        c, _, dc, _ = self.fit.band((m - lo) / (hi - lo))
        return m + self.level * c, (1.0 + self.level * dc / (hi - lo)) * m_rate

    def envelopes(self, m: float) -> tuple[float, float, float, float]:
        """(lower, upper, d lower / dm, d upper / dm) of the band at motor length m (m)."""
        lo, hi = self.d_range
        c, w, dc, dw = self.fit.band((m - lo) / (hi - lo))
        k, g = self.level, 1.0 / (hi - lo)
        return m + k * (c - w), m + k * (c + w), 1.0 + k * (dc - dw) * g, 1.0 + k * (dc + dw) * g

    def _observed(self, motor: FloatArray, d: float, d_rate: float) -> FloatArray:
        x = motor.copy()
        x[2], x[5] = d, d_rate
        return x

    def reset(self, x0: FloatArray) -> FloatArray:
        x0 = np.asarray(x0, dtype=float)
        d = float(x0[2])
        m = d
        lo, hi = self.d_range
        for _ in range(3):  # m + level * c(s(m)) = d, by fixed-point iteration (|level dc/dm| << 1)
            m = d - self.level * self.fit.band((m - lo) / (hi - lo))[0]
        # the motor cannot start beyond its own stops (at d_min the band's centre is 1.3 cm above the
        # motor length at level 1: the motor would sit 1.3 cm past its stop, reported as a contact on a
        # clipping plant); the tip then starts on the band's nearest envelope
        m = min(max(m, lo), hi)
        lower, upper, _, _ = self.envelopes(m)
        d = min(max(d, lower), upper)
        motor = x0.copy()
        motor[2] = m
        self._motor = np.asarray(self.inner.reset(motor), dtype=float)
        self._d = d
        self._x = self._observed(self._motor, d, 0.0)
        return self._x.copy()

    def step(self, u: FloatArray) -> tuple[FloatArray, dict[str, Any]]:
        motor, info = self.inner.step(np.asarray(u, dtype=float))
        self._motor = np.asarray(motor, dtype=float)
        m, mv = float(self._motor[2]), float(self._motor[5])
        lower, upper, dlo, dhi = self.envelopes(m)
        d, rate = self._d, 0.0
        if d <= lower:
            d, rate = lower, (dlo * mv if mv > 0 else 0.0)
        elif d >= upper:
            d, rate = upper, (dhi * mv if mv < 0 else 0.0)
        self._d = d
        self._x = self._observed(self._motor, d, rate)
        return self._x.copy(), {**info, "motor_d3": m, "motor_d3_rate": mv}


class EncoderSensing(gym.Wrapper[Any, Any, Any, Any]):
    """The controller measures the boom through the deployer's encoder, not at the tip.

    On hardware the boom length is read from the motor position through a calibration, so hysteresis
    is a *measurement* error: the policy sees the length that the best single (direction-blind)
    calibration gives, the band's centre m + level * c(s), and its rate (and p_ee from them), while the
    env judges success, reward and limits on the true length d, which sits up to level * w(s) below
    (deploying) or above (retracting) that reading. Use it around an env whose backend is, or
    decorates, a :class:`HysteresisBackend`.

    Args:
        env: the env (a :class:`HysteresisBackend` in its ``unwrapped.backend``'s decorator chain).
    """

    def __init__(self, env: gym.Env[Any, Any]) -> None:
        super().__init__(env)
        backend = env.unwrapped.backend  # type: ignore[attr-defined]
        hysteresis = find_backend(backend, HysteresisBackend)
        if hysteresis is None:
            raise ValueError(f"EncoderSensing needs a HysteresisBackend, got {type(backend).__name__}")
        self.hysteresis = hysteresis

    def _encoder(self, obs: NDArray[np.float32]) -> NDArray[np.float32]:
        o = np.asarray(obs, dtype=np.float64).copy()
        q, qd = OBS_SLICES["q"], OBS_SLICES["qd"]
        motor = self.hysteresis.motor_state
        o[q.start + 2], o[qd.start + 2] = self.hysteresis.calibrated(float(motor[2]), float(motor[5]))
        o[OBS_SLICES["p_ee"]] = forward_kinematics(o[q])
        return o.astype(np.float32)

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None) -> tuple[Any, Any]:
        obs, info = self.env.reset(seed=seed, options=options)
        return self._encoder(obs), info

    def step(self, action: Any) -> tuple[Any, Any, bool, bool, dict[str, Any]]:
        obs, reward, terminated, truncated, info = self.env.step(action)
        return self._encoder(obs), reward, terminated, truncated, info
