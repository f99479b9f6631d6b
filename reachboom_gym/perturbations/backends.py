"""Plant-side perturbations as backend decorators: a ``Backend`` that wraps another ``Backend``.

Each class here is passed to the env through its ``backend=`` argument (an instance, or a factory
``f(config) -> Backend``). The env never knows: it sends its (clipped) command and reads the state the
decorated plant reports. Every decorator keeps the wrapped backend's ``dt`` and ``model``, and the
ones with random parts draw from a ``numpy.random.Generator`` that :meth:`BackendDecorator.reseed`
replaces (the study reseeds each episode from its reset seed, so every policy meets the same push,
the same parameter draw, ...).

The decorators that act on the *acceleration* plant (``model == "accel"``) change the acceleration the
double integrator actually receives (friction, the deployer's speed cap) or the state it reports
(hysteresis, push). :class:`ComputedTorqueBackend` is different: it is an ``accel`` backend whose plant
is the ``lagrangian`` torque model with gravity, reached through a torque-limited computed-torque inner
loop, so "plan with ``accel``, run on a torque plant" needs no change to the env or the policies.
"""

from __future__ import annotations

import math
from collections import deque
from typing import Any, TypeVar

import numpy as np
from numpy.typing import ArrayLike

from reachboom_gym.backends.base import Backend, FloatArray
from reachboom_gym.model import BoomParams, discrete_step, jacobian, mass_diagonal
from reachboom_gym.model.plant import check_plant, limit_floats
from reachboom_gym.model.scalar import qdd_terms, torque_constants


def _triple(name: str, value: ArrayLike, minimum: float = 0.0) -> tuple[float, float, float]:
    arr = np.broadcast_to(np.asarray(value, dtype=float), (3,))
    if not np.all(np.isfinite(arr)) or np.any(arr < minimum):
        raise ValueError(f"{name} must be a number or 3 numbers, finite and >= {minimum}, got {value!r}")
    return (float(arr[0]), float(arr[1]), float(arr[2]))


class BackendDecorator(Backend):
    """A backend that forwards to ``inner`` (subclasses change what passes through).

    Args:
        inner: the wrapped backend (its ``dt``, ``model`` and ``num_envs`` are this one's).
    """

    def __init__(self, inner: Backend) -> None:
        if not isinstance(inner, Backend):
            raise ValueError(f"inner must be a reachboom_gym Backend, got {inner!r}")
        if int(getattr(inner, "num_envs", 1)) != 1:
            raise ValueError(f"perturbation backends run one plant; inner.num_envs = {inner.num_envs}")
        self.inner = inner
        self.dt = float(inner.dt)
        self.model = inner.model
        self.num_envs = 1
        self.rng = np.random.default_rng(0)
        self._x: FloatArray = np.zeros(6)

    def reseed(self, seed: int | np.random.SeedSequence | None) -> None:
        """Replace the random generator (and the inner backend's, if it has one, with a spawned child
        seed: reseeding the outermost decorator of a chain reseeds the whole chain)."""
        ss = seed if isinstance(seed, np.random.SeedSequence) else np.random.SeedSequence(seed)
        mine, child = ss.spawn(2)
        self.rng = np.random.default_rng(mine)
        inner_reseed = getattr(self.inner, "reseed", None)
        if callable(inner_reseed):
            inner_reseed(child)

    def reset(self, x0: FloatArray) -> FloatArray:
        self._x = np.asarray(self.inner.reset(x0), dtype=float)
        return self._x.copy()

    def step(self, u: FloatArray) -> tuple[FloatArray, dict[str, Any]]:
        x, info = self.inner.step(np.asarray(u, dtype=float))
        self._x = np.asarray(x, dtype=float)
        return self._x.copy(), info

    def close(self) -> None:
        self.inner.close()


B = TypeVar("B", bound=Backend)


def find_backend(backend: Backend, kind: type[B]) -> B | None:
    """The first backend of type ``kind`` in the decorator chain from ``backend`` inward (following
    ``.inner``), or None."""
    b: Any = backend
    while b is not None:
        if isinstance(b, kind):
            return b
        b = getattr(b, "inner", None)
    return None


