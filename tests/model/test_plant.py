"""The motor plant's laws: exact saturated integration, stops that remove only the velocity into them,
the ideal plant unchanged, and every fast path equal to the batched reference."""

from __future__ import annotations

import numpy as np
import pytest

from reachboom_gym.backends import SimBackend
from reachboom_gym.model import BoomParams, discrete_step
from reachboom_gym.model.plant import (
    PLANTS,
    MotorFloats,
    apply_stops,
    check_plant,
    motor_step,
    saturated_accel_step,
)

P = BoomParams()
CAP = np.asarray(P.qd_saturation)


def _fine_saturated(x: np.ndarray, u: np.ndarray, dt: float, cap: np.ndarray, n: int = 20000) -> np.ndarray:
    """Reference: v(t) = clip(v0 + u t, -c, c) integrated by the trapezoid rule on n sub-intervals."""
    t = np.linspace(0.0, dt, n + 1)[:, None]
    v = np.clip(x[3:] + u * t, -cap, cap)
    q = x[:3] + np.trapezoid(v, t[:, 0], axis=0)
    return np.concatenate((q, v[-1]))


def test_plant_names() -> None:
    assert PLANTS == ("motor", "ideal") and check_plant("ideal") == "ideal"
    for bad in ("real", "", None, 1):
        with pytest.raises(ValueError, match="accepted"):
            check_plant(bad)  # type: ignore[arg-type]


def test_default_saturation_is_the_xl430s() -> None:
    assert P.qd_saturation[0] == P.qd_saturation[1] == pytest.approx(61 * 2 * np.pi / 60)
    assert P.qd_saturation[2] == pytest.approx(P.qd_max[2]) and P.qd_saturation[2] == pytest.approx(
        0.1716, abs=1e-4
    )
    with pytest.raises(ValueError):
        BoomParams(qd_saturation=(1.0, 0.0, 0.1))


def test_saturated_step_equals_exact_piecewise_integration() -> None:
    rng = np.random.default_rng(0)
    cap = np.array([0.3, 0.2, 0.17])
    hit = 0
    for _ in range(200):
        x = np.concatenate((rng.uniform(-1, 1, 3), rng.uniform(-1, 1, 3) * cap))
        u = rng.uniform(-3, 3, 3)
        got = saturated_accel_step(x, u, 0.1, cap)
        np.testing.assert_allclose(got, _fine_saturated(x, u, 0.1, cap), rtol=0, atol=1e-9)
        hit += int(np.any(np.abs(x[3:] + 0.1 * u) > cap))
    assert hit > 100  # most cases reach the cap mid-period


def test_saturated_step_closed_form_case() -> None:
    # The boom at 0.15 m/s under 0.5 m/s^2 reaches 0.17 m/s after 0.04 s and coasts for 0.06 s.
    x = np.array([0.0, 0.0, 1.0, 0.0, 0.0, 0.15])
    got = saturated_accel_step(x, np.array([0.0, 0.0, 0.5]), 0.1, (1.0, 1.0, 0.17))
    assert got[5] == 0.17
    assert got[2] == pytest.approx(1.0 + 0.15 * 0.04 + 0.5 * 0.04**2 / 2 + 0.17 * 0.06, rel=1e-14)


def test_below_the_cap_is_bit_identical_to_the_ideal_step() -> None:
    rng = np.random.default_rng(1)
    x = np.concatenate((rng.uniform(-1, 1, (50, 3)), rng.uniform(-0.05, 0.05, (50, 3))), axis=1)
    u = rng.uniform(-0.5, 0.5, (50, 3))
    np.testing.assert_array_equal(saturated_accel_step(x, u, 0.1, CAP), discrete_step(x, u, 0.1, P))


