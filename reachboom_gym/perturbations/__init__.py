"""Perturbations of the ReachBoom task: the world differing from the model, each seeded, level 0 nominal.

Plant-side effects are backend decorators (:mod:`.backends`, :mod:`.hysteresis`) handed to the env
through ``backend=``; sensor-side effects are Gymnasium observation wrappers (:mod:`.wrappers`). The
catalogue with the default study levels is :data:`PERTURBATIONS`; :func:`make_env` builds a perturbed
env by name and level, or composes several (in the physical order of :data:`PLANT_STAGES` and
:data:`SENSOR_STAGES`, whatever the order given), over the env's simulator or any backend given:

>>> from reachboom_gym.perturbations import make_env
>>> env = make_env("delay", 2, seed=0)
>>> obs, info = env.reset(seed=3)
>>> info["perturbation"]
{'name': 'delay', 'level': 2.0}
>>> env = make_env([("sensor_noise", 0.003), ("delay", 1)], seed=0)
>>> env.reset(seed=3)[1]["perturbation"]["name"]
'delay=1,sensor_noise=0.003'
"""

from reachboom_gym.perturbations.backends import (
    BackendDecorator,
    ComputedTorqueBackend,
    DelayBackend,
    DeployRateBackend,
    FrictionBackend,
    ParameterMismatchBackend,
    PushBackend,
    find_backend,
)
from reachboom_gym.perturbations.hysteresis import (
    EncoderSensing,
    HysteresisBackend,
    HysteresisFit,
    fit_hysteresis,
    prototype_fit,
)
from reachboom_gym.perturbations.registry import (
    PERTURBATIONS,
    PLANT_STAGES,
    SENSOR_STAGES,
    Perturbation,
    format_perturbations,
    get_perturbation,
    make_env,
    parse_perturbations,
    perturbation_names,
    resolve_perturbations,
)
from reachboom_gym.perturbations.wrappers import EncoderQuantization, PerturbationSeeder, SensorNoise

__all__ = [
    "PERTURBATIONS",
    "PLANT_STAGES",
    "SENSOR_STAGES",
    "BackendDecorator",
    "ComputedTorqueBackend",
    "DelayBackend",
    "DeployRateBackend",
    "EncoderQuantization",
    "EncoderSensing",
    "FrictionBackend",
    "HysteresisBackend",
    "HysteresisFit",
    "ParameterMismatchBackend",
    "Perturbation",
    "PerturbationSeeder",
    "PushBackend",
    "SensorNoise",
    "find_backend",
    "fit_hysteresis",
    "format_perturbations",
    "get_perturbation",
    "make_env",
    "parse_perturbations",
    "perturbation_names",
    "prototype_fit",
    "resolve_perturbations",
]
