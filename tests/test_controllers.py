"""Controller behaviour on scenarios with known outcomes (issue: controllers and baselines)."""

import numpy as np
import pytest

import controllers
from controllers.base import ControlContext, Controller
from controllers.classical import option_defaults
from envs.core import PARALLEL_THRESHOLD, LeaderFollowerCore
from envs.randomize import RandomScenarioSpec, sample_scenario
from envs.scenarios import paper_scenario
from evaluation.rollout import rollout
from evaluation.scoring import episode_metrics
from policies import registry

PAPER = paper_scenario()
SPEC = RandomScenarioSpec()  # the default ranges, built once (each build parses paper.yaml)
MODEL_BASED = sorted(registry._CLASSES)  # the controllers of this issue (trained agents are tested apart)
CLASSICAL = [n for n in MODEL_BASED if n != "oracle"]


class _PaperRuns(dict):  # type: ignore[type-arg]
    """Each controller's paper-scenario run, made when a test first asks for it (most tests need a few)."""

    def __missing__(self, name: str):
        self[name] = rollout(controllers.make(name), [PAPER])
        return self[name]


@pytest.fixture(scope="module")
def paper_runs():
    return _PaperRuns()


def rmse_per_agent(traj):
    e = (traj.omega[1:, 0] - traj.target[1:, 0]).astype(float)
    return np.sqrt(np.mean(e ** 2, axis=(0, 2)))


def test_registry_and_protocol():
    assert {"neurorobust", "neurorobust-paper", "neurorobust-sp", "nominal-fl", "oracle", "pid", "adrc", "dob",
            "smc", "super-twisting"} <= set(controllers.available())
    for name in MODEL_BASED:
        assert isinstance(controllers.make(name), Controller)
    with pytest.raises(ValueError, match="no-such"):
        controllers.make("no-such")
    with pytest.raises(ValueError, match="gian"):
        controllers.make("pid", gian=3.0)
    assert only_oracle_reads_truth()


def only_oracle_reads_truth():
    return [n for n in MODEL_BASED if controllers.make(n).uses_ground_truth] == ["oracle"]


@pytest.mark.slow  # every controller's 60 s paper run (each new one also has its own paper test in the default tier)
def test_every_controller_runs_the_paper_scenario_without_diverging(paper_runs):
    for name in MODEL_BASED:
        traj = paper_runs[name]
        assert not traj.failed[0], (name, traj.reason[0])
        assert traj.valid_steps[0] == PAPER.num_steps
        assert np.all(np.isfinite(traj.omega))


def test_oracle_tracks_within_1e3(paper_runs):
    assert np.all(rmse_per_agent(paper_runs["oracle"]) < 1e-3)


def test_nominal_fl_disturbance_error_is_d_over_k(paper_runs):
    k = option_defaults("nominal-fl")["k"]
    traj = paper_runs["nominal-fl"]
    window = (traj.time >= 35.0) & (traj.time < 40.0)  # settled part of the [30, 40) window
    e = (traj.omega[window, 0, 0, 0] - traj.target[window, 0, 0, 0]).astype(float)
    assert np.mean(e) == pytest.approx(7.5 / k, rel=0.10)
    left = (traj.omega[window, 0, 0, 1] - traj.target[window, 0, 0, 1]).astype(float)
    assert abs(np.mean(left)) < 0.1 * 7.5 / k  # the left wheel is not disturbed


def test_nominal_fl_with_model_section_7_gain_reproduces_its_numbers():
    traj = rollout(controllers.make("nominal-fl", k=20.0), [PAPER])
    e = (traj.omega[1:, 0, 0] - traj.target[1:, 0, 0]).astype(float)
    rmse = np.sqrt(np.mean(e ** 2, axis=0))
    np.testing.assert_allclose(rmse, [0.17, 0.10], rtol=0.1)  # docs/model.md §7
    assert 0.005 < np.nanmax(np.abs(traj.tau)) < 0.007  # peak torques ≈ 6 mN·m