def test_stops_remove_only_the_velocity_into_them() -> None:
    lo, hi = np.array([-1.0, -1.0, 0.05]), np.array([1.0, 1.0, 2.0])
    x = np.array(
        [
            [-1.2, 0.5, 0.04, -0.3, 0.2, -0.1],  # theta1 and d3 below: into the stop
            [1.3, 0.0, 2.1, -0.2, 0.1, 0.05],  # theta1 above but moving away; d3 above moving in
            [0.0, 0.0, 0.05, 0.0, 0.0, 0.0],  # resting on d_min: no contact
            [0.0, 0.0, 0.05, 0.0, 0.0, -0.01],  # on d_min moving into it: contact
        ]
    )
    out, contact = apply_stops(x, lo, hi)
    np.testing.assert_array_equal(out[0], [-1.0, 0.5, 0.05, 0.0, 0.2, 0.0])
    np.testing.assert_array_equal(out[1], [1.0, 0.0, 2.0, -0.2, 0.1, 0.0])
    np.testing.assert_array_equal(out[2], x[2])
    np.testing.assert_array_equal(out[3], [0.0, 0.0, 0.05, 0.0, 0.0, 0.0])
    np.testing.assert_array_equal(contact, [[-1, 0, -1], [1, 0, 1], [0, 0, 0], [0, 0, -1]])
    assert contact.dtype == np.int8
    np.testing.assert_array_equal(x[0, :3], [-1.2, 0.5, 0.04])  # the input is not modified


