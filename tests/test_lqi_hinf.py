"""The python-control designs ``lqi`` and ``hinf`` (issue 31): their laws against their designs, and on scenarios."""

import numpy as np
import pytest

import controllers
from controllers.base import ControlContext
from controllers.hinf import BACK_OFF, Hinf, hinf_design
from controllers.lqi import LQI, lqi_design, lqi_transfer
from controllers.stability import linear_loop_radius
from envs.fields import OBS
from envs.randomize import sample_scenario
from envs.reference_kinds import ConstantWheels
from envs.scenarios import Event, Scenario, paper_scenario
from evaluation.rollout import rollout
from evaluation.scoring import episode_metrics

DT = 0.01
WIDE = ControlContext(control_dt=DT, torque_limit=1e3)  # no saturation: the linear law alone


def _obs(omega: np.ndarray, ref: np.ndarray) -> np.ndarray:
    """Observations (1, 1, 8): measured ω and a constant reference r (ṙ = 0, last action unused)."""
    obs = np.zeros((1, 1, OBS.size))
    obs[0, 0, OBS.omega], obs[0, 0, OBS.ref] = omega, ref
    return obs


def _closed_loop(policy, omega0: np.ndarray, ref: np.ndarray, steps: int) -> tuple[np.ndarray, np.ndarray]:
    """Run ``policy`` on the sampled nominal model ω⁺ = ω + Δ (b_n(ω) + An τ): errors e and the law's u [rad/s²]."""
    omega, errors, inputs = omega0.astype(float), [], []
    for _ in range(steps):
        tau = policy.act(_obs(omega, ref))[0, 0] * policy.context.torque_limit
        accel = policy.model.drift(omega) + policy.model.accel(tau)
        errors.append(omega - ref)
        inputs.append(accel)  # u: the law's a = ṙ − b_n + u makes ω̇ = u on this model (ṙ = 0)
        omega = omega + DT * accel
    return np.array(errors), np.array(inputs)


def test_lqi_closed_loop_poles_equal_the_designed_ones():
    """The loop the controller closes on its model, identified from its own trajectory, has dlqr's poles."""
    q_int, q_err = 2.0e5, 30.0
    K, poles, A, B = lqi_design(DT, q_int, q_err)
    np.testing.assert_allclose(np.sort_complex(np.linalg.eigvals(A - B @ K)), np.sort_complex(poles), atol=1e-12)
    assert np.all(np.abs(poles) < 1)
    num, den = lqi_transfer(DT, q_int, q_err)  # the same poles through the transfer-function route
    char = np.polynomial.polynomial.polyadd(np.polynomial.polynomial.polymul(den, [-1.0, 1.0]), DT * num)
    np.testing.assert_allclose(np.sort_complex(np.polynomial.polynomial.polyroots(char)), np.sort_complex(poles),
                               atol=1e-9)
    assert linear_loop_radius(num, den, DT, 1.0, 0) == pytest.approx(np.max(np.abs(poles)))
    policy = LQI(WIDE, q_int=q_int, q_err=q_err)
    e, _ = _closed_loop(policy, np.array([6.3, 3.5]), np.array([6.0, 4.0]), 40)
    z = np.concatenate([np.zeros((1, 2)), DT * np.cumsum(e, axis=0)[:-1]])  # the sampled integral the law holds
    for w in range(2):
        x = np.stack([z[:, w], e[:, w]], axis=1)  # (z, e) per step
        M = np.linalg.lstsq(x[:-1], x[1:], rcond=None)[0].T  # x⁺ = M x
        np.testing.assert_allclose(np.sort_complex(np.linalg.eigvals(M)), np.sort_complex(poles), atol=1e-6)


