"""The Kalman filter with disturbance states and the estimating wrapper policy (policies.estimation)."""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import reachboom_gym  # noqa: F401
from policies.estimation import (
    DelayBank,
    EstimatingPolicy,
    KalmanFilter,
    LinearModel,
    accel_disturbance_model,
)
from policies.mpc import MPCPolicy
from policies.pd import PDPolicy
from policies.registry import make_policy
from reachboom_gym.backends.sim import SimBackend
from reachboom_gym.config import OBS_SLICES, EnvConfig
from reachboom_gym.perturbations import BackendDecorator

DT = 0.1
U_MAX = np.array([0.075, 0.075, 0.5])


def _simulate_filter(kf: KalmanFilter, steps: int, sigma: tuple[float, float], w: np.ndarray, seed: int):
    """Double integrator q'' = u + w with a known sinusoidal u; returns (true, measured, filtered) states."""
    rng = np.random.default_rng(seed)
    x = np.array([0.1, -0.2, 0.5, 0.0, 0.0, 0.0])
    truth, meas, est = [], [], []
    u_prev = None
    for k in range(steps):
        y = x + np.concatenate((sigma[0] * rng.normal(size=3), sigma[1] * rng.normal(size=3)))
        z = kf.step(u_prev, y)
        truth.append(x.copy())
        meas.append(y)
        est.append(np.concatenate((z[kf.indices("q")], z[kf.indices("qd")])))
        u = 0.5 * U_MAX * np.sin(0.3 * k + np.arange(3))
        a = u + w
        x = np.concatenate((x[:3] + DT * x[3:] + 0.5 * DT * DT * a, x[3:] + DT * a))
        u_prev = u
    return np.array(truth), np.array(meas), np.array(est)


def test_kalman_filter_reduces_the_error_variance_of_a_noisy_state_at_steady_state() -> None:
    sq, sv = 0.01, 0.1
    model = accel_disturbance_model(DT, sq, sv, 0.01 * U_MAX, 0.01 * U_MAX)
    kf = KalmanFilter(model, np.repeat([1.0, 1.0, 0.1], 3))
    truth, meas, est = _simulate_filter(kf, 400, (sq, sv), np.zeros(3), seed=1)
    raw_var = np.var((meas - truth)[100:], axis=0)
    kf_var = np.var((est - truth)[100:], axis=0)
    # q: several times better than the encoder reading; qd: the model does most of the work
    assert np.all(kf_var[:3] < 0.5 * raw_var[:3]), (kf_var, raw_var)
    assert np.all(kf_var[3:] < 0.1 * raw_var[3:]), (kf_var, raw_var)
    # and the covariance the filter believes is of the right size (consistent to a factor 3)
    p_q = np.diag(kf.P)[kf.indices("q")]
    assert np.all(kf_var[:3] < 3 * p_q) and np.all(p_q < 3 * kf_var[:3])


def test_kalman_filter_estimates_a_constant_input_disturbance() -> None:
    w = np.array([-0.02, 0.01, -0.15])
    model = accel_disturbance_model(DT, 0.001, 0.01, 0.001, 0.01 * U_MAX)
    kf = KalmanFilter(model, np.repeat([1.0, 1.0, 1.0], 3))
    _simulate_filter(kf, 300, (0.001, 0.01), w, seed=2)
    np.testing.assert_allclose(kf.x[kf.indices("w")], w, atol=0.1 * np.abs(w).max())


def test_disturbance_models_are_observable_and_a_position_offset_is_not() -> None:
    assert accel_disturbance_model(DT, 0.01, 0.1, 0.01, 0.01).observable()
    # the same joint with a constant offset on the *measured position* (q_meas = q + d): unobservable
    a = np.array([[1.0, DT, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]])
    c = np.array([[1.0, 0.0, 1.0], [0.0, 1.0, 0.0]])
    m = LinearModel(a, np.zeros((3, 1)), c, np.eye(3), np.eye(2), ("q0", "qd0", "d0"))
    assert not m.observable()


