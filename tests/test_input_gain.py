"""The input-gain identifier of neurorobust-lp (controllers/input_gain.py)."""

import dataclasses
from typing import Any

import numpy as np
import pytest

import controllers
import policies.registry
from controllers.base import ControlContext
from controllers.classical import option_defaults
from controllers.input_gain import scale_modes, to_modes, to_wheels
from controllers.stability import gain_ratio_bound
from envs.core import LeaderFollowerCore
from envs.dynamics import input_matrix
from envs.fields import TRUTH
from envs.params import PlantParams
from envs.reference_kinds import ConstantWheels
from envs.scenarios import Scenario, paper_scenario
from evaluation.rollout import rollout
from evaluation.scoring import episode_metrics


def test_every_plant_input_matrix_is_diagonal_in_modes():
    """A and An share the eigenvectors (1, 1) and (1, −1): the mismatch is two scalars per robot."""
    rng = np.random.default_rng(0)
    nominal = PlantParams.paper_nominal()
    for _ in range(20):
        params = dataclasses.replace(nominal, M=nominal.M * rng.uniform(0.3, 3), d=nominal.d * rng.uniform(0.3, 2),
                                     J=nominal.J * rng.uniform(0.5, 5))
        A = input_matrix(params)
        for mode in np.eye(2):
            image = to_modes(A @ to_wheels(mode))
            assert abs(image[1 - int(np.argmax(mode))]) < 1e-9 * abs(image).max()
    v = rng.normal(size=(5, 3, 2))
    assert np.allclose(to_wheels(to_modes(v)), v)
    assert np.allclose(scale_modes(v, np.array([2.0, 2.0])), 2 * v)


def _arc(delay: int, noise: float, gain: float, **options):
    """60 s on a constant arc, actuator gain × ``gain`` (the controller believes the limit is 1/gain of the real one).

    Returns the policy, whether it diverged, θ̂ at every step of the last 30 s ``(3000, 2)`` (common,
    differential) and the RMS tracking error [rad/s] over those 30 s.
    """
    scenario = Scenario(name="arc", duration=60.0, followers=0, reference=ConstantWheels((6.0, 4.0)),
                        measurement_delay=delay, sensor_noise=noise)
    context = ControlContext.from_scenario(scenario)
    context = dataclasses.replace(context, torque_limit=context.torque_limit / gain)
    policy: Any = controllers.make("neurorobust-lp", context, **options)
    core = LeaderFollowerCore(scenario, 1)
    core.reset(seeds=[0])
    theta: list[np.ndarray] = []
    sq: list[float] = []
    with np.errstate(all="ignore"):
        for k in range(scenario.num_steps):
            core.step(policy.act(core.obs))
            if core.terminated[0]:
                return policy, True, np.array(theta), float("inf")
            if k >= scenario.num_steps - 3000:
                theta.append(policy.gains.theta[0, 0].copy())
                sq.append(float(np.mean((core.truth[0, 0, TRUTH.omega] - core.truth[0, 0, TRUTH.target]) ** 2)))
    return policy, False, np.array(theta), float(np.sqrt(np.mean(sq)))


def _bound() -> float:
    g = option_defaults("neurorobust-lp")
    return gain_ratio_bound(1 - g["lam"] * 0.01, g["p"], g["k"], 0.01, 2)


def test_beyond_the_region_it_detunes_until_the_loop_is_back_inside():
    """No noise, two steps of delay, r = 1.5 × the fixed-gain bound: θ̂ rises until r/θ̂ is inside, and stops there.

    (That the loop then tracks, where the fixed-gain one oscillates, is tests/test_stability.py's.)
    """
    r = 1.5 * _bound()
    _, failed, theta, _ = _arc(2, 0.0, r)
    assert not failed
    assert np.all(r / theta[-1] < _bound()) and np.all(theta[-1] <= 1.05 * r), theta[-1]


def test_sensor_noise_does_not_push_the_estimate_past_the_true_ratio():
    """Lag two: the regressor is independent of the noise in its target, so noise moves θ̂ toward r, not beyond."""
    _, failed, theta, _ = _arc(2, 0.05, 2.5)
    assert not failed
    mean = theta.mean(axis=0)
    assert np.all(mean > 0.75 * 2.5) and np.all(mean < 1.05 * 2.5), mean


@pytest.mark.slow  # end to end, seconds long: the slow tier (.ci/run runs it)
def test_without_delay_it_leaves_the_design_as_it_is():
    """No delay, nominal gain, the family's largest noise: the fits stay below 1 but for brief excursions."""
    _, failed, theta, error = _arc(0, 0.05, 1.0)
    _, failed_fixed, _, error_fixed = _arc(0, 0.05, 1.0, gain_rate=0.0)
    assert not failed and not failed_fixed
    assert np.all(theta.mean(axis=0) < 1.03), theta.mean(axis=0)
    assert error == pytest.approx(error_fixed, rel=0.03)


@pytest.mark.slow  # end to end, seconds long: the slow tier (.ci/run runs it)
@pytest.mark.parametrize("delay, d_scale", [(2, 0.55), (2, 0.45), (1, 0.4)])  # r_d ≈ 3.3, 4.9, 6.3
def test_the_heldout_corners_track_with_the_identifier_and_fail_without(delay, d_scale):
    """The heldout failure's conditions (two steps of delay, d × 0.55) and beyond, to the family's d × 0.4."""
    paper = paper_scenario()
    params = dataclasses.replace(paper.params, d=paper.params.d * d_scale)
    scenario = paper.replace(measurement_delay=delay, params=params, events=())
    with np.errstate(all="ignore"):
        ours = episode_metrics(rollout(controllers.make("neurorobust-lp"), [scenario]), 0)
        fixed = episode_metrics(rollout(controllers.make("neurorobust-lp-fixedgain"), [scenario]), 0)
    assert not ours["failed"] and ours["score"] < 0.15, ours["score"]
    assert fixed["failed"] or fixed["score"] > 1.0


@pytest.mark.slow  # end to end, seconds long: the slow tier (.ci/run runs it)
def test_the_fixed_gain_ablation_is_neurorobust_lp_without_the_identifier():
    """Same tuned gains, Θ̂ = I: the law and the RHONN see the torque as sent; gain_rate is refused."""
    scenario = paper_scenario().replace(sensor_noise=0.02, measurement_delay=1)
    a = rollout(controllers.make("neurorobust-lp", gain_rate=0.0), [scenario])
    policy = controllers.make("neurorobust-lp-fixedgain")
    b = rollout(policy, [scenario])
    assert np.array_equal(a.omega, b.omega) and np.all(policy.gains.theta == 1.0)
    assert {k: v for k, v in policy.options.items() if k != "gain_rate"} == \
        {k: v for k, v in option_defaults("neurorobust-lp").items() if k != "gain_rate"}
    with pytest.raises(ValueError, match="gain_rate is fixed"):
        controllers.make("neurorobust-lp-fixedgain", gain_rate=0.1)
    assert policies.registry.kind("neurorobust-lp-fixedgain") == "neuro-robust (ablation: input gain fixed at An)"
