"""The training wrappers (decision period, goal errors), their replay in LearnedPolicy, and the YAML path."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

import reachboom_gym  # noqa: F401
from policies.evaluation import Episode, run_episode
from policies.learned import LearnedPolicy, goal_error_observation
from studies.training import (
    ActionRepeat,
    GoalErrorObservation,
    JointStateGoalObservation,
    action_repeat_of,
    observation_map_of,
)

ROOT = Path(__file__).resolve().parents[2]
U_MAX = np.array([0.075, 0.075, 0.5])


def _linear_actor(obs: np.ndarray) -> np.ndarray:
    """A fixed feedback law on the goal errors (B, 15) -> (B, 3), physical units."""
    o = np.asarray(obs, dtype=float)
    return np.clip(0.3 * (o[:, 6:9] - o[:, 0:3]) - 1.5 * o[:, 3:6], -U_MAX, U_MAX)


def test_action_repeat_sums_rewards_and_stops_at_the_episode_end() -> None:
    env = ActionRepeat(gym.make("ReachBoom-v0", reward="dense"), repeat=4)
    ref = gym.make("ReachBoom-v0", reward="dense")
    env.reset(seed=3)
    ref.reset(seed=3)
    a = np.array([0.05, -0.02, 0.3])
    _, r, term, trunc, info = env.step(a)
    rs = [ref.step(a)[1] for _ in range(4)]
    assert r == pytest.approx(sum(rs), rel=1e-12)
    np.testing.assert_array_equal(env.unwrapped.state, ref.unwrapped.state)  # type: ignore[attr-defined]
    # 200 env steps = 50 decisions; the last one is truncated by the env's own TimeLimit.
    n = 1
    while not (term or trunc):
        _, _, term, trunc, _ = env.step(np.zeros(3))
        n += 1
    assert trunc and n == 50
    with pytest.raises(ValueError, match="repeat"):
        ActionRepeat(gym.make("ReachBoom-v0"), repeat=0)


def test_action_repeat_on_the_goal_env_keeps_the_last_steps_reward() -> None:
    """HER relabels with compute_reward(achieved, desired): a decision's reward must be that of its end."""
    env = ActionRepeat(JointStateGoalObservation(gym.make("ReachBoomGoal-v0")), repeat=5)
    obs, _ = env.reset(seed=0)
    for _ in range(3):
        obs, r, _, _, info = env.step(np.array([0.075, 0.075, 0.5]))
        expect = env.get_wrapper_attr("compute_reward")(obs["achieved_goal"], obs["desired_goal"], info)
        assert r == pytest.approx(float(expect))


def test_goal_error_observation_matches_the_policy_side_map() -> None:
    env = GoalErrorObservation(gym.make("ReachBoom-v0"))
    raw = gym.make("ReachBoom-v0")
    o, _ = env.reset(seed=5)
    r, _ = raw.reset(seed=5)
    assert o.shape == (21,) and env.observation_space.contains(o)
    np.testing.assert_array_equal(o, goal_error_observation(r[None, :])[0])
    np.testing.assert_allclose(o[15:18], r[6:9] - r[0:3], atol=1e-6)
    np.testing.assert_allclose(o[18:21], r[9:12] - r[12:15], atol=1e-6)