# the series-parallel law's paper-scenario gains (its protocol gains, γ = 0.06, learn slower: 2.8x on the paper)
@pytest.mark.parametrize("name", ["neurorobust", "neurorobust-sp-papertuned"])
def test_neurorobust_beats_nominal_fl_by_four_and_estimates_b(paper_runs, name):
    ours, base = rmse_per_agent(paper_runs[name]), rmse_per_agent(paper_runs["nominal-fl"])
    assert np.all(ours <= 0.25 * base), (ours, base)  # leader and follower
    traj = paper_runs[name]
    est, true = traj.estimate[1:, 0].astype(float), traj.lumped[1:, 0].astype(float)
    err = np.sqrt(np.mean((est - true) ** 2, axis=0))
    scale = np.sqrt(np.mean(true ** 2, axis=0))
    assert np.all(err < 0.1 * scale), (err, scale)  # b̂ follows the lumped uncertainty
    window = (traj.time >= 32.0) & (traj.time < 40.0)  # and the step disturbance in particular
    assert np.mean(est[window[1:], 0, 0] - true[window[1:], 0, 0]) == pytest.approx(0.0, abs=0.2)


def test_neurorobust_is_the_paper_form():
    from controllers.rhonn import RHONN

    policy = controllers.make("neurorobust")
    policy.act(np.zeros((1, 1, 8)) + 5.0)
    assert isinstance(policy.net, RHONN) and policy.net.form == "paper"
    assert controllers.make("neurorobust-paper").options == policy.options  # an alias, not a second policy
    assert "neurorobust-paper" not in registry.available(aliases=False)


@pytest.mark.parametrize("name", MODEL_BASED)
def test_reset_gives_identical_episodes(name):
    policy = controllers.make(name)
    scenario = sample_scenario(5).truncate(3.0)
    a = rollout(policy, [scenario])
    b = rollout(policy, [scenario])
    for field in ("omega", "tau", "estimate"):
        np.testing.assert_array_equal(getattr(a, field), getattr(b, field))


def _same(batch, single, b):
    for field in ("omega", "tau", "estimate", "target"):
        np.testing.assert_array_equal(getattr(batch, field)[:, b], getattr(single, field)[:, 0])
    assert batch.failed[b] == single.failed[0]


def _batch_equals_one_at_a_time(n: int, every: int) -> None:
    """``n`` randomized episodes in one batch against every ``every``-th of them run alone."""
    scenarios = [sample_scenario(s, SPEC).truncate(1.0) for s in range(n)]
    policy = controllers.make("neurorobust")
    batch = rollout(policy, scenarios)
    for b in range(0, len(scenarios), every):
        _same(batch, rollout(policy, [scenarios[b]]), b)


def test_batch_of_250_randomized_scenarios_equals_25_of_them_one_at_a_time():
    """The single-threaded kernel's largest batches (the multi-threaded one's JIT costs 30 s: slow tests)."""
    assert 250 < PARALLEL_THRESHOLD
    _batch_equals_one_at_a_time(250, every=10)


@pytest.mark.slow
def test_batch_of_1000_randomized_scenarios_equals_one_at_a_time():
    """1,000 episodes in one batch on the multi-threaded kernel (every thread numba has) against each alone."""
    from envs import core

    assert 1000 >= PARALLEL_THRESHOLD
    core.set_threads(core.max_threads())  # 'auto' would stay on one thread until its JIT pays
    try:
        _batch_equals_one_at_a_time(1000, every=1)
    finally:
        core.set_threads(None)


@pytest.mark.parametrize("name", [n for n in MODEL_BASED if n != "neurorobust"])
def test_batch_equals_single_for_every_controller(name):
    scenarios = [sample_scenario(s, SPEC).truncate(1.0) for s in range(40)]
    policy = controllers.make(name)
    batch = rollout(policy, scenarios)
    for b in range(0, 40, 3):
        _same(batch, rollout(policy, [scenarios[b]]), b)


@pytest.mark.parametrize("name", CLASSICAL)
def test_controllers_know_only_the_nominal_plant(name):
    """Same observations, different true plants: a controller that cannot see the plant acts the same."""
    from envs.params import PlantParams

    nominal = paper_scenario().truncate(0.05)
    heavy = nominal.replace(params=PlantParams(M=6.6, d=0.08, J=2e-5))
    taus = []
    for scenario in (nominal, heavy):
        policy = controllers.make(name, ControlContext.from_scenario(scenario))
        taus.append(rollout(policy, [scenario]).tau[1])  # the first action: observations are identical at t = 0
    np.testing.assert_array_equal(taus[0], taus[1])
    oracle = [rollout(controllers.make("oracle"), [s]).tau[1] for s in (nominal, heavy)]
    assert not np.array_equal(oracle[0], oracle[1])  # the one that reads ground truth does see it