def test_lqi_with_per_episode_weights_equals_each_run_alone():
    scenarios = [sample_scenario(s).truncate(1.0) for s in (3, 4)]
    weights = np.array([1.0e5, 4.0e5]).reshape(-1, 1, 1)
    batch = rollout(LQI(ControlContext.from_scenario(scenarios[0]), q_int=weights), scenarios)
    for b, scenario in enumerate(scenarios):
        alone = rollout(LQI(ControlContext.from_scenario(scenario), q_int=float(weights[b, 0, 0])), [scenario])
        np.testing.assert_array_equal(batch.tau[:, b], alone.tau[:, 0])
    assert not np.array_equal(batch.tau[:, 0], batch.tau[:, 1])


def test_hinf_closed_loop_norm_is_below_gamma_and_gamma_below_one():
    import control

    d = Hinf(ControlContext()).design
    assert d.gamma == pytest.approx(BACK_OFF * d.optimal) and d.gamma < 1
    assert control.norm(d.closed_loop, p="inf") <= d.gamma * (1 + 1e-6)  # ‖[W₁S; W₂KS; W₃T]‖∞ < γ
    assert np.all(d.closed_loop.poles().real < 0)


def test_hinf_sampled_loop_is_stable_over_the_gain_range_and_delays_it_was_designed_for():
    """1 + r K(z) Δ/(z − 1) z^−D = 0 has every root inside the unit circle for r in [0.5, 3], D ≤ 2 (and not r = 6)."""
    num, den = hinf_design(DT, 0.5, 3.0, 2.0, 9.0, 2.0).transfer()

    def radius(r: float, delay: int) -> float:
        return linear_loop_radius(num, den, DT, r, delay)

    for delay in (0, 1, 2):
        for r in np.linspace(0.5, 3.0, 11):
            assert radius(r, delay) < 1, (r, delay)
    assert radius(6.0, 2) > 1  # the guarantee is the range's, not unconditional


def test_hinf_runs_its_sampled_controller():
    """Unsaturated, the law's u is the discrete K(z) driven by ε = r − ω (lsim of the design)."""
    from scipy.signal import dlsim

    policy = Hinf(WIDE)
    e, u = _closed_loop(policy, np.array([6.4, 3.7]), np.array([6.0, 4.0]), 60)
    d = policy.design
    for w in range(2):
        _, y, _ = dlsim((d.A, d.B[:, None], d.C[None], [[d.D]], DT), -e[:, w])
        np.testing.assert_allclose(u[:, w], y[:, 0], rtol=1e-9, atol=1e-9)
    assert np.max(np.abs(e[-1])) < 0.05 * np.max(np.abs(e[0]))  # and it converges


def test_hinf_refuses_weights_it_cannot_meet_and_per_episode_arrays_in_one_line():
    with pytest.raises(ValueError, match="cannot be met"):
        Hinf(ControlContext(), bandwidth=40.0)
    with pytest.raises(ValueError, match="gain_min < gain_max"):
        Hinf(ControlContext(), gain_min=3.0, gain_max=2.0)
    with pytest.raises(ValueError, match="one number"):
        Hinf(ControlContext(), bandwidth=np.array([5.0, 6.0]).reshape(-1, 1, 1))
    with pytest.raises(ValueError, match="q_int > 0"):
        controllers.make("lqi", q_int=0.0).act(np.zeros((1, 1, OBS.size)))


@pytest.fixture(scope="module")
def paper_scores():
    scenario = paper_scenario()
    out = {}
    for name in ("lqi", "hinf", "nominal-fl"):
        traj = rollout(controllers.make(name, ControlContext.from_scenario(scenario)), [scenario])
        assert not traj.failed[0], (name, traj.reason[0])
        out[name] = episode_metrics(traj, 0)["score"]
    return out


def test_lqi_and_hinf_track_the_paper_scenario(paper_scores):
    """Neither diverges; both hold at most half of nominal FL's RMSE (its integral action against the events)."""
    for name in ("lqi", "hinf"):
        assert paper_scores[name] < 0.5 * paper_scores["nominal-fl"], paper_scores


