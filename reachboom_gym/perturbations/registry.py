"""The perturbation catalogue: name -> what it does, what its level means, the default grid levels.

``make_env(name, level, seed)`` builds ``ReachBoom-v0`` (or another id) with the perturbation applied;
``make_env([(name, level), ...], seed=seed)`` composes several. Plant-side parts are backends: a
``plant`` stage perturbation replaces the simulated plant, the others decorate the backend beneath
them (the env's own simulator or any ``backend=`` given, hardware included), stacked in the physical
order of :data:`PLANT_STAGES` whatever the order they were listed in; sensor-side parts are Gymnasium
observation wrappers outside the env, in the order of :data:`SENSOR_STAGES`; all under a
:class:`~reachboom_gym.perturbations.wrappers.PerturbationSeeder`. Level 0 is always the nominal
plant: no decorator and no wrapper but the seeder, so the env behaves exactly as ``gym.make(env_id)``.
:func:`parse_perturbations` reads the command line's ``delay=2,sensor_noise=0.003``.

Two grids per perturbation. ``Perturbation.levels`` is the default study's *envelope*: levels tied to
a hardware fact (the XL430's encoder and speed, the prototype's measured hysteresis, the bus latency,
the Mars and Moon presets) or to what the actuator limits can physically reject, each explained in
``level_meaning``. ``Perturbation.stress_levels`` are the *breaking-point* levels beyond it, run and
reported by the study next to the envelope (so a level that left the envelope is still measured, and
``envelope_note`` says why it left). Levels are not chosen to make any policy look good.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import gymnasium as gym

from reachboom_gym.backends.base import Backend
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

PlantBuilder = Callable[[float, EnvConfig], Backend]
DecoratorBuilder = Callable[[float, EnvConfig, Backend], Backend]
WrapperBuilder = Callable[[float, EnvConfig, gym.Env[Any, Any]], gym.Env[Any, Any]]

#: Where each perturbation acts, from the plant outward: a composed env applies its backend parts in
#: this order, innermost first, whatever order they were given in, and takes at most one per stage.
#: ``plant``: the simulated plant itself is replaced (the torque plant behind a computed-torque loop);
#: ``motor``: the deployer's speed cap; ``friction``: joint friction, on the motor side; ``push``: an
#: impulse on the end effector (it resets the plant beneath it to the pushed state, so it sits below the
#: stateful parts); ``boom``: the extend/retract hysteresis between the deployer and the tip; ``bus``:
#: the actuation delay, outermost (a command waits on the bus before anything acts on it).
PLANT_STAGES: tuple[str, ...] = ("plant", "motor", "friction", "push", "boom", "bus")
#: The observation side, innermost first: the ``boom`` length read through the deployer's encoder,
#: measurement ``noise``, then the encoder's ``resolution`` (the reading the controller gets is digital).
SENSOR_STAGES: tuple[str, ...] = ("boom", "noise", "resolution")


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
        stage: where it acts (:data:`PLANT_STAGES`, :data:`SENSOR_STAGES`): the composition order, and
            two perturbations of one stage do not compose.
        integer: the level must be an integer.
        plant: builds the simulated plant for (level > 0, config), replacing the env's, or None.
        backend: decorates the backend beneath it for (level > 0, config, inner), or None.
        wrapper: wraps the env for (level > 0, config, env), or None.
        stress_levels: the breaking-point levels beyond the envelope.
        envelope_note: why the envelope ends where it does (and what the stress levels are).
    """

    name: str
    summary: str
    level_meaning: str
    levels: tuple[float, ...]
    level_range: tuple[float, float]
    stage: str
    integer: bool = False
    plant: PlantBuilder | None = None
    backend: DecoratorBuilder | None = None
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


def _plant_kind(config: EnvConfig) -> str:
    """The env's plant (``"motor"`` or ``"ideal"``)."""
    return str(config.plant)


def _torque_plant(level: float, config: EnvConfig) -> Backend:
    p = config.params
    s = 1.0 - level
    belief = p.replace(boom_density=p.boom_density * s, ee_mass=p.ee_mass * s, gravity=p.gravity * s)
    return ComputedTorqueBackend(p, belief, config.dt, plant=_plant_kind(config))


def _param_mismatch(level: float, config: EnvConfig) -> Backend:
    return ParameterMismatchBackend(level, config.params, dt=config.dt, plant=_plant_kind(config))


