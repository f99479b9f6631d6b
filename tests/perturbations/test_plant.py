"""Plant-side perturbations change the dynamics the way their docstrings claim (and not at level 0)."""

from __future__ import annotations

import numpy as np
import pytest

from reachboom_gym.backends import SimBackend
from reachboom_gym.model import BoomParams, gravity_torque, jacobian, mass_diagonal
from reachboom_gym.perturbations import (
    ComputedTorqueBackend,
    DelayBackend,
    DeployRateBackend,
    FrictionBackend,
    ParameterMismatchBackend,
    PushBackend,
)

MARS = BoomParams.with_gravity("mars")
# A pose with a large gravity load on theta2 and the boom (theta2 = -0.6 rad, 1.2 m out).
POSE = np.array([0.3, -0.6, 1.2, 0.0, 0.0, 0.0])


def _hold(backend: ComputedTorqueBackend, steps: int = 30) -> np.ndarray:
    backend.reset(POSE)
    for _ in range(steps):
        x, _ = backend.step(np.zeros(3))
    return x


def test_computed_torque_with_exact_model_tracks_accel_commands() -> None:
    # the inner loop's tracking, compared on the paper's plant (no speed caps or stops to run into)
    ct = ComputedTorqueBackend(MARS, MARS, dt=0.1, plant="ideal")
    sim = SimBackend(MARS, "accel", 0.1, plant="ideal")
    ct.reset(POSE)
    sim.reset(POSE)
    rng = np.random.default_rng(1)
    for _ in range(40):
        u = rng.uniform(-1, 1, 3) * np.array([0.075, 0.075, 0.5])
        xc, info = ct.step(u)
        xs, _ = sim.step(u)
    assert info["torque_saturated_steps"] == 0
    # the torque plant follows the double integrator to within the inner loop's hold error
    np.testing.assert_allclose(xc, xs, atol=2e-3)


def test_inner_loop_model_error_leaves_the_predicted_gravity_offset() -> None:
    err = 0.5
    belief = MARS.replace(
        boom_density=MARS.boom_density * err, ee_mass=MARS.ee_mass * err, gravity=MARS.gravity * err
    )
    x = _hold(ComputedTorqueBackend(MARS, belief, dt=0.1))
    exact = _hold(ComputedTorqueBackend(MARS, MARS, dt=0.1))
    np.testing.assert_allclose(exact, POSE, atol=1e-9)  # exact model: holds the pose
    # steady offset e = -(G - G_hat) / (M_hat Kp), Kp = 400: the boom sags under the gravity it misses
    dg = gravity_torque(POSE[:3], MARS) - gravity_torque(POSE[:3], belief)
    predicted = -dg / (mass_diagonal(POSE[:3], belief, "lagrangian") * 400.0)
    np.testing.assert_allclose(x[:3] - POSE[:3], predicted, rtol=0.1, atol=1e-5)
    assert np.max(np.abs(predicted)) > 1e-3


def test_torque_limit_saturates_and_the_boom_cannot_hold() -> None:
    earth = BoomParams()
    ct = ComputedTorqueBackend(earth, earth, dt=0.1)
    ct.reset(np.array([0.0, -1.2, 1.9, 0.0, 0.0, 0.0]))  # nearly horizontal, far out: G > 1.5 N*m
    assert np.abs(gravity_torque(np.array([0.0, -1.2, 1.9]), earth)[1]) > 1.5
    for _ in range(5):
        x, info = ct.step(np.zeros(3))
    assert info["torque_saturated_steps"] > 0
    assert abs(x[1] + 1.2) > 0.01 and abs(max(info["torque_peak"][:2]) - 1.5) < 1e-12


def test_parameter_mismatch_draws_signs_per_seed() -> None:
    b = ParameterMismatchBackend(0.3, MARS, dt=0.1)
    seen = set()
    for seed in range(12):
        b.reseed(seed)
        b.reset(POSE)
        s = b.signs
        seen.add(s)
        np.testing.assert_allclose(b.plant_params.boom_density, MARS.boom_density * (1 + 0.3 * s[0]))
        np.testing.assert_allclose(b.plant_params.ee_mass, MARS.ee_mass * (1 + 0.3 * s[1]))
        b.reseed(seed)
        b.reset(POSE)
        assert b.signs == s  # reproducible
    assert len(seen) == 4
    assert b.model_params == MARS  # the inner loop keeps the nominal model
    # the plant differs: holding the pose leaves an offset
    b.reseed(0)
    x = _hold(b)
    assert np.max(np.abs(x[:3] - POSE[:3])) > 1e-4