@settings(max_examples=20, deadline=None)
@given(st.floats(1e-3, 0.1), st.floats(1e-3, 1.0), st.floats(0.0, 0.5), st.floats(0.0, 0.5))
def test_filter_covariance_stays_symmetric_positive_definite(
    sq: float, sv: float, sa: float, sw: float
) -> None:
    kf = KalmanFilter(accel_disturbance_model(DT, sq, sv, sa, sw))
    rng = np.random.default_rng(0)
    kf.initialize(rng.normal(size=6))
    for _ in range(30):
        kf.predict(rng.normal(size=3))
        kf.update(rng.normal(size=6))
    np.testing.assert_allclose(kf.P, kf.P.T, atol=1e-12)
    assert np.all(np.linalg.eigvalsh(kf.P) > 0)


def test_bad_filter_inputs_raise() -> None:
    with pytest.raises(ValueError, match="dt"):
        accel_disturbance_model(0.0, 0.01, 0.1, 0.01, 0.01)
    with pytest.raises(ValueError, match="sigma_q"):
        accel_disturbance_model(DT, -1.0, 0.1, 0.01, 0.01)
    kf = KalmanFilter(accel_disturbance_model(DT, 0.01, 0.1, 0.01, 0.01))
    with pytest.raises(ValueError, match="measurement"):
        kf.initialize(np.zeros(5))
    kf.initialize(np.zeros(6))
    before = kf.x.copy()
    with pytest.raises(ValueError, match="u must"):
        kf.predict([np.nan, 0.0, 0.0])
    np.testing.assert_array_equal(kf.x, before)  # state left intact
    with pytest.raises(ValueError, match="u_prev"):
        kf.step(None, np.zeros(6))


class ConstantBias(BackendDecorator):
    """The accel plant receives u + w (a constant input disturbance, e.g. an uncompensated load)."""

    def __init__(self, inner: Any, w: np.ndarray) -> None:
        super().__init__(inner)
        self.w = np.asarray(w, dtype=float)

    def step(self, u: np.ndarray) -> tuple[np.ndarray, dict[str, Any]]:
        return super().step(np.asarray(u, dtype=float) + self.w)


def _biased_env(w: np.ndarray) -> gym.Env:
    def backend(cfg: EnvConfig) -> Any:
        return ConstantBias(SimBackend(cfg.params, cfg.dynamics, cfg.dt, cfg.substeps), w)

    return gym.make("ReachBoom-v0", gravity="mars", backend=backend, max_episode_steps=400)


def _final_error(env: gym.Env, policy: Any, steps: int = 300) -> float:
    obs, _ = env.reset(seed=4, options={"init_q": [0.1, -0.2, 0.6], "goal_q": [0.3, -0.5, 1.0]})
    policy.reset()
    for _ in range(steps):
        obs, _, _, _, info = env.step(policy.predict(obs)[0])
    return float(info["distance"])


def test_offset_free_compensation_removes_a_constant_bias_steady_state_error() -> None:
    w = np.array([-0.03, 0.03, -0.25])  # 40 % / 50 % of the limits
    env = _biased_env(w)

    def pd() -> PDPolicy:
        return PDPolicy.from_env(env, saturate=True)

    plain = _final_error(env, pd())
    offset_free = _final_error(env, EstimatingPolicy.from_env(env, pd()))
    # PD alone settles where its gain balances the bias (5 cm) ...
    assert plain > 0.04, plain
    # ... the estimated disturbance, compensated, removes the offset
    assert offset_free < 0.002, offset_free


def test_wrapper_never_exceeds_the_limits_and_reports_its_estimate() -> None:
    env = _biased_env(np.array([-0.05, 0.05, -0.4]))
    pol = EstimatingPolicy.from_env(env, PDPolicy.from_env(env))  # the raw PD asks for too much
    obs, _ = env.reset(seed=1)
    for _ in range(50):
        a = pol.predict(obs)[0]
        assert np.all(np.abs(a) <= U_MAX + 1e-12)
        obs, _, term, _, info = env.step(a)
        assert not info["clipped"]
        if term:
            break
    assert set(pol.last_info) >= {"x_hat", "w_hat"}


