"""The CasADi RK4 maps equal the float path; the chained linearization equals finite differences."""

from __future__ import annotations

import numpy as np
import pytest

from reachboom_gym.model import BoomParams, closed_loop_rollout, discrete_step, linearize, rollout
from reachboom_gym.model import discretize as disc
from reachboom_gym.model.casadi_maps import rk4_maps
from reachboom_gym.model.scalar import rk4_scalar, torque_constants

TOL = 1e-12  # relative to 1 + |reference|; on IEEE-754 machines the two are equal bit for bit
TILTED = BoomParams(gravity=5.0, gravity_dir=(0.3, -0.5, -0.8))
PARAMS = {
    "earth": BoomParams.with_gravity("earth"),
    "zero": BoomParams.with_gravity("zero"),
    "tilted": TILTED,
}


def _states(rng: np.random.Generator, n: int) -> tuple[np.ndarray, np.ndarray]:
    x = np.column_stack(
        (
            rng.uniform(-3, 3, n),
            rng.uniform(-1.5, 1.5, n),
            rng.uniform(0.05, 2.0, n),
            rng.uniform(-1, 1, (n, 3)),
        )
    )
    return x, rng.uniform(-1, 1, (n, 3)) * np.array([1.5, 1.5, 55.8])


def _close(a: np.ndarray, ref: np.ndarray) -> None:
    err = np.abs(a - ref) / (1.0 + np.abs(ref))
    assert np.all(err <= TOL), f"max relative difference {np.max(err):.3g}"


@pytest.mark.parametrize("model", ["lagrangian", "paper"])
@pytest.mark.parametrize("gravity", sorted(PARAMS))
@pytest.mark.parametrize("substeps", [1, 12])
def test_step_equals_the_float_rk4(model: str, gravity: str, substeps: int) -> None:
    p = PARAMS[gravity]
    x, u = _states(np.random.default_rng(0), 300)
    got = rk4_maps(p, model, 0.1, substeps).steps(x, u)
    assert got is not None
    k = torque_constants(p, model)
    ref = np.array(
        [rk4_scalar(x[i].tolist(), u[i].tolist(), 0.1 / substeps, substeps, k) for i in range(300)]
    )
    _close(got, ref)


@pytest.mark.parametrize("gravity", sorted(PARAMS))
def test_closed_loop_equals_the_float_loop_and_replays(gravity: str, monkeypatch: pytest.MonkeyPatch) -> None:
    p = PARAMS[gravity]
    rng = np.random.default_rng(3)
    n = 60
    us = rng.normal(scale=0.2, size=(n, 3))
    x0 = np.array([0.2, -0.3, 0.6, 0.0, 0.0, 0.0])
    xs = rollout(x0, us, 0.1, p, "lagrangian", 12) + rng.normal(scale=0.01, size=(n + 1, 6))
    gains = rng.normal(scale=0.5, size=(n, 3, 6))
    umax = np.array(p.torque_max)
    lo, hi = np.asarray(p.q_min), np.asarray(p.q_max)
    for box in (None, (lo - (hi - lo), hi + (hi - lo)), (lo + 0.2, hi - 0.2)):
        fast = closed_loop_rollout(x0, xs, us, gains, umax, 0.1, p, "lagrangian", 12, box)
        with monkeypatch.context() as m:  # the float loop
            m.setattr(disc, "_closed_loop_casadi", lambda *a, **k: None)
            ref = closed_loop_rollout(x0, xs, us, gains, umax, 0.1, p, "lagrangian", 12, box)
        for a, b in zip(fast, ref, strict=True):
            assert np.array_equal(np.isnan(a), np.isnan(b))
            _close(np.nan_to_num(a), np.nan_to_num(b))
    # a rollout's inputs replay (open loop, step by step on the env's float path) to its states
    xr, ur = closed_loop_rollout(x0, xs, us, 0.3 * gains, umax, 0.1, p, "lagrangian", 12)
    step = [x0]
    for u in ur:
        step.append(discrete_step(step[-1], u, 0.1, p, "lagrangian", 12))
    _close(np.array(step), xr)
    _close(rollout(x0, ur, 0.1, p, "lagrangian", 12), xr)


def test_rollout_memo_gives_substeps_and_a_zero_defect() -> None:
    p = PARAMS["earth"]
    maps = rk4_maps(p, "lagrangian", 0.1, 12)
    rng = np.random.default_rng(4)
    n = 30
    us = rng.normal(scale=0.2, size=(n, 3))
    x0 = np.array([0.1, 0.2, 0.8, 0.0, 0.0, 0.0])
    xs = rollout(x0, us, 0.1, p, "lagrangian", 12)
    xr, ur = closed_loop_rollout(
        x0, xs, us, np.zeros((n, 3, 6)), np.array(p.torque_max), 0.1, p, "lagrangian", 12
    )
    sub = maps.lookup(xr[:-1], ur)
    assert sub is not None and sub.shape == (n, 13, 6)
    maps._memo.clear()
    fresh = maps.substeps(xr[:-1], ur)
    assert fresh is not None
    _close(sub, fresh)
    assert np.max(np.abs(maps.steps(xr[:-1], ur) - xr[1:])) <= 1e-12
    assert maps.lookup(xr[:-1] + 1e-9, ur) is None  # by value: a changed iterate is integrated again


def test_non_finite_cases_go_to_the_float_path() -> None:
    p = PARAMS["earth"]
    maps = rk4_maps(p, "paper", 0.1, 12)
    x, u = _states(np.random.default_rng(5), 4)
    x[1, 2] = -5.0  # the paper model's mass matrix is not positive there: the float path decides
    assert maps.steps(x, u) is None
    with pytest.raises(ValueError, match="singular"):
        discrete_step(x, u, 0.1, p, "paper", 12)


@pytest.mark.parametrize("model", ["lagrangian", "paper"])
def test_chained_linearization_equals_forward_sensitivities_and_finite_differences(model: str) -> None:
    p = PARAMS["tilted"]
    rng = np.random.default_rng(1)
    xs, us = _states(rng, 40)
    xs[:, 3:] *= 0.5
    us *= 0.3
    a, b, c = linearize(xs, us, 0.1, p, model, 12)  # chained (n <= CHAINED_MAX_BATCH)
    a2, b2, c2 = disc._linearize_torque(xs, us, 0.1 / 12, 12, p, model)
    for v, ref in ((a, a2), (b, b2), (c, c2)):
        np.testing.assert_allclose(v, ref, rtol=1e-10, atol=1e-10)
    eps = 1e-6
    f = lambda xx, uu: discrete_step(xx, uu, 0.1, p, model, 12)  # noqa: E731
    a_num = np.stack([(f(xs + eps * e, us) - f(xs - eps * e, us)) / (2 * eps) for e in np.eye(6)], -1)
    b_num = np.stack([(f(xs, us + eps * e) - f(xs, us - eps * e)) / (2 * eps) for e in np.eye(3)], -1)
    np.testing.assert_allclose(a, a_num, atol=1e-6)
    np.testing.assert_allclose(b, b_num, atol=1e-6)
    np.testing.assert_allclose(
        np.einsum("kij,kj->ki", a, xs) + np.einsum("kij,kj->ki", b, us) + c, f(xs, us), atol=1e-11
    )