def test_gravity_mismatch_lighter_plant_rises() -> None:
    # over-compensated (zero-g plant, Mars compensation): the boom moves against gravity on theta2
    x = _hold(ComputedTorqueBackend(MARS.replace(gravity=0.0), MARS, dt=0.1))
    g = gravity_torque(POSE[:3], MARS)
    assert np.sign(x[1] - POSE[1]) == np.sign(g[1])  # the surplus G_hat pushes along +dV/dq: uphill
    assert abs(x[1] - POSE[1]) > 1e-3


def test_friction_sticks_slips_and_stops_without_reversal() -> None:
    c = np.array([0.01, 0.02, 0.1])
    b = FrictionBackend(SimBackend(model="accel"), viscous=0.0, coulomb=c)
    b.reset(np.zeros(6) + np.r_[0, 0, 0.5, 0, 0, 0])
    x, _ = b.step(0.9 * c)  # below stiction: stays at rest
    np.testing.assert_array_equal(x[3:], 0.0)
    x, _ = b.step(np.array([0.05, -0.05, 0.3]))  # above: starts with a - c sign(a)
    np.testing.assert_allclose(x[3:], 0.1 * (np.array([0.05, -0.05, 0.3]) - c * np.sign([1, -1, 1])))
    v = x[3:].copy()
    for _ in range(50):  # released: decelerates at c and stops; never reverses
        x, _ = b.step(np.zeros(3))
        assert np.all(x[3:] * v >= -1e-15)
    np.testing.assert_allclose(x[3:], 0.0, atol=1e-12)
    bv = FrictionBackend(SimBackend(model="accel"), viscous=2.0, coulomb=0.0)
    bv.reset(np.r_[0, 0, 0.5, 0.1, 0.1, 0.1])
    x, info = bv.step(np.zeros(3))
    np.testing.assert_allclose(x[3:], 0.1 - 0.1 * 2.0 * 0.1)  # viscous: a = -b v
    assert info["friction_accel"] == pytest.approx([0.2, 0.2, 0.2])


def test_delay_shifts_the_command_sequence() -> None:
    rng = np.random.default_rng(0)
    us = rng.normal(size=(12, 3)) * 0.05
    x0 = np.r_[0, 0, 0.5, 0, 0, 0]
    for k in (0, 1, 3):
        d = DelayBackend(SimBackend(model="accel"), k)
        ref = SimBackend(model="accel")
        d.reset(x0)
        ref.reset(x0)
        xs_d = [d.step(u)[0] for u in us]
        xs_r = [ref.step(u)[0] for u in np.vstack((np.zeros((k, 3)), us))[: len(us)]]
        np.testing.assert_allclose(xs_d, xs_r, atol=0)


def test_deploy_rate_cap() -> None:
    cap = 0.17 / 1.5
    b = DeployRateBackend(SimBackend(model="accel"), cap)
    free = SimBackend(model="accel")
    x0 = np.r_[0, 0, 0.2, 0, 0, 0]
    b.reset(x0)
    free.reset(x0)
    u = np.array([0.05, 0.05, 0.5])
    for _ in range(20):
        x, info = b.step(u)
        xf, _ = free.step(u)
        assert x[5] <= cap + 1e-12
    assert info["deploy_rate_limited"] and x[5] == pytest.approx(cap)
    assert xf[5] > 0.17  # the uncapped plant is faster than the hardware
    np.testing.assert_allclose(x[[0, 1, 3, 4]], xf[[0, 1, 3, 4]])  # gimbals untouched
    for _ in range(20):
        x, _ = b.step(-u)
    assert x[5] >= -cap - 1e-12