def test_a_diverging_policy_is_a_failure_not_a_crash():
    class Wild:
        name = "wild"
        uses_ground_truth = False
        estimate = None

        def reset(self, seed=None):
            pass

        def act(self, obs, truth=None):
            out = np.ones(obs.shape[:2] + (2,))
            out[..., 1] = -1.0  # full differential torque: the wheels run away
            return out

    traj = rollout(Wild(), [PAPER.replace(omega_max=30.0)])
    assert traj.failed[0] and "diverged" in traj.reason[0]
    rec = episode_metrics(traj, 0)
    assert rec["failed"] and np.isnan(rec["score"])


def test_bad_options_and_observations_raise():
    with pytest.raises(ValueError, match="k"):
        controllers.make("nominal-fl", k=float("nan"))
    with pytest.raises(ValueError, match=r"\(B, n, 8\)"):
        controllers.make("pid").act(np.zeros((2, 8)))
    with pytest.raises(ValueError, match="ground truth"):
        controllers.make("oracle").act(np.zeros((1, 2, 8)))


@pytest.mark.parametrize("name", MODEL_BASED)
def test_resetting_one_episode_of_a_batch_equals_restarting_it_alone(name):
    scenarios = [sample_scenario(s).truncate(1.0) for s in (11, 12, 13)]
    core = LeaderFollowerCore(scenarios, 3)
    core.reset(seeds=[0, 1, 2])
    batched = controllers.make(name)
    alone = [(LeaderFollowerCore([s], 1), controllers.make(name)) for s in scenarios]
    for b, (c, _) in enumerate(alone):
        c.reset(seeds=[b])
    got, want = [], []
    for k in range(60):
        if k == 30:  # episode 1 ends and restarts; the others run on
            core.reset(indices=[1])
            batched.reset([1])
            alone[1][0].reset()
            alone[1][1].reset()
        truth = core.truth if batched.uses_ground_truth else None
        got.append(batched.act(core.obs, truth))
        core.step(got[-1])
        row = []
        for c, ctl in alone:
            row.append(ctl.act(c.obs, c.truth if ctl.uses_ground_truth else None)[0])
            c.step(row[-1][None])
        want.append(np.stack(row))
    np.testing.assert_array_equal(np.stack(got), np.stack(want))


def _step_scenario(**changes):
    """Constant wheel speeds (an arc) with the paper's 7.5 rad/s² step on the right wheel from 1 s on."""
    from envs.reference_kinds import ConstantWheels
    from envs.scenarios import Event, Scenario

    spec = dict(name="step", duration=4.0, followers=0, reference=ConstantWheels((6.0, 4.0)),
                events=(Event(1.0, 4.0, disturbance=(7.5, 0.0)),))
    spec.update(changes)
    return Scenario(**spec)


def _settled_error(name, scenario, **options):
    """Mean error (R, L) of the leader over the last second of the disturbance window [rad/s]."""
    traj = rollout(controllers.make(name, ControlContext.from_scenario(scenario), **options), [scenario])
    e = (traj.omega - traj.target)[:, 0, 0].astype(float)
    return e[traj.time >= scenario.duration - 1.0].mean(axis=0)


@pytest.mark.parametrize("name", ["pid", "dob", "adrc", "super-twisting", "neurorobust"])
def test_laws_with_integral_action_reject_the_step_with_zero_steady_error(name):
    assert np.all(np.abs(_settled_error(name, _step_scenario())) < 1e-3)


def test_nominal_fl_and_smc_keep_the_steady_error_their_gains_predict():
    scenario = _step_scenario()
    k = option_defaults("nominal-fl")["k"]
    np.testing.assert_allclose(_settled_error("nominal-fl", scenario), [7.5 / k, 0.0], atol=2e-3)
    g = option_defaults("smc")
    # k s + η sat(s/φ) = 7.5: inside the boundary layer a P law of gain k + η/φ, outside it η is spent first
    inside = 7.5 / (g["k"] + g["eta"] / g["phi"])
    predicted = inside if inside < g["phi"] else (7.5 - g["eta"]) / g["k"]
    np.testing.assert_allclose(_settled_error("smc", scenario), [predicted, 0.0], atol=2e-3)


def test_pid_anti_windup_keeps_the_recovery_from_overshooting():
    """A saturated disturbance (3 mN·m cannot hold 7.5 rad/s²) winds a plain integrator up."""
    from envs.reference_kinds import ConstantWheels
    from envs.scenarios import Event

    scenario = _step_scenario(duration=6.0, torque_limit=0.003, reference=ConstantWheels((5.0, 5.0)),
                              events=(Event(1.0, 3.0, disturbance=(7.5, 0.0)),))
    undershoot = {}
    for label, t_track in (("anti-windup", option_defaults("pid")["t_track"]), ("none", 1e12)):
        traj = rollout(controllers.make("pid", ControlContext.from_scenario(scenario), t_track=t_track), [scenario])
        e = (traj.omega - traj.target)[:, 0, 0, 0].astype(float)
        assert e[(traj.time >= 1.0) & (traj.time < 3.0)].max() > 1.0  # saturated: the step is not held
        undershoot[label] = -e[traj.time >= 3.0].min()
    assert undershoot["anti-windup"] < 0.1 * undershoot["none"] and undershoot["none"] > 3.0, undershoot


