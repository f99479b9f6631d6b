"""The env runs whatever Backend it is handed: instance, factory, validation, info and close."""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest

from reachboom_gym.backends import Backend, SimBackend
from reachboom_gym.config import EnvConfig
from reachboom_gym.envs import ReachBoomEnv
from reachboom_gym.envs.vector import ReachBoomVectorEnv
from reachboom_gym.model import BoomParams, discrete_step


class LaggingBackend(Backend):
    """A plant that applies each command one period late (a real, if simple, backend)."""

    def __init__(self, dt: float = 0.1, model: str = "accel", plant: str = "motor") -> None:
        self.dt, self.model = dt, model
        self.sim = SimBackend(model=model, dt=dt, plant=plant)
        self.pending = np.zeros(3)
        self.steps = 0
        self.closed = 0

    def reset(self, x0: np.ndarray) -> np.ndarray:
        self.pending = np.zeros(3)
        return self.sim.reset(x0)

    def step(self, u: np.ndarray) -> tuple[np.ndarray, dict[str, Any]]:
        x, _ = self.sim.step(self.pending)
        self.pending = np.array(u, dtype=float)
        self.steps += 1
        return x, {"step": self.steps, "latency_s": self.dt}

    def close(self) -> None:
        self.closed += 1


def test_backend_instance_is_used_and_closed() -> None:
    backend = LaggingBackend()
    env = ReachBoomEnv(backend=backend)
    env.reset(seed=0)
    _, _, _, _, info = env.step([0.05, 0.0, 0.3])
    np.testing.assert_array_equal(env.state, [0, 0, 0.05, 0, 0, 0])  # the command arrives a step late
    assert info["backend"] == {"step": 1, "latency_s": 0.1}
    env.step([0.0, 0.0, 0.0])
    np.testing.assert_allclose(env.state[3:], [0.005, 0.0, 0.03])
    env.close()
    assert backend.closed == 1


def test_backend_factory_gets_the_config() -> None:
    seen: list[EnvConfig] = []

    def factory(config: EnvConfig) -> Backend:
        seen.append(config)
        return SimBackend(config.params, config.dynamics, config.dt, config.substeps)

    env = ReachBoomEnv(backend=factory, gravity="mars", dynamics="paper")
    assert seen == [env.config] and env.backend.model == "paper"


def test_backend_without_contact_report() -> None:
    """A backend that reports no contact (hardware, a plant without stops): the env reads it off the state."""
    env = ReachBoomEnv(backend=LaggingBackend(plant="ideal"))
    env.reset(seed=0)
    env.step([0.0, 0.0, -0.5])
    _, _, terminated, _, info = env.step([0.0, 0.0, 0.0])  # the retract arrives: nothing stops it
    np.testing.assert_array_equal(info["contact"], [0, 0, -1])
    assert info["out_of_range"] and info["violation"] and not terminated  # the motor task never ends so
    assert env.state[2] < 0.05
    ideal = ReachBoomEnv(backend=LaggingBackend(plant="ideal"), plant="ideal")
    ideal.reset(seed=0)
    ideal.step([0.0, 0.0, -0.5])
    assert ideal.step([0.0, 0.0, 0.0])[2]


@pytest.mark.parametrize(
    "backend",
    [
        LaggingBackend(dt=0.05),
        LaggingBackend(model="lagrangian"),
        lambda c: "not a backend",
        "sim",
        SimBackend(plant="ideal"),  # the env's default plant is "motor"
    ],
)
def test_mismatched_backend_raises(backend: object) -> None:
    with pytest.raises(ValueError):
        ReachBoomEnv(backend=backend)  # type: ignore[arg-type]


def test_vector_env_closes_its_backend() -> None:
    class Counting(SimBackend):
        closed = 0

        def close(self) -> None:
            Counting.closed += 1

    v = ReachBoomVectorEnv(2, backend=Counting(num_envs=2))
    v.reset(seed=0)
    v.close()
    assert Counting.closed == 1


def test_vector_env_checks_num_envs() -> None:
    with pytest.raises(ValueError):
        ReachBoomVectorEnv(4, backend=SimBackend(num_envs=2))
    v = ReachBoomVectorEnv(4, backend=SimBackend(num_envs=4))
    v.reset(seed=0)
    v.step(np.zeros((4, 3)))


def test_ideal_sim_backend_fast_paths_equal_discrete_step() -> None:
    rng = np.random.default_rng(0)
    p = BoomParams()
    for shape in [(6,), (7, 6)]:
        x0 = rng.normal(size=shape)
        u = rng.normal(size=shape[:-1] + (3,))
        b = SimBackend(p, "accel", 0.1, num_envs=1 if len(shape) == 1 else shape[0], plant="ideal")
        b.reset(x0)
        x = x0
        for _ in range(3):
            xb, info = b.step(u)
            x = discrete_step(x, u, 0.1, p, "accel")
            np.testing.assert_array_equal(xb, x)
            assert info == {}
        np.testing.assert_array_equal(b.state, x)
    b = SimBackend(p, "lagrangian", 0.1, 4, plant="ideal")
    x0 = np.array([0.1, 0.2, 0.5, 0.0, 0.1, 0.0])
    b.reset(x0)
    np.testing.assert_array_equal(
        b.step(np.array([0.1, 0.0, 1.0]))[0], discrete_step(x0, [0.1, 0.0, 1.0], 0.1, p, "lagrangian", 4)
    )
    with pytest.raises(ValueError):
        b.reset(np.array([np.nan] * 6))