def _require_accel(backend: Backend, who: str) -> None:
    if backend.model != "accel":
        raise ValueError(
            f"{who} acts on the acceleration plant; inner.model must be 'accel', got {backend.model!r}"
        )


# ------------------------------------------------------------------------------------ torque plant
class ComputedTorqueBackend(Backend):
    """An ``accel`` backend whose plant is the ``lagrangian`` torque model (gravity, Coriolis, armature).

    The commanded joint accelerations a (rad/s^2, rad/s^2, m/s^2) reach the torque plant through a
    computed-torque inner loop running ``inner_steps`` times per control period (100 Hz by default, the
    rate a Dynamixel bus sustains). The loop tracks a reference that integrates the commands,
    q_ref'' = a (persistent across periods, reset with the plant), with

        tau = M_hat(q) (a + Kp (q_ref - q) + Kd (qd_ref - qd)) + C_hat(q, qd) qd + G_hat(q),

    Kp = omega^2, Kd = 2 omega, clipped to the plant's torque limits and held over each inner step
    (RK4). ``M_hat, C_hat, G_hat`` come from ``model_params`` (the inner loop's belief), the plant from
    ``plant_params``. With equal parameters and no saturation the boom follows the commands closely (the
    only error is the zero-order hold of the inner loop); a wrong model leaves a tracking offset of about
    (G - G_hat) / (M_hat Kp); saturation leaves what the torque limit cannot deliver. The reference is
    dragged along when the tracking error exceeds ``max_tracking_error`` (anti-windup).

    ``plant="motor"`` makes it move as the motors can, as the env's motor plant does: after every inner
    step the joint rates are clipped to the motors' no-load speeds (:func:`qd_saturation`) and the
    joint stops are hard stops (position clamped to [q_min, q_max], the rate into the stop zeroed);
    the step's info then carries ``contact``, int8 (3,): -1 / +1 where a joint was held at its lower /
    upper stop during the period, else 0. ``"ideal"`` (the paper's §5 plant) does neither.

    Args:
        plant_params: parameters of the plant (gravity included).
        model_params: parameters the inner loop compensates with (None: ``plant_params``).
        dt: control period, s.
        inner_steps: inner-loop steps per control period (>= 1).
        omega: inner-loop bandwidth, rad/s (Kp = omega^2, Kd = 2 omega).
        torque_max: torque/force limits (N*m, N*m, N); None: ``plant_params.torque_max``.
        max_tracking_error: bound on |q_ref - q| (rad, rad, m).
        plant: ``"ideal"`` or ``"motor"`` (speed saturation and hard stops, see above).
    """

    def __init__(
        self,
        plant_params: BoomParams | None = None,
        model_params: BoomParams | None = None,
        dt: float = 0.1,
        inner_steps: int = 10,
        omega: float = 20.0,
        torque_max: ArrayLike | None = None,
        max_tracking_error: ArrayLike = (0.05, 0.05, 0.05),
        plant: str = "motor",
    ) -> None:
        check_plant(plant)
        if not (math.isfinite(dt) and dt > 0):
            raise ValueError(f"dt must be > 0 s, got {dt!r}")
        if int(inner_steps) != inner_steps or inner_steps < 1:
            raise ValueError(f"inner_steps must be an integer >= 1, got {inner_steps!r}")
        if not (math.isfinite(omega) and omega > 0):
            raise ValueError(f"omega must be finite and > 0 rad/s, got {omega!r}")
        self.model = "accel"
        self.num_envs = 1
        self.dt = float(dt)
        self.inner_steps = int(inner_steps)
        self.omega = float(omega)
        self.plant_params = plant_params or BoomParams()
        self.model_params = model_params or self.plant_params
        tm = self.plant_params.torque_max if torque_max is None else torque_max
        self.torque_max = _triple("torque_max", tm, minimum=1e-12)
        self.max_tracking_error = _triple("max_tracking_error", max_tracking_error, minimum=1e-12)
        self.plant = plant
        self.rng = np.random.default_rng(0)
        self._set_models()
        self._x = [0.0] * 6
        self._ref = [0.0] * 6

    def _set_models(self) -> None:
        self._belief = torque_constants(self.model_params, "lagrangian")
        p = self.plant_params
        self._stops = (p.q_min, p.q_max, p.qd_saturation)  # float triples (BoomParams validates them)

    def reseed(self, seed: int | np.random.SeedSequence | None) -> None:
        """Replace the random generator (used by subclasses that draw the plant per episode)."""
        self.rng = np.random.default_rng(seed)

    @property
    def state(self) -> FloatArray:
        """Plant state (6,) [rad, rad, m, rad/s, rad/s, m/s]."""
        return np.array(self._x)

    def reset(self, x0: FloatArray) -> FloatArray:
        x = np.asarray(x0, dtype=float)
        if x.shape != (6,) or not np.all(np.isfinite(x)):
            raise ValueError(f"x0 must be one finite state (6,), got shape {x.shape}")
        self._x = x.tolist()
        self._ref = x.tolist()
        return x.copy()

    def step(self, u: FloatArray) -> tuple[FloatArray, dict[str, Any]]:
        a = [float(v) for v in np.asarray(u, dtype=float).reshape(3)]
        h = self.dt / self.inner_steps
        kp, kd = self.omega * self.omega, 2.0 * self.omega
        tmax, emax = self.torque_max, self.max_tracking_error
        x, ref = self._x, self._ref
        saturated = 0
        peak = [0.0, 0.0, 0.0]
        motor = self.plant == "motor"
        contact = [0, 0, 0]
        for _ in range(self.inner_steps):
            t1, t2, d3, w1, w2, w3 = x
            # the belief's M diagonal and r = -(C qd + G)
            m0, m1, m2, r0, r1, r2 = qdd_terms(t1, t2, d3, w1, w2, w3, 0.0, 0.0, 0.0, self._belief)
            tau = []
            for j, (mj, bj) in enumerate(((m0, -r0), (m1, -r1), (m2, -r2))):
                e = ref[j] - x[j]
                if e > emax[j] or e < -emax[j]:  # anti-windup: drag the reference along
                    ref[j] = x[j] + (emax[j] if e > 0 else -emax[j])
                    e = ref[j] - x[j]
                t = mj * (a[j] + kp * e + kd * (ref[3 + j] - x[3 + j])) + bj
                if t > tmax[j] or t < -tmax[j]:
                    t = tmax[j] if t > 0 else -tmax[j]
                    saturated += 1
                peak[j] = max(peak[j], abs(t))
                tau.append(t)
            x = discrete_step(x, tau, h, self.plant_params, "lagrangian").tolist()
            if motor:
                limit_floats(x, *self._stops, contact)
            for j in range(3):  # the reference integrates the command exactly over the inner step
                ref[j] += h * ref[3 + j] + 0.5 * h * h * a[j]
                ref[3 + j] += h * a[j]
        self._x = x
        info: dict[str, Any] = {"torque_peak": peak, "torque_saturated_steps": saturated}
        if motor:
            info["contact"] = np.array(contact, dtype=np.int8)
        return np.array(x), info