def test_the_nolearn_ablation_is_neurorobust_with_frozen_weights(paper_runs):
    nolearn, full = controllers.make("neurorobust-nolearn"), controllers.make("neurorobust")
    assert {k: v for k, v in nolearn.options.items() if k != "gamma"} == \
        {k: v for k, v in full.options.items() if k != "gamma"}
    assert nolearn.options["gamma"] == 0.0 and option_defaults("neurorobust-nolearn")["gamma"] == 0.0
    with pytest.raises(ValueError, match="gamma is fixed at 0"):
        controllers.make("neurorobust-nolearn", gamma=10.0)
    traj = rollout(nolearn, [paper_scenario()])
    W, g = nolearn.net.W, nolearn.options
    assert np.all(W[..., 0, :] == 0.0) and np.all(W[..., 5:, :] == 0.0)  # no constant or quadratic terms learned
    assert np.all(W[..., 1, 0] == g["lam"] * g["s_z"]) and np.all(W[..., 2, 1] == g["lam"] * g["s_z"])  # still W₀
    ours, learned, base = (rmse_per_agent(t) for t in (traj, paper_runs["neurorobust"], paper_runs["nominal-fl"]))
    assert np.all(learned < ours) and np.all(ours < 0.25 * base)  # structure gives most, learning the rest


@pytest.mark.slow
def test_lp_weights_stay_bounded_where_the_plain_gradient_law_drifts():
    """Ten minutes of a persistent disturbance and sensor noise (σ-modification and projection)."""
    from envs.scenarios import Event

    scenario = paper_scenario().replace(name="drift", duration=600.0, sensor_noise=0.05, followers=0,
                                        events=(Event(0.0, 600.0, disturbance=(5.0, -3.0)),))
    growth = {}
    for name in ("neurorobust", "neurorobust-lp"):
        core = LeaderFollowerCore(scenario, 1)
        core.reset(seeds=[0])
        policy = controllers.make(name, ControlContext.from_scenario(scenario))
        norms = []
        for k in range(scenario.num_steps):
            core.step(policy.act(core.obs))
            if (k + 1) % 6000 == 0:
                norms.append(float(np.sqrt(np.sum((policy.net.W - policy.net.W0) ** 2))))
        growth[name] = norms
    assert growth["neurorobust"][-1] > 1.8 * growth["neurorobust"][0]  # the plain law drifts (19.5 → 41 in 10 min)
    lp = growth["neurorobust-lp"]
    assert max(lp[1:]) < 1.15 * lp[1] and max(lp) < option_defaults("neurorobust-lp")["w_max"], growth


def test_lp_survives_two_steps_of_delay_where_the_paper_form_does_not():
    nominal = paper_scenario().replace(events=(), measurement_delay=2)
    lp = episode_metrics(rollout(controllers.make("neurorobust-lp"), [nominal]), 0)
    paper = episode_metrics(rollout(controllers.make("neurorobust"), [nominal]), 0)
    assert not lp["failed"] and lp["score"] < 0.05
    assert paper["failed"] or paper["score"] > 1.0


def test_the_rhonn_learns_through_its_constant_term():
    """What learning adds to b̂ on the paper scenario is carried by the bias weight, not by the quadratic terms."""
    core = LeaderFollowerCore(PAPER, 1)
    core.reset(seeds=[0])
    policy = controllers.make("neurorobust")
    parts = []
    for _ in range(PAPER.num_steps):
        core.step(policy.act(core.obs))
        net = policy.net
        if net._zeta is not None:
            parts.append(net._zeta[0, 0][:, None] * (net.W[0, 0] - net.W0[0, 0]))  # (terms, wheels) [rad/s²]
    c = np.array(parts)
    rms = np.sqrt(np.mean(c ** 2, axis=0))
    total = np.sqrt(np.mean(c.sum(axis=1) ** 2, axis=0))
    assert np.all(rms[0] >= 0.95 * total)  # the constant term
    assert np.all(rms[5:] < 1e-2) and np.all(total > 5.0)  # the quadratic terms contribute nothing