@pytest.mark.parametrize("repeat", [1, 5, 10])
def test_learned_policy_hold_replays_action_repeat(repeat: int) -> None:
    """The policy holding its actions on the plain env = the actor on the ActionRepeat-wrapped env."""
    calls = []

    def actor(obs: np.ndarray) -> np.ndarray:
        calls.append(obs.shape[0])
        return _linear_actor(obs)

    env = gym.make("ReachBoom-v0")
    pol = LearnedPolicy(actor, U_MAX, action_repeat=repeat)
    rec = run_episode(env, pol, Episode(7), keep_trajectory=True)
    assert len(calls) == -(-rec.steps // repeat)  # one network call per decision
    wrapped = ActionRepeat(gym.make("ReachBoom-v0"), repeat=repeat)
    obs, _ = wrapped.reset(seed=7)
    done = False
    while not done:
        obs, _, term, trunc, info = wrapped.step(_linear_actor(obs[None, :])[0])
        done = term or trunc
    assert info["is_success"] == rec.success
    assert info["distance"] == pytest.approx(rec.final_error, abs=1e-9)
    # reset() restarts the count: a second episode asks the network on its first step again.
    calls.clear()
    pol.reset()
    pol.predict(env.reset(seed=1)[0])
    assert calls == [1]


def test_learned_policy_hold_is_per_row_in_a_batch() -> None:
    n = []
    pol = LearnedPolicy(lambda o: (n.append(o.shape[0]), _linear_actor(o))[1], U_MAX, action_repeat=3)
    env = gym.make("ReachBoom-v0")
    obs = np.stack([env.reset(seed=s)[0] for s in range(2)])
    pol.predict(obs)
    pol.predict(obs, episode_start=np.array([False, True]))  # row 1 restarts: only it asks the network
    assert n == [2, 1]
    with pytest.raises(ValueError, match="action_repeat"):
        LearnedPolicy(_linear_actor, U_MAX, action_repeat=0)


def test_wrapper_metadata_is_read_from_the_hyperparameters() -> None:
    import yaml

    sac = yaml.safe_load((ROOT / "studies" / "hyperparams" / "sac.yml").read_text())
    ppo = yaml.safe_load((ROOT / "studies" / "hyperparams" / "ppo.yml").read_text())
    assert (
        action_repeat_of(sac["ReachBoom-v0"]) == 10
        and observation_map_of(sac["ReachBoom-v0"]) == "goal_error"
    )
    assert (
        action_repeat_of(sac["ReachBoomGoal-v0"]) == 5 and observation_map_of(sac["ReachBoomGoal-v0"]) is None
    )
    assert action_repeat_of(ppo["ReachBoom-v0"]) == 5
    assert action_repeat_of({}) == 1


@pytest.mark.parametrize(
    ("algo", "env_id"), [("ppo", "ReachBoom-v0"), ("sac", "ReachBoom-v0"), ("sac_her", "ReachBoomGoal-v0")]
)
def test_printed_conf_file_exists_and_rl_zoo_parses_it(algo: str, env_id: str) -> None:
    """``python -m studies.hyperparams ALGO`` prints a YAML RL Zoo reads, wrappers included."""
    from rl_zoo3.exp_manager import ExperimentManager
    from rl_zoo3.utils import get_wrapper_class

    out = subprocess.run(
        [sys.executable, "-m", "studies.hyperparams", algo],
        cwd=ROOT,
        capture_output=True,
        text=True,
        check=True,
    )
    path = Path(out.stdout.strip())
    assert path.is_file() and path.suffix == ".yml"
    zoo_algo = "ppo" if algo == "ppo" else "sac"
    mgr = ExperimentManager(None, zoo_algo, env_id, "/nonexistent", config=str(path))  # type: ignore[arg-type]
    hyper, _ = mgr.read_hyperparameters()
    assert hyper["env_wrapper"], hyper
    wrapper = get_wrapper_class(hyper)
    assert wrapper is not None
    wrapped = wrapper(gym.make(env_id))  # the wrapper classes import from the installed studies package
    wrapped.reset(seed=0)
    wrapped.step(wrapped.action_space.sample())
    bad = subprocess.run(
        [sys.executable, "-m", "studies.hyperparams", "dqn"], cwd=ROOT, capture_output=True, text=True
    )
    assert bad.returncode == 2 and "usage" in bad.stderr


def test_seed_aggregate_mean_and_bootstrap_interval() -> None:
    from studies.learned_report import aggregate_seeds

    x = np.array([100.0, 200.0, 300.0])
    curves = {
        0: {"env_steps": x, "wall_time_s": x / 10, "success_rate": np.array([0.0, 0.5, 1.0])},
        1: {"env_steps": x, "wall_time_s": x / 10, "success_rate": np.array([0.2, 0.7, 0.9])},
        2: {"env_steps": x[:2], "wall_time_s": x[:2] / 10, "success_rate": np.array([0.1, 0.6])},
    }
    agg = aggregate_seeds(curves, "env_steps", n_points=5)
    assert agg["x"][0] == 0.0 and agg["x"][-1] == 200.0  # up to the shortest seed
    np.testing.assert_allclose(agg["mean"][-1], (0.5 + 0.7 + 0.6) / 3)
    assert np.all(agg["lo"] <= agg["mean"] + 1e-12) and np.all(agg["mean"] <= agg["hi"] + 1e-12)
    assert agg["hi"][-1] - agg["lo"][-1] > 0  # the seeds differ there
    same = aggregate_seeds({s: curves[0] for s in range(3)}, "wall_time_s", n_points=4)
    np.testing.assert_allclose(same["lo"], same["hi"])
    with pytest.raises(ValueError, match="at least one seed"):
        aggregate_seeds({}, "env_steps")


def test_median_run_takes_the_middle_seed(tmp_path: Path) -> None:
    import json

    from studies.training import median_run

    runs = []
    for seed, success in ((0, 0.9), (1, 1.0), (2, 0.5)):
        run = tmp_path / f"s{seed}"
        run.mkdir()
        (run / "train_summary.json").write_text(json.dumps({"config": {"seed": seed}}))
        (run / "curve.csv").write_text(
            "env_steps,wall_time_s,success_rate,mean_reward,mean_ep_length\n"
            f"10,1.0,0.1,-50,200\n20,2.0,{success},-10,100\n"
        )
        runs.append(run)
    assert median_run(runs) == runs[0]
    with pytest.raises(ValueError, match="no training run"):
        median_run([tmp_path])


@pytest.mark.parametrize(
    ("wrappers", "expected"),
    [
        ([{"studies.training.ActionRepeat": {"repeat": 10}}, "studies.training.GoalErrorObservation"],
         {"action_repeat": 10, "observation": "goal_error"}),
        (["studies.training.ActionRepeat"], {"action_repeat": 5, "observation": None}),
        ([{"gymnasium.wrappers.RescaleAction": {"min_action": -1.0, "max_action": 1.0}}],
         {"action_repeat": 1, "observation": None}),
    ],
)  # fmt: skip
def test_bare_model_in_a_zoo_run_folder_reads_its_wrappers(
    tmp_path: Path, wrappers: list, expected: dict
) -> None:
    """RL Zoo writes ``<env>/config.yml`` as a YAML OrderedDict (python tag); the loader reads the
    wrapper list from it with a safe loader, as the training export reads the hyperparameter dict."""
    from collections import OrderedDict

    import yaml

    from policies.learned import _zoo_wrappers

    (tmp_path / "ReachBoom-v0").mkdir()
    hyper = OrderedDict([("env_wrapper", wrappers), ("gamma", 0.95), ("policy", "MlpPolicy")])
    (tmp_path / "ReachBoom-v0" / "config.yml").write_text(yaml.dump(hyper))
    assert "OrderedDict" in (tmp_path / "ReachBoom-v0" / "config.yml").read_text()
    assert _zoo_wrappers(tmp_path / "best_model.zip") == expected
    assert action_repeat_of(dict(hyper)) == expected["action_repeat"]
    assert observation_map_of(dict(hyper)) == expected["observation"]
    assert _zoo_wrappers(tmp_path / "nothing_here" / "model.zip") == {}