class ParameterMismatchBackend(ComputedTorqueBackend):
    """:class:`ComputedTorqueBackend` whose plant's boom density and end-effector mass are off.

    Each ``reset`` draws a sign s_i = +-1 per parameter from the generator and runs the plant with
    lambda (1 + s_1 * fraction) and m_ee (1 + s_2 * fraction), while the inner loop keeps the nominal
    values (the planner's and the env's). :meth:`reseed` makes the draws reproducible per episode.

    Args:
        fraction: relative parameter error (0 <= fraction < 1).
        nominal: the nominal parameters (the inner loop's model).
        **kwargs: the other :class:`ComputedTorqueBackend` arguments.
    """

    def __init__(self, fraction: float, nominal: BoomParams | None = None, **kwargs: Any) -> None:
        if not (math.isfinite(fraction) and 0.0 <= fraction < 1.0):
            raise ValueError(f"fraction must be in [0, 1), got {fraction!r}")
        self.fraction = float(fraction)
        self.nominal = nominal or BoomParams()
        self.signs = (1.0, 1.0)
        super().__init__(plant_params=self.nominal, model_params=self.nominal, **kwargs)

    def _draw(self) -> None:
        s = self.rng.choice((-1.0, 1.0), size=2)
        self.signs = (float(s[0]), float(s[1]))
        f = self.fraction
        self.plant_params = self.nominal.replace(
            boom_density=self.nominal.boom_density * (1.0 + self.signs[0] * f),
            ee_mass=self.nominal.ee_mass * (1.0 + self.signs[1] * f),
        )
        self._set_models()

    def reset(self, x0: FloatArray) -> FloatArray:
        self._draw()
        return super().reset(x0)


