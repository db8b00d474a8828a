"""Physics against known answers (docs/model.md §1 checks, integrator accuracy and order)."""

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from envs.core import LeaderFollowerCore
from envs.dynamics import drift, input_matrix, kinetic_energy, rk4_step, wheel_accel
from envs.params import PlantParams
from envs.reference_kinds import reference_from_mapping
from envs.scenarios import paper_scenario

P = PlantParams.paper_nominal()


def test_straight_line_has_no_drift():
    w = np.array([[3.0, 3.0], [-2.0, -2.0], [7.5, 7.5]])
    np.testing.assert_array_equal(drift(w, P), 0.0)


def test_drift_is_skew_energy_is_conserved_by_the_flow():
    rng = np.random.default_rng(0)
    w = rng.normal(size=(100, 2)) * 5
    acc = wheel_accel(w, np.zeros(2), P)
    inertia = np.array([[P.m1, P.m2], [P.m2, P.m1]])
    power = np.einsum("bi,ij,bj->b", w, inertia, acc)
    np.testing.assert_allclose(power, 0.0, atol=1e-12)


def test_signs_right_row_gets_plus_omega_L_term():
    # docs/model.md §1: the right wheel's equation gets +V(ωL − ωR)ωL (before the inertia inverse).
    w = np.array([1.0, 3.0])
    inertia = np.array([[P.m1, P.m2], [P.m2, P.m1]])
    lhs = inertia @ wheel_accel(w, np.zeros(2), P)
    np.testing.assert_allclose(lhs, P.V * (w[1] - w[0]) * np.array([w[1], -w[0]]), rtol=1e-12)


def test_zero_torque_energy_conserved_to_fourth_order():
    w0 = np.array([-1.0, 3.0])  # docs/model.md's diverging example when the signs are wrong
    e0 = kinetic_energy(w0, P)
    errors = []
    for h in (0.2, 0.1, 0.05, 0.025, 0.001):
        w = w0.copy()
        for _ in range(int(round(20.0 / h))):
            w = rk4_step(w, np.zeros(2), P, h)
        errors.append(abs(kinetic_energy(w, P) - e0))
    assert np.all(np.isfinite(w)) and np.all(np.abs(w) < 4.0)  # bounded: no sign error
    assert errors[-1] < 1e-12 * e0  # the env's 1 ms step: conserved to round-off
    orders = np.log2(np.array(errors[:3]) / np.array(errors[1:4]))
    assert np.all(np.abs(orders - 4.0) < 0.3), orders


def _zoh_reference(w0, torque, dt, steps, params, dist=(0.0, 0.0)):
    """solve_ivp (rtol 1e-10) of the same problem: torque held on each control interval."""
    w = np.array(w0, dtype=float)
    out = [w.copy()]
    for k in range(steps):
        tau = torque(k * dt)
        sol = solve_ivp(lambda t, y, tau=tau: wheel_accel(y, tau, params, dist), (0, dt), w, method="DOP853",
                        rtol=1e-12, atol=1e-12)
        w = sol.y[:, -1]
        out.append(w.copy())
    return np.array(out)


def torque_signal(t):
    return np.array([4e-3 * np.sin(2.0 * t), -3e-3 * np.cos(3.0 * t) + 1e-3])


def test_rk4_matches_solve_ivp_under_time_varying_torque_and_converges_at_order_4():
    dt, steps = 0.01, 300
    ref = _zoh_reference([2.0, 6.0], torque_signal, dt, steps, P)
    errs = []
    for n_sub in (1, 2, 4, 8):
        h = dt / n_sub
        w = np.array([2.0, 6.0])
        traj = [w.copy()]
        for k in range(steps):
            tau = torque_signal(k * dt)
            for _ in range(n_sub):
                w = rk4_step(w, tau, P, h)
            traj.append(w.copy())
        errs.append(np.max(np.abs(np.array(traj) - ref)))
    assert errs[-1] < 1e-9, errs
    orders = np.log2(np.array(errs[:-1]) / np.array(errs[1:]))
    assert np.all(np.abs(orders - 4.0) < 0.3), orders


