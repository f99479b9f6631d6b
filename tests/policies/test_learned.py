"""LearnedPolicy: SB3 models and torch modules behind the shared policy interface."""

from __future__ import annotations

from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
import torch
from hypothesis import given
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

import reachboom_gym  # noqa: F401
from policies.learned import LearnedPolicy, goal_observation, sb3_actor
from policies.student import DistilledMLP, load_student, save_student

U_MAX = np.array([0.075, 0.075, 0.5])


@pytest.fixture(scope="module")
def env() -> gym.Env:
    e = gym.make("ReachBoom-v0")
    yield e
    e.close()


def _student(seed: int = 0) -> DistilledMLP:
    torch.manual_seed(seed)
    return DistilledMLP(U_MAX, (16, 16), np.zeros(9), np.ones(9))


def test_torch_module_single_and_batch(env: gym.Env) -> None:
    pol = LearnedPolicy.from_env(env, module=_student())
    obs, _ = env.reset(seed=3)
    a, state = pol.predict(obs)
    assert a.shape == (3,) and state is None
    batch = np.stack([obs, obs * 0.5, obs * 2.0])
    ab, _ = pol.predict(batch)
    assert ab.shape == (3, 3)
    np.testing.assert_allclose(ab[0], a, rtol=1e-12, atol=1e-15)


finite_obs = arrays(np.float64, (4, 15), elements=st.floats(-1e6, 1e6, allow_nan=False))


@given(finite_obs)
def test_distilled_output_bounded_by_construction(obs: np.ndarray) -> None:
    s = _student()
    s.net[-1].weight.data *= 1e3  # a saturated network still cannot exceed the limits
    a = s.numpy_forward(obs)
    assert np.all(np.abs(a) <= U_MAX)


@given(arrays(np.float64, (5, 15), elements=st.floats(-3, 3, allow_nan=False)))
def test_numpy_forward_equals_torch_forward(obs: np.ndarray) -> None:
    s = _student(1)
    with torch.no_grad():
        ref = s(torch.as_tensor(obs)).numpy()
    np.testing.assert_allclose(s.numpy_forward(obs), ref, rtol=1e-12, atol=1e-15)


@given(arrays(np.float64, (6, 15), elements=st.floats(-3, 3, allow_nan=False)))
def test_numpy_forward_single_row_path_equals_batched(obs: np.ndarray) -> None:
    """One observation runs through preallocated buffers with the bias folded into the product: the
    same actions as the batched path to round-off, and the buffers do not leak between calls."""
    s = _student(3)
    batched = s.numpy_forward(obs)
    rows = [s.numpy_forward(obs[i : i + 1]) for i in range(obs.shape[0])]
    assert all(r.shape == (1, 3) for r in rows)
    np.testing.assert_allclose(np.vstack(rows), batched, rtol=1e-13, atol=1e-15)
    first = rows[0].copy()
    s.numpy_forward(obs[1:2])
    np.testing.assert_array_equal(rows[0], first)


def test_student_checkpoint_roundtrip(tmp_path: Path, env: gym.Env) -> None:
    s = _student(2)
    path = save_student(s, tmp_path / "m.pt")
    loaded = load_student(path)
    obs = np.random.default_rng(0).normal(size=(7, 15))
    np.testing.assert_array_equal(loaded.numpy_forward(obs), s.numpy_forward(obs))
    pol = LearnedPolicy.from_env(env, path, speed_shield=False)
    np.testing.assert_array_equal(pol.predict(obs)[0], s.numpy_forward(obs))


def test_speed_shield_moves_only_commands_beyond_the_speed_limit(tmp_path: Path, env: gym.Env) -> None:
    """On an accel env a distilled student runs behind the shield |qd + u dt| <= qd_max: a command within
    that box passes unchanged, one beyond it lands on the box's edge (and stays within u_max)."""
    s = _student(2)
    pol = LearnedPolicy.from_env(env, save_student(s, tmp_path / "m.pt"))
    assert pol.speed_shield is not None
    cfg = env.unwrapped.config
    qd_max, dt = np.asarray(cfg.params.qd_max), cfg.dt
    obs = np.random.default_rng(0).normal(size=(64, 15)) * 0.1
    obs[:, 3:6] = np.random.default_rng(1).uniform(-1.2, 1.2, (64, 3)) * qd_max
    raw, u = s.numpy_forward(obs), pol.predict(obs)[0]
    demand = np.abs(obs[:, 3:6] + u * dt)
    # within the speed limit, or (a joint already too fast to brake back in one period) braking at u_max
    assert np.all((demand <= qd_max) | (np.abs(u) >= np.asarray(cfg.u_max) - 1e-12))
    inside = np.all(np.abs(obs[:, 3:6] + raw * dt) <= qd_max * (1 - 1e-6), axis=1)
    assert inside.any() and (~inside).any()
    np.testing.assert_array_equal(u[inside], raw[inside])
    assert np.all(np.abs(u) <= np.asarray(cfg.u_max))