# ----------------------------------------------------------------------------- acceleration plant
class FrictionBackend(BackendDecorator):
    """Viscous and Coulomb joint friction on the acceleration plant.

    The plant receives a - b qd - c sign(qd) per joint (b in 1/s, c in the action's units, i.e. friction
    expressed as the acceleration it costs), evaluated at the start of the period and held over it. A
    joint at rest stays at rest while |a| <= c (stiction) and otherwise starts against c; a moving joint
    whose friction would reverse it within the period is brought exactly to rest instead (Coulomb
    friction stops, it does not push back).

    Args:
        inner: an ``accel`` backend.
        viscous: b (3,), 1/s.
        coulomb: c (3,), rad/s^2, rad/s^2, m/s^2.
    """

    def __init__(self, inner: Backend, viscous: ArrayLike, coulomb: ArrayLike) -> None:
        super().__init__(inner)
        _require_accel(inner, "FrictionBackend")
        self.viscous = _triple("viscous", viscous)
        self.coulomb = _triple("coulomb", coulomb)

    def effective(self, u: ArrayLike, qd: ArrayLike) -> FloatArray:
        """The acceleration (3,) the plant receives for command u (3,) at joint rates qd (3,)."""
        out = np.zeros(3)
        dt = self.dt
        ua, va = np.asarray(u, dtype=float).reshape(3), np.asarray(qd, dtype=float).reshape(3)
        for j in range(3):
            a, v, c, b = float(ua[j]), float(va[j]), self.coulomb[j], self.viscous[j]
            if abs(v) < 1e-9:
                out[j] = 0.0 if abs(a) <= c else a - math.copysign(c, a)
                continue
            eff = a - b * v - math.copysign(c, v)
            if (v + eff * dt) * v < 0.0 and abs(a) <= c:
                eff = -v / dt  # stops within the period and sticks
            out[j] = eff
        return out

    def step(self, u: FloatArray) -> tuple[FloatArray, dict[str, Any]]:
        eff = self.effective(np.asarray(u, dtype=float), self._x[3:])
        x, info = super().step(eff)
        return x, {**info, "friction_accel": (np.asarray(u, dtype=float) - eff).tolist()}


class DelayBackend(BackendDecorator):
    """Actuation delay: the plant receives the command of ``steps`` periods ago (zeros at first).

    Args:
        inner: any backend.
        steps: delay in control periods (>= 0; 0 forwards unchanged).
    """

    def __init__(self, inner: Backend, steps: int) -> None:
        super().__init__(inner)
        if int(steps) != steps or steps < 0:
            raise ValueError(f"delay steps must be an integer >= 0, got {steps!r}")
        self.steps = int(steps)
        self._queue: deque[FloatArray] = deque()

    def reset(self, x0: FloatArray) -> FloatArray:
        self._queue = deque(np.zeros(3) for _ in range(self.steps))
        return super().reset(x0)

    def step(self, u: FloatArray) -> tuple[FloatArray, dict[str, Any]]:
        self._queue.append(np.array(u, dtype=float))
        x, info = super().step(self._queue.popleft())
        return x, {**info, "delay_steps": self.steps}