def test_wrapper_resets_its_filter_and_the_inner_policy() -> None:
    env = gym.make("ReachBoom-v0", gravity="mars")
    inner = MPCPolicy.from_env(env, estimator=False)
    pol = EstimatingPolicy.from_env(env, inner)
    obs, _ = env.reset(seed=0)
    for _ in range(5):
        obs, *_ = env.step(pol.predict(obs)[0])
    kf = pol._filters[0]
    assert kf.initialized and np.any(kf.x[pol.iw] != 0) and inner._mem
    pol.reset()
    assert not pol._filters and not inner._mem
    obs, _ = env.reset(seed=1)
    pol.predict(obs)
    z = pol.last_estimate[0]
    # the new episode starts from its own first measurement, with no disturbance carried over
    np.testing.assert_allclose(z[pol.iq], obs[OBS_SLICES["q"]], atol=1e-6)
    np.testing.assert_array_equal(z[pol.iw], 0.0)
    # episode_start resets one row of a batch (SB3's convention) and leaves the others
    batch = np.stack([obs, obs])
    pol.predict(batch)
    pol.predict(batch)
    f0, f1 = pol._filters[0], pol._filters[1]
    pol.predict(batch, episode_start=np.array([True, False]))
    assert pol._filters[0] is not f0 and np.array_equal(pol.last_estimate[0][pol.iw], np.zeros(3))
    assert pol._filters[1] is f1


def test_estimate_is_projected_into_the_joint_range() -> None:
    env = gym.make("ReachBoom-v0", gravity="mars")
    pol = EstimatingPolicy.from_env(env, PDPolicy.from_env(env, saturate=True))
    obs, _ = env.reset(seed=0)  # the boom starts retracted at its stop d_min
    bad = obs.copy()
    d_min = env.unwrapped.config.params.q_min[2]  # type: ignore[attr-defined]
    bad[OBS_SLICES["q"].start + 2] = d_min - 0.01  # a noisy reading beyond the stop ...
    bad[OBS_SLICES["qd"].start + 2] = -0.05  # ... moving out of it
    pol.predict(bad)
    z = pol.last_estimate[0]
    assert z[pol.iq[2]] == pytest.approx(d_min) and z[pol.iqd[2]] == 0.0


def test_default_mpc_keeps_the_true_speeds_and_demands_within_the_backed_off_limits() -> None:
    """The default mpc plans to (1 - ROBUST_SPEED_MARGIN) qd_max and clips each speed demand there: on a
    delayed plant the true speeds and what the commands ask stay within the limits; the paper's MPC
    does not."""
    from policies.mpc import ROBUST_SPEED_MARGIN
    from reachboom_gym.perturbations import make_env

    env = make_env("delay", 2, gravity="mars")  # a perturbed plant: the tracking error is not zero
    qd_max = np.asarray(env.unwrapped.config.params.qd_max)  # type: ignore[attr-defined]
    peaks = {}
    for name in ("mpc", "mpc_paper"):
        pol = make_policy(name, env)
        obs, _ = env.reset(seed=2)
        pol.reset()
        peak = np.zeros(3)
        for _ in range(env.unwrapped.config.max_episode_steps):  # type: ignore[attr-defined]
            x = env.unwrapped.state  # type: ignore[attr-defined]
            obs, _, term, trunc, info = env.step(pol.predict(obs)[0])
            demand = np.abs(x[3:] + info["applied_action"] * DT)
            peak = np.maximum(peak, np.maximum(np.abs(env.unwrapped.state[3:]), demand) / qd_max)  # type: ignore[attr-defined]
            if term or trunc:
                break
        assert info["is_success"], name
        peaks[name] = peak
    assert np.all(peaks["mpc"] <= 1.0)
    assert peaks["mpc_paper"].max() > 1.0  # the unlimited plan deploys the boom beyond its no-load speed
    robust = make_policy("mpc", env)
    assert isinstance(robust, MPCPolicy) and robust.planner.config.speed_limits
    assert isinstance(robust.estimator, EstimatingPolicy)
    planned = np.asarray(robust.planner.config.params.qd_max)
    np.testing.assert_allclose(planned, (1.0 - np.asarray(ROBUST_SPEED_MARGIN)) * qd_max, rtol=1e-15)
    np.testing.assert_allclose(robust.estimator.speed_demand_max, planned, rtol=1e-15)
    with pytest.raises(ValueError, match="speed_margin"):
        MPCPolicy.from_env(env, speed_margin=1.0)
    with pytest.raises(ValueError, match="speed_margin"):
        MPCPolicy.from_env(env, speed_margin=(0.1, 0.2, -0.1))