def test_generic_torch_module(env: gym.Env) -> None:
    torch.manual_seed(0)
    lin = torch.nn.Linear(15, 3)
    pol = LearnedPolicy.from_env(env, module=lin)
    obs = np.random.default_rng(1).normal(size=(4, 15))
    with torch.no_grad():
        ref = lin(torch.as_tensor(obs, dtype=torch.float32)).numpy().astype(float)
    np.testing.assert_allclose(pol.predict(obs)[0], np.clip(ref, -U_MAX, U_MAX), rtol=1e-6)


def _tiny_sac(tmp_path: Path) -> tuple[Path, Path]:
    from stable_baselines3 import SAC
    from stable_baselines3.common.env_util import make_vec_env
    from stable_baselines3.common.vec_env import VecNormalize

    venv = make_vec_env(
        "ReachBoom-v0",
        n_envs=1,
        seed=0,
        wrapper_class=gym.wrappers.RescaleAction,
        wrapper_kwargs={"min_action": -1.0, "max_action": 1.0},
    )
    venv = VecNormalize(venv, norm_reward=False)
    model = SAC(
        "MlpPolicy", venv, learning_starts=50, batch_size=32, policy_kwargs={"net_arch": [16]}, seed=0
    )
    model.learn(120)
    model.save(tmp_path / "m.zip")
    venv.save(str(tmp_path / "vecnormalize.pkl"))
    return tmp_path / "m.zip", tmp_path / "vecnormalize.pkl"


def test_sb3_model_with_vecnormalize(tmp_path: Path, env: gym.Env) -> None:
    from stable_baselines3 import SAC
    from stable_baselines3.common.vec_env import DummyVecEnv, VecNormalize

    zip_path, vn_path = _tiny_sac(tmp_path)
    pol = LearnedPolicy.from_env(env, zip_path)  # finds vecnormalize.pkl beside the model
    obs, _ = env.reset(seed=5)
    a, _ = pol.predict(obs)
    # Reference: SB3's own loading path, RescaleAction's affine map onto [-u_max, u_max].
    model = SAC.load(zip_path, device="cpu")
    vn = VecNormalize.load(str(vn_path), DummyVecEnv([lambda: gym.make("ReachBoom-v0")]))
    vn.training = False
    raw, _ = model.predict(vn.normalize_obs(obs[None].astype(np.float32)), deterministic=True)
    np.testing.assert_allclose(a, np.clip(raw[0], -1, 1) * U_MAX, rtol=1e-6, atol=1e-9)
    assert np.all(np.abs(a) <= U_MAX)
    # Without the statistics the actions differ (the normalization is really applied).
    bare = LearnedPolicy.load(zip_path, U_MAX, vecnormalize=False)
    assert not np.allclose(bare.predict(obs)[0], a)


def test_sb3_evaluate_policy_runs_learned_policy(env: gym.Env) -> None:
    from stable_baselines3.common.evaluation import evaluate_policy

    pol = LearnedPolicy.from_env(env, module=_student())
    mean, _ = evaluate_policy(pol, gym.make("ReachBoom-v0"), n_eval_episodes=2)  # type: ignore[arg-type]
    assert np.isfinite(mean)


def test_goal_observation_layout() -> None:
    obs = np.arange(30, dtype=float).reshape(2, 15)
    d = goal_observation(obs)
    np.testing.assert_array_equal(d["achieved_goal"], obs[:, 12:15])
    np.testing.assert_array_equal(d["desired_goal"], obs[:, 9:12])
    np.testing.assert_array_equal(d["observation"], obs[:, :6])
    assert goal_observation(obs, joint_state_only=False)["observation"].shape == (2, 15)


def test_sb3_actor_rescales_like_rescale_action() -> None:
    class _Fake:
        action_space = gym.spaces.Box(-1.0, 1.0, (3,))
        observation_space = gym.spaces.Box(-np.inf, np.inf, (15,))

        def predict(self, o: np.ndarray, deterministic: bool = True) -> tuple[np.ndarray, None]:
            return np.tile([-1.0, 0.5, 2.0], (o.shape[0], 1)), None

    act = sb3_actor(_Fake(), U_MAX)
    env = gym.wrappers.RescaleAction(gym.make("ReachBoom-v0"), -1.0, 1.0)
    ref = env.action(np.array([-1.0, 0.5, 1.0]))  # what the training wrapper did with the clipped action
    np.testing.assert_allclose(act(np.zeros((1, 15)))[0], ref, rtol=1e-6)


def test_bad_inputs(tmp_path: Path, env: gym.Env) -> None:
    with pytest.raises(ValueError, match="exactly one"):
        LearnedPolicy.from_env(env)
    with pytest.raises(ValueError, match="no model"):
        LearnedPolicy.from_env(env, tmp_path / "missing.zip")
    bad = tmp_path / "m.onnx"
    bad.write_text("x")
    with pytest.raises(ValueError, match="unknown model file type"):
        LearnedPolicy.from_env(env, bad)
    pol = LearnedPolicy.from_env(env, module=_student())
    with pytest.raises(ValueError, match="observation"):
        pol.predict(np.zeros(14))