class DeployRateBackend(BackendDecorator):
    """Boom deploy-rate saturation: |d3_dot| never exceeds ``v_max`` (paper Fig. 10: 0.17 m/s).

    The deployer motor cannot spin faster than its no-load speed, so the boom acceleration the plant
    receives is limited to keep |d3_dot| <= v_max at the end of each period:
    a_eff = clip(a, (-v_max - v) / dt, (v_max - v) / dt). The gimbals pass through.

    Args:
        inner: an ``accel`` backend.
        v_max: the deploy/retract speed cap, m/s.
    """

    def __init__(self, inner: Backend, v_max: float) -> None:
        super().__init__(inner)
        _require_accel(inner, "DeployRateBackend")
        if not (math.isfinite(v_max) and v_max > 0):
            raise ValueError(f"v_max must be finite and > 0 m/s, got {v_max!r}")
        self.v_max = float(v_max)

    def step(self, u: FloatArray) -> tuple[FloatArray, dict[str, Any]]:
        a = np.array(u, dtype=float)
        v = float(self._x[5])
        lo, hi = (-self.v_max - v) / self.dt, (self.v_max - v) / self.dt
        limited = not (lo <= a[2] <= hi)
        a[2] = min(max(a[2], lo), hi)
        x, info = super().step(a)
        return x, {**info, "deploy_rate_limited": limited}


class PushBackend(BackendDecorator):
    """An external push: an impulse on the end effector at a random time of each episode.

    At step k (drawn uniformly from ``window`` seconds) an impulse of ``impulse`` N*s in a uniformly
    random direction hits the end effector; the joint rates jump by M(q)^-1 J(q)^T p (the rigid-body
    impulse law with the ``lagrangian`` model's mass matrix of ``params``, armature included). The jump
    is applied by resetting the inner backend to the new state, so the inner backend must be a
    simulator.

    Args:
        inner: a simulator backend (any model).
        impulse: |p|, N*s.
        params: boom parameters for M(q).
        window: (earliest, latest) push time, s.
    """

    def __init__(
        self,
        inner: Backend,
        impulse: float,
        params: BoomParams | None = None,
        window: tuple[float, float] = (1.0, 5.0),
    ) -> None:
        super().__init__(inner)
        if not (math.isfinite(impulse) and impulse >= 0):
            raise ValueError(f"impulse must be finite and >= 0 N*s, got {impulse!r}")
        lo, hi = float(window[0]), float(window[1])
        if not (0.0 <= lo <= hi and math.isfinite(hi)):
            raise ValueError(
                f"window must be (earliest, latest) s with 0 <= earliest <= latest, got {window!r}"
            )
        self.impulse = float(impulse)
        self.params = params or BoomParams()
        self.window = (lo, hi)
        self.push_step = -1
        self.direction = np.zeros(3)
        self._k = 0

    def _draw(self) -> None:
        k0, k1 = (max(1, int(round(t / self.dt))) for t in self.window)
        self.push_step = int(self.rng.integers(k0, k1 + 1))
        d = self.rng.normal(size=3)
        self.direction = d / np.linalg.norm(d)

    def reset(self, x0: FloatArray) -> FloatArray:
        self._k = 0
        self._draw()
        return super().reset(x0)

    def jump(self, x: FloatArray, p: FloatArray) -> FloatArray:
        """Joint-rate jump (3,) of impulse p (3,) N*s at the end effector in state x (6,)."""
        return np.asarray(jacobian(x[:3]).T @ p / mass_diagonal(x[:3], self.params, "lagrangian"))

    def step(self, u: FloatArray) -> tuple[FloatArray, dict[str, Any]]:
        x, info = super().step(u)
        self._k += 1
        if self._k == self.push_step and self.impulse > 0:
            x = x.copy()
            x[3:] += self.jump(x, self.impulse * self.direction)
            self._x = np.asarray(self.inner.reset(x), dtype=float)
            return self._x.copy(), {**info, "push": (self.impulse * self.direction).tolist()}
        return x, info