def test_push_applies_the_impulse_law_once_in_the_window() -> None:
    p = PushBackend(SimBackend(model="accel"), 0.05, BoomParams(), window=(1.0, 3.0))
    p.reseed(7)
    x = p.reset(np.r_[0.2, -0.3, 1.0, 0, 0, 0])
    jumps = []
    for k in range(1, 40):
        prev = x
        x, info = p.step(np.zeros(3))
        if "push" in info:
            jumps.append(k)
            dqd = x[3:] - prev[3:]
            imp = np.asarray(info["push"])
            assert np.linalg.norm(imp) == pytest.approx(0.05)
            np.testing.assert_allclose(
                mass_diagonal(x[:3], BoomParams(), "lagrangian") * dqd, jacobian(x[:3]).T @ imp, atol=1e-12
            )
    assert len(jumps) == 1 and 10 <= jumps[0] <= 30
    first = (p.push_step, p.direction.copy())
    p.reseed(7)
    p.reset(np.r_[0.2, -0.3, 1.0, 0, 0, 0])
    assert p.push_step == first[0] and np.array_equal(p.direction, first[1])
    p.reseed(8)
    p.reset(np.r_[0.2, -0.3, 1.0, 0, 0, 0])
    assert not np.array_equal(p.direction, first[1])


def test_bad_arguments_raise() -> None:
    sim = SimBackend(model="accel")
    with pytest.raises(ValueError, match="delay steps"):
        DelayBackend(sim, -1)
    with pytest.raises(ValueError, match="v_max"):
        DeployRateBackend(sim, 0.0)
    with pytest.raises(ValueError, match="coulomb"):
        FrictionBackend(sim, 0.0, -1.0)
    with pytest.raises(ValueError, match="accel"):
        FrictionBackend(SimBackend(model="lagrangian"), 0.0, 0.1)
    with pytest.raises(ValueError, match="fraction"):
        ParameterMismatchBackend(1.5)
    with pytest.raises(ValueError, match="inner_steps"):
        ComputedTorqueBackend(inner_steps=0)


def test_the_motor_torque_plant_holds_its_stops_and_saturates_its_speeds() -> None:
    """plant='motor': a boom heavier than the inner loop believes sags onto d_min and is held there
    (contact -1 on d3, no rate into the stop); the ideal plant sinks through it. Rates never pass the
    motors' no-load speeds."""

    heavy = MARS.replace(boom_density=MARS.boom_density * 1.3, ee_mass=MARS.ee_mass * 1.3)
    start = np.array([0.0, 0.0, MARS.d_min, 0.0, 0.0, 0.0])
    ideal = ComputedTorqueBackend(heavy, MARS, dt=0.1, plant="ideal")
    motor = ComputedTorqueBackend(heavy, MARS, dt=0.1, plant="motor")
    ideal.reset(start)
    motor.reset(start)
    xi, info_i = ideal.step(np.zeros(3))
    xm, info_m = motor.step(np.zeros(3))
    assert xi[2] < MARS.d_min and "contact" not in info_i
    assert xm[2] == MARS.d_min and xm[5] >= 0.0
    assert info_m["contact"].dtype == np.int8 and info_m["contact"].tolist() == [0, 0, -1]
    # lifted off the stop, the contact clears
    for _ in range(5):
        xm, info_m = motor.step(np.array([0.0, 0.0, 0.5]))
    assert xm[2] > MARS.d_min and info_m["contact"].tolist() == [0, 0, 0]
    # a gimbal driven hard in zero-g: the ideal plant passes the no-load speed, the motor plant does not
    zero = BoomParams.with_gravity("zero")
    sat = zero.qd_saturation
    fast_i = ComputedTorqueBackend(zero, zero, dt=0.1, omega=20.0, plant="ideal")
    fast_m = ComputedTorqueBackend(zero, zero, dt=0.1, plant="motor")
    for b in (fast_i, fast_m):
        b.reset(np.array([-3.0, 0.0, 0.3, 0.0, 0.0, 0.0]))
    peak_i = peak_m = 0.0
    for _ in range(8):
        peak_i = max(peak_i, fast_i.step(np.array([50.0, 0.0, 0.0]))[0][3])
        peak_m = max(peak_m, fast_m.step(np.array([50.0, 0.0, 0.0]))[0][3])
    assert peak_i > 1.2 * sat[0] and peak_m == pytest.approx(sat[0], rel=1e-12)
    with pytest.raises(ValueError, match="unknown plant .soft.; accepted"):
        ComputedTorqueBackend(MARS, MARS, plant="soft")