@pytest.mark.parametrize("physics_dt", [0.001, 0.0025])
def test_env_kernel_matches_solve_ivp_including_events(physics_dt):
    """The compiled kernel integrates the scheduled plant (mass change, disturbance) to RK4 accuracy."""
    scenario = paper_scenario().replace(physics_dt=physics_dt, duration=2.0, events=(
        *paper_scenario().events[:0],
    ))
    from envs.scenarios import Event

    scenario = scenario.replace(events=(Event(0.5, 1.0, "all", (("M", 4.4),)),
                                        Event(1.2, 1.6, "all", (), (7.5, -2.0))))
    core = LeaderFollowerCore(scenario, 1)
    core.reset(seeds=[0])
    w = core.state[0, 0, :2].copy()
    dt = scenario.control_dt
    limit = scenario.torque_limit
    ref = [w.copy()]
    got = [w.copy()]
    for k in range(scenario.num_steps):
        a = torque_signal(k * dt) / limit
        core.step(np.array([[a, a]]))
        got.append(core.state[0, 0, :2].copy())
        t0 = k * dt
        params = PlantParams(M=4.4) if 0.5 <= t0 < 1.0 else P
        dist = (7.5, -2.0) if 1.2 <= t0 < 1.6 else (0.0, 0.0)
        rhs = lambda t, y, a=a, params=params, dist=dist: wheel_accel(y, a * limit, params, dist)  # noqa: E731
        sol = solve_ivp(rhs, (0, dt), ref[-1], method="DOP853",
                        rtol=1e-12, atol=1e-12)
        ref.append(sol.y[:, -1])
    err = np.max(np.abs(np.array(got) - np.array(ref)))
    assert err < 1e-7, err


def test_pose_integration_matches_solve_ivp():
    """Simpson pose integration over each control step against the full (ω, x, y, θ) ODE."""
    scenario = paper_scenario().replace(duration=5.0, events=())
    core = LeaderFollowerCore(scenario, 1)
    core.reset(seeds=[0])
    R, L = P.R, P.L
    y0 = np.concatenate([core.state[0, 0, :2], core.state[0, 0, 2:5]])
    dt, limit = scenario.control_dt, scenario.torque_limit
    y = y0.copy()
    for k in range(scenario.num_steps):
        a = torque_signal(k * dt) / limit
        core.step(np.array([[a, a]]))

        def f(t, s, a=a):
            acc = wheel_accel(s[:2], a * limit, P)
            v = R * (s[0] + s[1]) / 2
            return [acc[0], acc[1], v * np.cos(s[4]), v * np.sin(s[4]), R * (s[0] - s[1]) / (2 * L)]

        y = solve_ivp(f, (0, dt), y, method="DOP853", rtol=1e-12, atol=1e-12).y[:, -1]
    np.testing.assert_allclose(core.state[0, 0], y, atol=1e-8)


def test_straight_line_kinematics():
    ref = reference_from_mapping({"kind": "constant", "wheel_speeds": [5.0, 5.0]})
    scenario = paper_scenario().replace(reference=ref, events=(), duration=3.0)
    core = LeaderFollowerCore(scenario, 1)
    core.reset(seeds=[0])
    y0, th0 = core.state[0, 0, 3], core.state[0, 0, 4]
    for _ in range(scenario.num_steps):
        core.step(np.zeros((1, 2, 2)))
    np.testing.assert_allclose(core.state[0, :, 0:2], 5.0, rtol=0, atol=1e-12)
    assert core.state[0, 0, 3] == pytest.approx(y0, abs=1e-12)
    assert core.state[0, 0, 4] == pytest.approx(th0, abs=1e-12)
    assert core.state[0, 0, 2] == pytest.approx(P.R * 5.0 * 3.0, rel=1e-12)


def test_input_matrix_matches_wheel_accel():
    tau = np.array([1e-3, -2e-3])
    acc = wheel_accel(np.array([4.0, 4.0]), tau, P)
    np.testing.assert_allclose(acc, input_matrix(P) @ tau, rtol=1e-12)