@pytest.mark.parametrize("model", ["accel", "lagrangian", "paper"])
def test_motor_step_stays_within_caps_and_stops(model: str) -> None:
    p = BoomParams(boom_density=0.36)
    rng = np.random.default_rng(2)
    n = 64
    x = np.concatenate((rng.uniform(p.q_min, p.q_max, (n, 3)), np.zeros((n, 3))), axis=1)
    x[: n // 2, 2] = p.d_min
    scale = np.asarray(p.torque_max) if model != "accel" else np.array([3.0, 3.0, 3.0])
    contacts = 0
    for _ in range(10):
        u = rng.uniform(-1, 1, (n, 3)) * scale
        nxt, contact, demand = motor_step(x, u, 0.1, p, model, 4)
        assert np.all(np.abs(nxt[:, 3:]) <= np.asarray(p.qd_saturation))
        assert np.all(nxt[:, :3] >= np.asarray(p.q_min)) and np.all(nxt[:, :3] <= np.asarray(p.q_max))
        ideal = discrete_step(x, u, 0.1, p, model, 4)
        np.testing.assert_allclose(demand, ideal[:, 3:], rtol=1e-12, atol=1e-12)
        free = (contact == 0).all(axis=1) & (np.abs(ideal[:, 3:]) <= np.asarray(p.qd_saturation)).all(axis=1)
        if model == "accel":  # no cap reached, no stop: exactly the ideal step
            np.testing.assert_array_equal(nxt[free], ideal[free])
        contacts += int(np.count_nonzero(contact))
        x = nxt
    assert contacts > 0


def test_torque_speed_clip_after_every_substep() -> None:
    # Full force on the boom: the ideal plant overshoots 0.17 m/s within the period; the motor clips
    # the speed after each of the 12 substeps, so the boom moves about as far as coasting at the cap
    # (within one substep's speed gain, ~0.05 m/s here) and far less than the ideal plant.
    x = np.array([0.0, 0.0, 0.5, 0.0, 0.0, 0.16])
    u = np.array([0.0, 0.0, 55.0])
    ideal = discrete_step(x, u, 0.1, P, "lagrangian", 12)
    nxt, contact, demand = motor_step(x, u, 0.1, P, "lagrangian", 12)
    assert ideal[5] > P.qd_saturation[2] and nxt[5] == P.qd_saturation[2]
    cap = P.qd_saturation[2]
    assert x[2] + 0.1 * 0.16 < nxt[2] < x[2] + 0.1 * (cap + 0.05) < ideal[2]
    assert demand[2] == pytest.approx(ideal[5], rel=1e-12) and not contact.any()


@pytest.mark.parametrize("model", ["accel", "lagrangian"])
def test_float_fast_paths_equal_motor_step(model: str) -> None:
    p = BoomParams(boom_density=0.36)
    rng = np.random.default_rng(3)
    f = MotorFloats(p, model, 0.1, 6)
    scale = np.asarray(p.torque_max) if model != "accel" else np.array([2.0, 2.0, 2.0])
    seen = 0
    for _ in range(300):
        x = np.concatenate(
            (rng.uniform(p.q_min, p.q_max), rng.uniform(-1, 1, 3) * np.asarray(p.qd_saturation))
        )
        if rng.random() < 0.4:
            x[2] = p.d_min
        u = rng.uniform(-1, 1, 3) * scale
        ref, contact, demand = motor_step(x, u, 0.1, p, model, 6)
        if model == "accel":
            got, kc = f.accel(x.tolist(), tuple(u.tolist()))
            np.testing.assert_array_equal(got, ref)
            np.testing.assert_array_equal(kc if kc is not None else (0, 0, 0), contact)
        else:
            res = f.torque(x.tolist(), tuple(u.tolist()))
            assert res is not None
            np.testing.assert_allclose(res[0], ref, rtol=1e-12, atol=1e-12)
            np.testing.assert_array_equal(res[1], contact)
            np.testing.assert_allclose(res[2], demand, rtol=1e-12, atol=1e-12)
        seen += int(np.count_nonzero(contact))
    assert seen > 20


@pytest.mark.parametrize("model", ["accel", "lagrangian"])
def test_sim_backend_motor_single_and_batched_equal_motor_step(model: str) -> None:
    p = BoomParams()
    rng = np.random.default_rng(4)
    n, substeps = 5, 4 if model != "accel" else 1
    x = np.concatenate((rng.uniform(p.q_min, p.q_max, (n, 3)), np.zeros((n, 3))), axis=1)
    x[:2, 2] = p.d_min
    batch = SimBackend(p, model, 0.1, substeps, num_envs=n)
    singles = [SimBackend(p, model, 0.1, substeps) for _ in range(n)]
    batch.reset(x)
    for s, xi in zip(singles, x, strict=True):
        s.reset(xi)
    scale = np.asarray(p.torque_max) if model != "accel" else np.array([3.0, 3.0, 3.0])
    for _ in range(8):
        u = rng.uniform(-1, 1, (n, 3)) * scale
        ref, contact, demand = motor_step(x, u, 0.1, p, model, substeps)
        xb, info = batch.step(u)
        same = np.testing.assert_array_equal if model == "accel" else np.testing.assert_allclose
        same(xb, ref)
        np.testing.assert_array_equal(info["contact"], contact)
        assert ("qd_demand" in info) == (model != "accel")
        for i, s in enumerate(singles):
            xs, si = s.step(u[i])
            same(xs, ref[i])
            np.testing.assert_array_equal(si["contact"], contact[i])
            if model != "accel":
                np.testing.assert_allclose(si["qd_demand"], demand[i], rtol=1e-12, atol=1e-12)
        x = ref


def test_motor_reset_clamps_into_the_range_and_the_caps() -> None:
    b = SimBackend()
    x = b.reset(np.array([4.0, 0.0, 0.01, 9.0, 0.0, -1.0]))
    np.testing.assert_allclose(x, [np.pi, 0.0, 0.05, P.qd_saturation[0], 0.0, -P.qd_saturation[2]])
    np.testing.assert_array_equal(b.state, x)
    ideal = SimBackend(plant="ideal")
    np.testing.assert_array_equal(
        ideal.reset(np.array([4.0, 0.0, 0.01, 9.0, 0.0, -1.0])), [4, 0, 0.01, 9, 0, -1]
    )
    with pytest.raises(ValueError, match="accepted"):
        SimBackend(plant="perfect")