def test_registry_entries_and_bad_wrapper_inputs() -> None:
    env = gym.make("ReachBoom-v0", gravity="mars")
    robust = make_policy("mpc", env)
    assert isinstance(robust, MPCPolicy) and isinstance(robust.estimator, EstimatingPolicy)
    bare = make_policy("mpc_bare", env)
    assert bare.estimator is None and not np.any(
        np.asarray(bare.planner.config.params.qd_max)
        != np.asarray(
            env.unwrapped.config.params.qd_max  # type: ignore[attr-defined]
        )
    )
    torque = gym.make("ReachBoomTorque-v0")
    assert MPCPolicy.from_env(torque, horizon_s=2.0).estimator is None  # the filter models accel
    with pytest.raises(ValueError, match="estimator"):
        MPCPolicy.from_env(torque, horizon_s=2.0, estimator=True)
    with pytest.raises(ValueError, match="estimator"):
        MPCPolicy.from_env(env, estimator="yes")
    with pytest.raises(ValueError, match="accel"):
        EstimatingPolicy.from_env(gym.make("ReachBoomTorque-v0"), PDPolicy.from_env(env))
    with pytest.raises(ValueError, match="predict"):
        EstimatingPolicy.for_accel(object(), DT, U_MAX)
    with pytest.raises(ValueError, match="u_max"):
        EstimatingPolicy.for_accel(PDPolicy.from_env(env), DT, [1.0, -1.0, 1.0])
    with pytest.raises(ValueError, match="q_range"):
        EstimatingPolicy.for_accel(PDPolicy.from_env(env), DT, U_MAX, q_range=([0, 0, 1], [0, 0, 0]))
    with pytest.raises(ValueError, match="filter_factory"):
        EstimatingPolicy(PDPolicy.from_env(env), lambda: object(), U_MAX)
    with pytest.raises(ValueError, match="speed_demand_max"):
        EstimatingPolicy.for_accel(PDPolicy.from_env(env), DT, U_MAX, speed_demand_max=[1.0, 0.0, 1.0])


# ----------------------------------------------------------------------- delay bank and speed caps
def _accel_filter_factory() -> Any:
    model = accel_disturbance_model(DT, 0.01, 0.1, 0.5 * U_MAX, 0.3 * U_MAX)  # the study's tuning
    std = np.ones(9)
    std[[2, 5, 8]] = U_MAX
    return lambda: KalmanFilter(model, std)


def _run_delayed_plant(bank: DelayBank, delay: int, steps: int = 150, seed: int = 0) -> dict[str, Any]:
    """Double integrator whose input arrives ``delay`` periods late, under piecewise-constant random
    commands; the bank filters it. Returns the worst rate-estimate error after step 50 (3,) and the
    worst error of the Smith prediction ``bank.ahead()`` against the true state ``bank.delay`` later."""
    rng = np.random.default_rng(seed)
    x = np.array([0.1, -0.2, 0.5, 0.0, 0.0, 0.0])
    queue = [np.zeros(3)] * delay
    u = np.zeros(3)
    truth, ahead, est = [], [], []
    for k in range(steps):
        y = x + np.concatenate((0.001 * rng.normal(size=3), 0.01 * rng.normal(size=3)))
        z = bank.step(y)
        truth.append(x.copy())
        est.append(z[[1, 4, 7]])
        ahead.append((k + bank.delay, bank.ahead(z)[[0, 3, 6]]))
        if k % 5 == 0:
            u = rng.uniform(-0.8, 0.8, 3) * U_MAX
        bank.record(u)
        queue.append(u)
        a = queue.pop(0)
        x = np.concatenate((x[:3] + DT * x[3:] + 0.5 * DT * DT * a, x[3:] + DT * a))
    t = np.array(truth)
    rate_err = np.max(np.abs(np.array(est)[50:] - t[50:, 3:]), axis=0)
    pred_err = np.max([np.abs(p - t[j, :3]) for j, p in ahead[50:] if j < steps], axis=0)
    return {"rate_error": rate_err, "ahead_error": pred_err}


@pytest.mark.parametrize("delay", [0, 1, 2, 3])
def test_delay_bank_identifies_the_actuation_delay(delay: int) -> None:
    bank = DelayBank(_accel_filter_factory(), (0, 1, 2, 3))
    out = _run_delayed_plant(bank, delay)
    assert bank.delay == delay and bank.probabilities[bank.best] > 0.8, bank.probabilities
    # the delayed-input filter's rate estimate is as good as the undelayed filter's on an undelayed plant
    assert np.all(out["rate_error"] < [0.008, 0.008, 0.02]), out
    # and the Smith prediction d periods ahead lands on the state the plant then has
    assert np.all(out["ahead_error"] < [0.003, 0.003, 0.01]), out


