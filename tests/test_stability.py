"""The sampled-loop stability analysis behind neurorobust-lp (controllers/stability.py)."""

import numpy as np
import pytest

from controllers.stability import characteristic, gain_ratio_bound, spectral_radius

DT = 0.01


@pytest.mark.parametrize("delay, c_star", [(0, 2.0), (1, 1.0), (2, (np.sqrt(5) - 1) / 2)])
def test_an_ideal_one_step_estimator_has_the_classical_bounds(delay, c_star):
    """p₀ = 0, p = 0 and (almost) no feedback: the estimation loop z^D (z − 1) + r = 0 alone."""
    assert gain_ratio_bound(0.0, 0.0, 1e-3, DT, delay) == pytest.approx(c_star, rel=2e-3)


@pytest.mark.parametrize("p", [0.5, 0.8])
@pytest.mark.parametrize("delay, c_star", [(0, 2.0), (1, 1.0), (2, (np.sqrt(5) - 1) / 2)])
def test_a_filter_pole_buys_a_factor_one_over_one_minus_p(p, delay, c_star):
    """(1 − p)·r < c*(D): the issue's condition for a filtered ideal estimate."""
    assert gain_ratio_bound(0.0, p, 1e-3, DT, delay) == pytest.approx(c_star / (1 - p), rel=2e-3)


def test_the_polynomial_reduces_to_the_estimation_loop_without_feedback():
    for delay in (0, 1, 2):
        p, r = 0.7, 1.3
        full = np.polynomial.Polynomial(characteristic(0.0, p, 0.0, DT, r, delay))
        z = np.polynomial.Polynomial([0.0, 1.0])
        expected = z * (z - 1) * (z ** delay * (z - 1) + (1 - p) * r)  # the z − 1 root: the plant's integrator
        assert np.allclose((full - expected).coef, 0.0, atol=1e-12)


@pytest.mark.slow  # end to end, seconds long: the slow tier (.ci/run runs it)
def test_more_delay_never_helps_and_a_slower_filter_always_helps():
    for p0 in (0.5, 0.85):
        bounds = [[gain_ratio_bound(p0, p, 14.0, DT, d) for d in (0, 1, 2)] for p in (0.0, 0.5, 0.8, 0.9)]
        for row in bounds:
            assert row[0] >= row[1] >= row[2]
        for d in range(3):
            assert [b[d] for b in bounds] == sorted(b[d] for b in bounds)
    assert spectral_radius(0.5, 0.0, 14.0, DT, 1.0, 2) > 1.0  # the frozen paper RHONN: two steps of delay fail


def _late_error(r, delay, gamma, gain_rate=0.0):
    """RMS wheel-speed error [rad/s] over the last 2 s of a 10 s arc, actuator gain × r, ``delay`` steps.

    ``gain_rate`` = 0 by default: the fixed-gain loop, the one the analysis models (None: the registry's).
    """
    import dataclasses

    import controllers
    from controllers.base import ControlContext
    from envs.reference_kinds import ConstantWheels
    from envs.scenarios import Scenario
    from evaluation.rollout import rollout

    scenario = Scenario(name="arc", duration=10.0, followers=0, reference=ConstantWheels((6.0, 4.0)),
                        measurement_delay=delay)
    context = ControlContext.from_scenario(scenario)
    # The controller believes the torque limit is 1/r of the real one: every torque reaches the plant × r.
    context = dataclasses.replace(context, torque_limit=context.torque_limit / r)
    options = {"gamma": gamma} if gain_rate is None else {"gamma": gamma, "gain_rate": gain_rate}
    traj = rollout(controllers.make("neurorobust-lp", context, **options), [scenario])
    e = (traj.omega - traj.target)[:, 0, 0].astype(float)
    return float(np.sqrt(np.mean(e[-200:] ** 2)))


@pytest.mark.parametrize("delay", [1, 2])
def test_the_bound_holds_on_the_real_plant(delay):
    """Frozen weights (γ = 0), the loop the analysis models: just inside it tracks, just outside it oscillates
    until the actuator saturates."""
    from controllers.classical import option_defaults

    g = option_defaults("neurorobust-lp")
    bound = gain_ratio_bound(1 - g["lam"] * DT, g["p"], g["k"], DT, delay)
    assert _late_error(0.97 * bound, delay, 0.0) < 1e-3
    assert _late_error(1.03 * bound, delay, 0.0) > 0.3


def test_the_tuned_design_keeps_its_margins_with_learning_on():
    """The learning law erodes the linear margins by at most 15 % (the fixed-gain loop, identifier off)."""
    from controllers.classical import option_defaults

    g = option_defaults("neurorobust-lp")
    for delay in (1, 2):
        bound = gain_ratio_bound(1 - g["lam"] * DT, g["p"], g["k"], DT, delay)
        assert _late_error(0.85 * bound, delay, g["gamma"]) < 1e-2, delay


def test_the_gain_identifier_carries_the_loop_back_inside_the_region():
    """Two steps of delay at twice the fixed-gain bound: with the identifier on it tracks, frozen it oscillates."""
    from controllers.classical import option_defaults

    g = option_defaults("neurorobust-lp")
    bound = gain_ratio_bound(1 - g["lam"] * DT, g["p"], g["k"], DT, 2)
    assert _late_error(2.0 * bound, 2, g["gamma"], gain_rate=None) < 2e-2
    assert _late_error(2.0 * bound, 2, g["gamma"]) > 0.3