def _saturating(limit: float) -> Scenario:
    """The paper's 7.5 rad/s² step on one wheel for 2 s, under a torque limit that cannot hold it."""
    return Scenario(name="saturate", duration=6.0, followers=0, reference=ConstantWheels((5.0, 5.0)),
                    torque_limit=limit, events=(Event(1.0, 3.0, disturbance=(7.5, 0.0)),))


class _PlainHinf(Hinf):
    anti_windup = False


@pytest.mark.parametrize("name", ["lqi", "hinf"])
def test_anti_windup_keeps_the_recovery_from_overshooting_under_a_low_torque_limit(name):
    scenario = _saturating(0.003)
    context = ControlContext.from_scenario(scenario)
    with_aw = controllers.make(name, context)
    plain = LQI(context, t_track=1e12) if name == "lqi" else _PlainHinf(context)
    undershoot = {}
    for label, policy in (("anti-windup", with_aw), ("none", plain)):
        traj = rollout(policy, [scenario])
        e = (traj.omega - traj.target)[:, 0, 0, 0].astype(float)
        assert e[(traj.time >= 1.0) & (traj.time < 3.0)].max() > 1.0  # saturated: the step is not held
        assert np.nanmax(np.abs(traj.tau)) <= 0.003 + 1e-12  # the limit is respected
        undershoot[label] = -e[traj.time >= 3.0].min()
    assert undershoot["anti-windup"] < 0.1 * undershoot["none"] and undershoot["none"] > 3.0, undershoot


@pytest.mark.parametrize("name", ["lqi", "hinf"])
def test_batched_equals_each_episode_run_alone(name):
    scenarios = [sample_scenario(s).truncate(1.0) for s in range(6)]
    policy = controllers.make(name)
    batch = rollout(policy, scenarios)
    for b, scenario in enumerate(scenarios):
        alone = rollout(policy, [scenario])
        for field in ("omega", "tau", "estimate"):
            np.testing.assert_array_equal(getattr(batch, field)[:, b], getattr(alone, field)[:, 0])


@pytest.mark.parametrize("name", ["formation:lqi", "formation:hinf"])
def test_formation_over_each_acts(name):
    import policies
    from envs.scenarios import load_scenario

    scenario = load_scenario("formation").truncate(0.5)
    traj = rollout(policies.make(name, ControlContext.from_scenario(scenario)), [scenario])
    assert not traj.failed[0] and np.all(np.isfinite(traj.tau[1:]))  # row 0 is the start, before any action


@pytest.mark.parametrize("name", ["lqi", "hinf"])
def test_the_real_plant_holds_the_linear_gain_margin_at_two_steps_of_delay(name):
    """Just inside the sampled loop's bound (D = 2) a 10 s arc tracks; just outside it does not."""
    import dataclasses

    from controllers.classical import option_defaults
    from controllers.stability import linear_gain_ratio_bound

    g = option_defaults(name)
    num, den = (lqi_transfer(DT, g["q_int"], g["q_err"]) if name == "lqi" else
                hinf_design(DT, *(float(g[k]) for k in ("gain_min", "gain_max", "delay", "bandwidth", "ms")))
                .transfer())
    bound = linear_gain_ratio_bound(num, den, DT, 2)
    scenario = Scenario(name="arc", duration=10.0, followers=0, reference=ConstantWheels((6.0, 4.0)),
                        measurement_delay=2)
    last = {}
    for label, r in (("inside", 0.9 * bound), ("outside", 1.1 * bound)):
        context = ControlContext.from_scenario(scenario)
        context = dataclasses.replace(context, torque_limit=context.torque_limit / r)  # the plant gets r × τ
        with np.errstate(all="ignore"):
            traj = rollout(controllers.make(name, context), [scenario])
        e = (traj.omega - traj.target)[-200:, 0, 0].astype(float)
        last[label] = np.inf if traj.failed[0] else float(np.sqrt(np.mean(e ** 2)))
    assert last["inside"] < 0.05 < last["outside"], (bound, last)