def _gravity_mismatch(level: float, config: EnvConfig) -> Backend:
    p = config.params
    return ComputedTorqueBackend(
        p.replace(gravity=p.gravity * (1.0 + level)), p, config.dt, plant=_plant_kind(config)
    )


def _friction(level: float, config: EnvConfig, inner: Backend) -> Backend:
    u = config.u_max_array
    qd = config.params.qd_max
    return FrictionBackend(
        inner, viscous=[level * a / v for a, v in zip(u, qd, strict=True)], coulomb=level * u
    )


def _delay(level: float, config: EnvConfig, inner: Backend) -> Backend:
    return DelayBackend(inner, int(level))


def _deploy_rate(level: float, config: EnvConfig, inner: Backend) -> Backend:
    return DeployRateBackend(inner, config.params.qd_max[2] / level)


def _hysteresis(level: float, config: EnvConfig, inner: Backend) -> Backend:
    return HysteresisBackend(inner, level, (config.params.d_min, config.params.d_max))


def _push(level: float, config: EnvConfig, inner: Backend) -> Backend:
    return PushBackend(inner, level, config.params)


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
            stage="plant",
            plant=_torque_plant,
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
            stage="plant",
            plant=_param_mismatch,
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
            stage="plant",
            plant=_gravity_mismatch,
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
            stage="friction",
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
            stage="noise",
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
            stage="resolution",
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
            stage="bus",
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
            stage="motor",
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
            stage="boom",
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
            stage="boom",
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
            stage="push",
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


#: A perturbation spec: one (name, level), or several to compose (``[("delay", 1), ("push", 0.01)]``).
Spec = str | Sequence[tuple[str, float]] | Mapping[str, float]


def resolve_perturbations(
    perturbations: Spec, level: float | None = None
) -> list[tuple[Perturbation, float]]:
    """The active parts of a spec, validated, in composition order (:data:`PLANT_STAGES`).

    Args:
        perturbations: a name (with ``level``), a sequence of (name, level) pairs or a mapping name ->
            level. ``"nominal"`` (level 0) and parts at level 0 are dropped.
        level: the level of a single ``name``; must be None otherwise.

    Raises:
        ValueError: an unknown name or an out-of-range level (the accepted ones named), a name given
            twice, two perturbations of one stage (e.g. two plant models), or a malformed spec.
    """
    if isinstance(perturbations, str):
        if level is None:
            raise ValueError(f"give the level of perturbation {perturbations!r}")
        pairs: list[tuple[str, float]] = [(perturbations, level)]
    else:
        if level is not None:
            raise ValueError(f"level={level!r} goes with a single name; a list carries its levels")
        items = perturbations.items() if isinstance(perturbations, Mapping) else perturbations
        try:
            pairs = [(str(n), lv) for n, lv in items]
        except (TypeError, ValueError):
            raise ValueError(
                f"perturbations must be a name, (name, level) pairs or a name -> level mapping, got "
                f"{perturbations!r}"
            ) from None
    seen: dict[str, str] = {}
    active: list[tuple[Perturbation, float]] = []
    for name, lv in pairs:
        if name in seen:
            raise ValueError(f"perturbation {name!r} is given twice")
        if name == "nominal":
            if float(lv) != 0.0:
                raise ValueError(f"the nominal cell has level 0, got {lv!r}")
            seen[name] = ""
            continue
        pert = get_perturbation(name)
        checked = pert.check_level(lv)
        other = next((n for n, st in seen.items() if st == pert.stage), None)
        if other is not None:
            raise ValueError(
                f"perturbations {other!r} and {name!r} both act at the {pert.stage!r} stage and do not "
                f"compose; give one of them"
            )
        seen[name] = pert.stage
        if checked != 0.0:
            active.append((pert, checked))
    order = {st: i for i, st in enumerate(PLANT_STAGES)}
    return sorted(active, key=lambda pl: order.get(pl[0].stage, len(order)))


