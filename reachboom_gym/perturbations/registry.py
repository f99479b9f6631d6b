"""The perturbation catalogue: name -> what it does, what its level means, the default grid levels.

``make_env(name, level, seed)`` builds ``ReachBoom-v0`` (or another id) with the perturbation applied,
as a backend decorator passed through the env's ``backend=`` argument and/or Gymnasium wrappers, all
under a :class:`~reachboom_gym.perturbations.wrappers.PerturbationSeeder`. Level 0 is always the
nominal plant: no decorator and no wrapper but the seeder, so the env behaves exactly as
``gym.make(env_id)``.

Two grids per perturbation. ``Perturbation.levels`` is the default study's *envelope*: levels tied to
a hardware fact (the XL430's encoder and speed, the prototype's measured hysteresis, the bus latency,
the Mars and Moon presets) or to what the actuator limits can physically reject, each explained in
``level_meaning``. ``Perturbation.stress_levels`` are the *breaking-point* levels beyond it, run and
reported by the study next to the envelope (so a level that left the envelope is still measured, and
``envelope_note`` says why it left). Levels are not chosen to make any policy look good.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import gymnasium as gym

from reachboom_gym.backends.base import Backend
from reachboom_gym.backends.sim import SimBackend
from reachboom_gym.config import EnvConfig
from reachboom_gym.perturbations.backends import (
    ComputedTorqueBackend,
    DelayBackend,
    DeployRateBackend,
    FrictionBackend,
    ParameterMismatchBackend,
    PushBackend,
)
from reachboom_gym.perturbations.hysteresis import EncoderSensing, HysteresisBackend
from reachboom_gym.perturbations.wrappers import (
    ENCODER_RESOLUTION_Q,
    ENCODER_RESOLUTION_QD,
    EncoderQuantization,
    PerturbationSeeder,
    SensorNoise,
)

BackendBuilder = Callable[[float, EnvConfig], Backend]
WrapperBuilder = Callable[[float, EnvConfig, gym.Env[Any, Any]], gym.Env[Any, Any]]


@dataclass(frozen=True)
class Perturbation:
    """One kind of perturbation.

    Attributes:
        name: registry key.
        summary: one line for tables.
        level_meaning: what the level is, with its unit.
        levels: the default grid's levels, the envelope (all nonzero; level 0 is the shared nominal
            cell).
        level_range: accepted [min, max] of the level.
        integer: the level must be an integer.
        backend: builds the plant for (level > 0, config), or None.
        wrapper: wraps the env for (level > 0, config, env), or None.
        stress_levels: the breaking-point levels beyond the envelope.
        envelope_note: why the envelope ends where it does (and what the stress levels are).
    """

    name: str
    summary: str
    level_meaning: str
    levels: tuple[float, ...]
    level_range: tuple[float, float]
    integer: bool = False
    backend: BackendBuilder | None = None
    wrapper: WrapperBuilder | None = None
    stress_levels: tuple[float, ...] = ()
    envelope_note: str = ""

    def check_level(self, level: float) -> float:
        """``level`` as a float, or ``ValueError`` naming the accepted range."""
        lv = float(level)
        lo, hi = self.level_range
        if not (math.isfinite(lv) and lo <= lv <= hi) or (self.integer and lv != int(lv)):
            kind = "an integer" if self.integer else "a number"
            raise ValueError(
                f"{self.name} level must be {kind} in [{lo}, {hi}] ({self.level_meaning}), got {level!r}"
            )
        return lv


def _sim(config: EnvConfig) -> SimBackend:
    return SimBackend(config.params, config.dynamics, config.dt, config.substeps)


def _torque_plant(level: float, config: EnvConfig) -> Backend:
    p = config.params
    s = 1.0 - level
    belief = p.replace(boom_density=p.boom_density * s, ee_mass=p.ee_mass * s, gravity=p.gravity * s)
    return ComputedTorqueBackend(p, belief, config.dt)


def _param_mismatch(level: float, config: EnvConfig) -> Backend:
    return ParameterMismatchBackend(level, config.params, dt=config.dt)


def _gravity_mismatch(level: float, config: EnvConfig) -> Backend:
    p = config.params
    return ComputedTorqueBackend(p.replace(gravity=p.gravity * (1.0 + level)), p, config.dt)


def _friction(level: float, config: EnvConfig) -> Backend:
    u = config.u_max_array
    qd = config.params.qd_max
    return FrictionBackend(
        _sim(config), viscous=[level * a / v for a, v in zip(u, qd, strict=True)], coulomb=level * u
    )


def _delay(level: float, config: EnvConfig) -> Backend:
    return DelayBackend(_sim(config), int(level))


def _deploy_rate(level: float, config: EnvConfig) -> Backend:
    return DeployRateBackend(_sim(config), config.params.qd_max[2] / level)


def _hysteresis(level: float, config: EnvConfig) -> Backend:
    return HysteresisBackend(_sim(config), level, (config.params.d_min, config.params.d_max))


def _push(level: float, config: EnvConfig) -> Backend:
    return PushBackend(_sim(config), level, config.params)


def _encoder(level: float, config: EnvConfig, env: gym.Env[Any, Any]) -> gym.Env[Any, Any]:
    return EncoderSensing(env)


def _noise(level: float, config: EnvConfig, env: gym.Env[Any, Any]) -> gym.Env[Any, Any]:
    return SensorNoise(env, sigma_q=level, sigma_qd=10.0 * level)


def _quantize(level: float, config: EnvConfig, env: gym.Env[Any, Any]) -> gym.Env[Any, Any]:
    return EncoderQuantization(
        env, [level * r for r in ENCODER_RESOLUTION_Q], [level * r for r in ENCODER_RESOLUTION_QD]
    )


PERTURBATIONS: dict[str, Perturbation] = {
    p.name: p
    for p in (
        Perturbation(
            "plant_model",
            "accel commands on the lagrangian torque plant (computed-torque inner loop, model error)",
            "inner-loop model error: the 100 Hz computed-torque loop (bandwidth 20 rad/s, XL430 torque "
            "limits) compensates with lambda, m_ee and g scaled by (1 - level); any level > 0 swaps the "
            "accel plant for the lagrangian one under the env's gravity (the study: Mars)",
            (0.1, 0.25, 0.5),
            (0.0, 0.99),
            backend=_torque_plant,
            stress_levels=(0.75, 0.9),
            envelope_note="up to a 50 % error of every inner-loop parameter; 75 and 90 % are stress levels",
        ),
        Perturbation(
            "param_mismatch",
            "boom density and end-effector mass off by +-level on the torque plant",
            "relative error of lambda and m_ee (sign drawn per episode, each parameter), on the "
            "computed-torque plant whose inner loop keeps the nominal values",
            (0.1, 0.2, 0.3),
            (0.0, 0.99),
            backend=_param_mismatch,
            stress_levels=(0.5, 0.7),
            envelope_note="the issue's +-30 %; 50 and 70 % are stress levels",
        ),
        Perturbation(
            "gravity_mismatch",
            "the inner loop compensates the env's gravity preset; the plant's is (1 + level) times it",
            "g_plant / g_model - 1 on the torque plant. With the study's Mars model: -0.565 = a Moon "
            "plant, -1 = zero-g, +0.3 = a gravity load 30 % above the model's (the same +30 % as "
            "param_mismatch's mass error), +1.636 = an Earth plant (a Mars-tuned boom in an Earth lab)",
            (-1.0, -0.565, 0.3),
            (-1.0, 3.0),
            backend=_gravity_mismatch,
            stress_levels=(1.0, 1.636),
            envelope_note="an Earth plant (+1.636, in the envelope until this study) left it: the XL430s "
            "cannot hold the goal at rest for 4 of the 20 suite goals there (|G(q_goal)| above the stall "
            "torque, episode_bounds), so no policy can reach 95 %; it stays as a stress level with 2x "
            "Mars (+1.0)",
        ),
        Perturbation(
            "friction",
            "viscous + Coulomb joint friction",
            "fraction of the actuator limit: Coulomb friction level * u_max and viscous friction that "
            "costs another level * u_max at the joint speed limit",
            (0.1, 0.25, 0.5),
            (0.0, 1.0),
            backend=_friction,
            stress_levels=(0.75, 0.9),
            envelope_note="up to half the actuator limit lost to Coulomb friction; 0.75 and 0.9 are "
            "stress levels (at 1 a joint at rest can never move)",
        ),
        Perturbation(
            "sensor_noise",
            "Gaussian noise on the measured q and qd",
            "noise std on q in rad / m (sigma_qd = 10 * level in rad/s / m/s): 0.001 = encoder-grade, "
            "0.01 = 1 cm / 10 mrad (vision-grade)",
            (0.001, 0.003, 0.01),
            (0.0, 0.1),
            wrapper=_noise,
            stress_levels=(0.03, 0.1),
            envelope_note="up to a vision-grade joint estimate; 3 and 10 cm / mrad are stress levels",
        ),
        Perturbation(
            "quantization",
            "encoder quantization of the measured q and qd",
            "resolution as a multiple of the XL430's (4096 ticks/turn, 0.229 rpm; boom through the "
            "0.169 m/turn deployer): 1 = the hardware, 4 = a 1024-tick encoder (and 0.92 rpm rate steps)",
            (1.0, 2.0, 4.0),
            (0.0, 1000.0),
            wrapper=_quantize,
            stress_levels=(8.0, 16.0),
            envelope_note="up to a 1024-tick encoder; 512- and 256-tick encoders are stress levels",
        ),
        Perturbation(
            "delay",
            "actuation delay",
            "delay in control periods (0.1 s each); the Dynamixel bus's read-compute-write cycle takes "
            "a few tens of ms, so 1 period covers the hardware and 3 is a slow (e.g. relayed) link",
            (1.0, 2.0, 3.0),
            (0.0, 50.0),
            integer=True,
            backend=_delay,
            stress_levels=(5.0, 8.0),
            envelope_note="up to 0.3 s; 0.5 and 0.8 s are stress levels",
        ),
        Perturbation(
            "deploy_rate",
            "boom deploy/retract speed saturation",
            "cap = 0.17 m/s / level (the XL430 deployer's no-load speed, paper Fig. 10, at level 1; "
            "half of it at level 2); level 0 = no cap",
            (1.0, 1.5, 2.0),
            (0.0, 100.0),
            backend=_deploy_rate,
            stress_levels=(3.0, 4.0),
            envelope_note="down to half the no-load speed (a loaded deployer); a third and a quarter "
            "are stress levels",
        ),
        Perturbation(
            "hysteresis",
            "extend/retract hysteresis of the boom length (fitted to the prototype's curves)",
            "scale of the measured hysteresis band (1 = the prototype: up to ~9 cm between extending "
            "and retracting at the same motor position)",
            (0.25, 0.5, 1.0),
            (0.0, 5.0),
            backend=_hysteresis,
            stress_levels=(2.0, 3.0),
            envelope_note="up to the measured prototype (level 1); twice its band (2, in the envelope "
            "until this study) and three times are extrapolations beyond any measurement, now stress "
            "levels",
        ),
        Perturbation(
            "hysteresis_encoder",
            "the same hysteresis, but the boom length is measured by the deployer's encoder (as on hardware)",
            "as for hysteresis; the policy reads the length through the band's centre curve (the best "
            "direction-blind calibration) while success is judged at the tip: a +-half-band reading error",
            (0.25, 0.5, 1.0),
            (0.0, 5.0),
            backend=_hysteresis,
            wrapper=_encoder,
            stress_levels=(2.0, 3.0),
            envelope_note="as for hysteresis (level 2 was in the envelope until this study). The "
            "reading error is up to the band's half-width: 3.1-4.3 cm over 78 % of the stroke at level 1, "
            "twice that at 2, against the 3 cm success radius; a constant offset on a measured position is "
            "unobservable from that measurement (policies.estimation), so only a tip or length sensor or a "
            "direction-aware calibration can remove it, not a state estimator",
        ),
        Perturbation(
            "push",
            "an impulse on the end effector once per episode (random time in 1-5 s, random direction)",
            "impulse in N*s (0.012 N*s is a 0.12 N shove for 0.1 s; the worst direction gives a gimbal "
            "up to 18.1 rad/s per N*s, near d3 = 0.22 m where the boom is a long lever but still light "
            "against the motors' armature: 0.22 rad/s at 0.012 N*s, which brakes to rest in 0.32 rad at "
            "0.075 rad/s^2)",
            (0.003, 0.006, 0.012),
            (0.0, 1.0),
            backend=_push,
            stress_levels=(0.03, 0.1, 0.3),
            envelope_note="the envelope ends below brakeable_impulse (perturbations.bounds): 0.0130 N*s "
            "is the largest impulse, of any direction, that the moderate limits brake from rest at any "
            "goal of the default goal region before the nearest joint stop (theta2's: the region ends "
            "0.37 rad from -pi/2; the rate jump maximized over the whole stroke). 0.03 N*s (in the "
            "envelope until this study) and 0.1 N*s (before that) exceed it: at 0.03 N*s a push can "
            "leave theta2 at -0.58 rad/s toward its stop, 2.2 rad of braking at the limit, and in 2 of "
            "20 episodes it must leave its range whatever the policy (episode_bounds)",
        ),
    )
}


def perturbation_names() -> list[str]:
    """Names of the registered perturbations, in catalogue order."""
    return list(PERTURBATIONS)


def get_perturbation(name: str) -> Perturbation:
    """The perturbation ``name`` (``ValueError`` lists the accepted names)."""
    try:
        return PERTURBATIONS[name]
    except KeyError:
        raise ValueError(
            f"unknown perturbation {name!r}; accepted: {perturbation_names()} or 'nominal'"
        ) from None


def make_env(
    name: str, level: float, seed: int = 0, env_id: str = "ReachBoom-v0", **env_kwargs: Any
) -> gym.Env[Any, Any]:
    """``gym.make(env_id, **env_kwargs)`` with perturbation ``name`` at ``level`` (seeded by ``seed``).

    ``name="nominal"`` (level 0) and any level 0 give the unperturbed env (under the seeder).

    Raises:
        ValueError: unknown name, level out of range, a ``backend`` in ``env_kwargs`` (the perturbation
            owns the plant), or a plant perturbation on a model it does not act on.
    """
    import reachboom_gym  # noqa: F401  (registers the envs)

    if name == "nominal":
        if float(level) != 0.0:
            raise ValueError(f"the nominal cell has level 0, got {level!r}")
        pert, lv = None, 0.0
    else:
        pert = get_perturbation(name)
        lv = pert.check_level(level)
    if "backend" in env_kwargs and pert is not None and pert.backend is not None and lv != 0:
        raise ValueError(f"perturbation {name!r} builds the plant; do not pass backend=")
    parts: list[Any] = []
    kwargs = dict(env_kwargs)
    if pert is not None and lv != 0 and pert.backend is not None:
        build = pert.backend

        def factory(config: EnvConfig) -> Backend:
            b = build(lv, config)
            parts.append(b)
            return b

        kwargs["backend"] = factory
    env: gym.Env[Any, Any] = gym.make(env_id, **kwargs)
    if pert is not None and lv != 0 and pert.wrapper is not None:
        env = pert.wrapper(lv, env.unwrapped.config, env)  # type: ignore[attr-defined]
        if callable(getattr(env, "reseed", None)):
            parts.append(env)
    return PerturbationSeeder(env, parts, seed, {"name": name, "level": lv})
