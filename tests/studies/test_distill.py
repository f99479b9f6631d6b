"""Distillation of SCP-MPC into an MLP: BC + DAgger end to end on a tiny budget, determinism, config."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
import torch

import reachboom_gym  # noqa: F401
from policies.mpc import MPCPolicy
from studies.distill import DistillConfig, distill, features

TINY = {
    "bc_episodes": 2,
    "dagger_iterations": 1,
    "dagger_episodes": 1,
    "bc_epochs": 3,
    "dagger_epochs": 2,
    "val_episodes": 1,
    "hidden": (8,),
}


class CountingTeacher:
    """The real MPC, counting the states it labels."""

    def __init__(self) -> None:
        self.mpc = MPCPolicy.from_env(gym.make("ReachBoom-v0"))
        self.calls = 0

    def predict(self, obs: np.ndarray) -> tuple[np.ndarray, None]:
        self.calls += 1
        return self.mpc.predict(obs)

    def reset(self) -> None:
        self.mpc.reset()


@pytest.mark.slow
def test_bc_then_dagger_end_to_end_is_deterministic() -> None:
    teacher = CountingTeacher()
    res = distill(DistillConfig(seed=3, **TINY), teacher=teacher, progress=False)
    assert [h["stage"] for h in res.history] == ["bc", "dagger_1"]
    # BC labels teacher rollouts; DAgger adds the states of the mixture's rollout, all labelled.
    assert res.history[0]["labels"] < res.history[1]["labels"] == res.n_labels == teacher.calls
    assert res.teacher_steps == teacher.calls
    assert all(np.isfinite(h["fit_loss"]) and 0.0 <= h["val_success"] <= 1.0 for h in res.history)
    again = distill(DistillConfig(seed=3, **TINY), teacher=CountingTeacher(), progress=False)
    for a, b in zip(res.student.state_dict().values(), again.student.state_dict().values(), strict=True):
        torch.testing.assert_close(a, b, rtol=0, atol=0)
    assert again.history[1]["labels"] == res.history[1]["labels"]


@pytest.mark.slow
def test_bc_fit_learns_the_teacher_on_its_data() -> None:
    """More BC epochs on the same MPC data bring the fit loss far below one epoch's."""
    teacher = CountingTeacher()
    cfg = {**TINY, "dagger_iterations": 0, "hidden": (32, 32), "batch_size": 32}
    one = distill(DistillConfig(**{**cfg, "bc_epochs": 1}), teacher=teacher, progress=False)
    many = distill(DistillConfig(**{**cfg, "bc_epochs": 60}), teacher=teacher, progress=False)
    assert one.n_labels == many.n_labels  # same seeded goals, same labels
    assert many.history[0]["fit_loss"] < 0.3 * one.history[0]["fit_loss"]


def test_features_layout() -> None:
    obs = np.arange(15, dtype=float)
    f = features(obs)
    np.testing.assert_array_equal(f, np.r_[obs[6:9] - obs[0:3], obs[3:6], obs[0:3]])


@pytest.mark.parametrize(
    ("field", "value"),
    [("bc_episodes", 0), ("dagger_iterations", -1), ("beta0", 1.5), ("lr", 0.0), ("hidden", ())],
)
def test_bad_config_raises(field: str, value: object) -> None:
    with pytest.raises(ValueError, match=field):
        DistillConfig(**{field: value})  # type: ignore[arg-type]