def test_a_filter_that_ignores_a_3_period_delay_mis_estimates_the_rates() -> None:
    old = _run_delayed_plant(DelayBank(_accel_filter_factory(), (0,)), 3)
    new = _run_delayed_plant(DelayBank(_accel_filter_factory(), (0, 1, 2, 3)), 3)
    assert np.all(old["rate_error"] > 3 * new["rate_error"]), (old, new)


def _episode(env: gym.Env, policy: Any, seed: int) -> tuple[bool, list[dict[str, Any]]]:
    obs, _ = env.reset(seed=seed)
    policy.reset()
    infos = []
    for _ in range(env.unwrapped.config.max_episode_steps):  # type: ignore[attr-defined]
        obs, _, term, trunc, info = env.step(policy.predict(obs)[0])
        infos.append(dict(policy.last_info))
        if term or trunc:
            break
    return bool(info["is_success"]), infos


def test_default_mpc_plans_through_a_3_period_delay_where_the_undelayed_filter_fails() -> None:
    from reachboom_gym.perturbations import make_env

    env = make_env("delay", 3, gravity="mars")
    bare = MPCPolicy.from_env(env, estimator=False)
    old = EstimatingPolicy.from_env(env, bare)  # the filter without the delay bank
    ok_old, _ = _episode(env, old, seed=0)
    ok_new, infos = _episode(env, make_policy("mpc", env), seed=0)
    assert not ok_old and ok_new
    assert infos[-1]["delay_hat"] == 3


def test_no_disturbance_wind_up_against_the_deployers_speed_cap() -> None:
    from reachboom_gym.perturbations import make_env

    env = make_env("deploy_rate", 2, gravity="mars")  # boom capped at 0.086 m/s
    cap = env.unwrapped.config.params.qd_max[2] / 2  # type: ignore[attr-defined]

    def robust(identify: bool) -> EstimatingPolicy:
        return EstimatingPolicy.from_env(
            env, MPCPolicy.from_env(env, estimator=False), delays=(0, 1, 2, 3), identify_rate_caps=identify
        )

    ok_old, old = _episode(env, robust(False), seed=2)
    ok_new, new = _episode(env, robust(True), seed=2)
    w_old = max(abs(i["w_hat"][2]) for i in old)
    capped = [i for i in new if np.isfinite(i["rate_cap"][2])]
    assert len(capped) > 0.7 * len(new)  # identified within the first few periods of the plateau
    w_new = max(abs(i["w_hat"][2]) for i in capped)
    # without the cap the estimate explains the missing acceleration as a disturbance, up to the
    # limit, and the boom overshoots; with it (once identified) the estimate stays small and the
    # episode succeeds
    assert w_old > 0.8 * U_MAX[2] and not ok_old, w_old
    assert w_new < 0.1 * U_MAX[2] and ok_new, w_new
    assert new[-1]["rate_cap"][2] == pytest.approx(cap, rel=0.03)
    assert np.all(np.isinf(new[-1]["rate_cap"][:2]))


@pytest.mark.parametrize(
    ("name", "level", "seed"), [("quantization", 1, 3), ("friction", 0.5, 0), ("sensor_noise", 0.01, 0)]
)
def test_no_speed_cap_is_identified_where_there_is_none(name: str, level: float, seed: int) -> None:
    from reachboom_gym.perturbations import make_env

    env = make_env(name, level, gravity="mars")
    ok, infos = _episode(env, make_policy("mpc", env), seed=seed)
    assert ok and all(np.all(np.isinf(i["rate_cap"])) for i in infos)


def test_bad_delay_bank_inputs_raise() -> None:
    f = _accel_filter_factory()
    for delays in ((), (0, 0), (-1,), (0.5,)):
        with pytest.raises(ValueError, match="delays"):
            DelayBank(f, delays)  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="floor"):
        DelayBank(f, (0, 1), floor=0.5)
    with pytest.raises(ValueError, match="rate_cap_change"):
        DelayBank(f, (0,), rate_cap_change=[0.1, -1.0, 0.1])
    env = gym.make("ReachBoom-v0", gravity="mars")
    with pytest.raises(ValueError, match="qd_max"):
        EstimatingPolicy.for_accel(PDPolicy.from_env(env), DT, U_MAX, identify_rate_caps=True)