def parse_perturbations(text: str) -> list[tuple[str, float]]:
    """``"delay=2,sensor_noise=0.003"`` -> ``[("delay", 2.0), ("sensor_noise", 0.003)]`` (validated).

    Raises:
        ValueError: a part that is not ``name=level`` (number), or what :func:`resolve_perturbations`
            refuses.
    """
    pairs: list[tuple[str, float]] = []
    for part in (p.strip() for p in text.split(",")):
        name, sep, value = part.partition("=")
        try:
            lv = float(value)
        except ValueError:
            lv = math.nan
        if not sep or not name.strip() or not math.isfinite(lv):
            raise ValueError(
                f"bad perturbation {part!r} in {text!r}: expected name=level[,name=level...] with names "
                f"from {perturbation_names()}"
            )
        pairs.append((name.strip(), lv))
    resolve_perturbations(pairs)
    return pairs


def format_perturbations(pairs: Sequence[tuple[str, float]]) -> str:
    """The spec string of (name, level) pairs, ``"delay=2,sensor_noise=0.003"`` (parses back)."""
    return ",".join(f"{n}={float(lv):g}" for n, lv in pairs)


def make_env(
    perturbations: Spec,
    level: float | None = None,
    seed: int = 0,
    env_id: str = "ReachBoom-v0",
    **env_kwargs: Any,
) -> gym.Env[Any, Any]:
    """``gym.make(env_id, **env_kwargs)`` with perturbations applied, their random parts seeded by ``seed``.

    ``make_env("delay", 2)`` applies one; ``make_env([("delay", 1), ("sensor_noise", 0.003),
    ("param_mismatch", 0.3)])`` composes several. Whatever their order in the list, the backend parts
    are stacked by stage (:data:`PLANT_STAGES`: the plant, then the deployer's cap, friction, the push,
    the hysteresis, the bus delay outermost) over the env's backend (the ``backend=`` given, or the
    simulator the env would build), and the observation wrappers by :data:`SENSOR_STAGES` outside the
    env. ``"nominal"`` (level 0) and any level 0 leave the env unperturbed (under the seeder).

    ``info["perturbation"]`` names it: ``{"name", "level"}`` for one perturbation, ``{"name": spec
    string, "parts": [{"name", "level"}, ...]}`` for several.

    Raises:
        ValueError: what :func:`resolve_perturbations` refuses; a ``plant`` stage perturbation (it
            replaces the plant with the simulated torque plant) with a ``backend``; a decorator on a
            backend whose model it does not act on.
    """
    import reachboom_gym  # noqa: F401  (registers the envs)
    from reachboom_gym.envs.task import make_backend

    parts = resolve_perturbations(perturbations, level)
    kwargs = dict(env_kwargs)
    given = kwargs.pop("backend", None)
    plant = [(p.name, p.plant, lv) for p, lv in parts if p.plant is not None]
    if plant and given is not None:
        raise ValueError(
            f"perturbation {plant[0][0]!r} replaces the plant with a simulated torque plant; it cannot "
            f"run over backend={given!r}"
        )
    decorators = [(p.backend, lv) for p, lv in parts if p.backend is not None]
    built: list[Backend] = []
    if plant or decorators:

        def factory(config: EnvConfig) -> Backend:
            b = plant[0][1](plant[0][2], config) if plant else make_backend(given, config)
            for decorate, lv in decorators:
                b = decorate(lv, config, b)
            built.append(b)
            return b

        kwargs["backend"] = factory
    elif given is not None:
        kwargs["backend"] = given
    env: gym.Env[Any, Any] = gym.make(env_id, **kwargs)
    seeded: list[Any] = [b for b in built[-1:] if callable(getattr(b, "reseed", None))]
    order = {st: i for i, st in enumerate(SENSOR_STAGES)}
    for p, lv in sorted(parts, key=lambda pl: order.get(pl[0].stage, -1)):
        if p.wrapper is not None:
            env = p.wrapper(lv, env.unwrapped.config, env)  # type: ignore[attr-defined]
            if callable(getattr(env, "reseed", None)):
                seeded.append(env)
    return PerturbationSeeder(env, seeded, seed, _description(perturbations, level, parts))


def _description(perturbations: Spec, level: float | None, parts: list[tuple[Perturbation, float]]) -> dict:
    """``info["perturbation"]`` of :func:`make_env`."""
    if isinstance(perturbations, str):
        return {"name": perturbations, "level": float(level) if level is not None else 0.0}
    if len(parts) == 1:
        return {"name": parts[0][0].name, "level": parts[0][1]}
    pairs = [(p.name, lv) for p, lv in parts]
    return {
        "name": format_perturbations(pairs) or "nominal",
        "parts": [{"name": n, "level": lv} for n, lv in pairs],
    }
