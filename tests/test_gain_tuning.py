"""The one tuning protocol of the classical gains (agents/gain_tuning.py, issue 30 item 4)."""

import numpy as np
import pytest
import yaml

import agents.training
import controllers
from agents.gain_tuning import TUNABLE, Protocol, comparison_table, gains_record, tunable, tune
from agents.training import validation_scenarios
from agents.tuning import SEARCH_TRIALS
from controllers import classical
from controllers.base import INFORMATION_TIERS, ControlContext
from controllers.search_space import BANDWIDTH_CEILING
from controllers.sliding_mode import SMC
from envs.randomize import HELDOUT_SEEDS, VALIDATION_SEEDS
from evaluation.rollout import rollout
from evaluation.scoring import episode_metrics
from policies import registry

TINY = Protocol(trials=2, episodes=2)


@pytest.mark.slow  # end to end, seconds long: the slow tier (.ci/run runs it)
def test_the_protocol_is_deterministic_reads_only_validation_seeds_and_writes_a_file_that_loads(
        monkeypatch, tmp_path):
    drawn = []
    sample = agents.training.sample_scenario

    def recording(seed, spec):
        drawn.append(seed)
        return sample(seed, spec)

    monkeypatch.setattr(agents.training, "sample_scenario", recording)
    first, again = tune("nominal-fl", TINY), tune("nominal-fl", TINY)
    assert first.gains == again.gains and first.trials == again.trials
    assert first.validation_iqm == again.validation_iqm and np.isfinite(first.validation_iqm)
    assert len(first.trials) == 2 and 5.0 <= first.gains["k"] <= BANDWIDTH_CEILING
    assert drawn and set(drawn) <= set(VALIDATION_SEEDS[:2]) and not set(drawn) & set(HELDOUT_SEEDS)
    # another seed samples other gains: the seed is what makes it deterministic
    assert tune("nominal-fl", Protocol(trials=2, episodes=2, seed=1)).trials[0]["params"] != first.trials[0]["params"]
    path = tmp_path / "gains.yaml"
    path.write_text(yaml.safe_dump(gains_record([first], TINY)))
    monkeypatch.setattr(classical, "GAINS_FILE", path)
    classical.tuned_gains.cache_clear()
    try:
        assert controllers.make("nominal-fl").options["k"] == first.gains["k"]
        assert classical.tuning("nominal-fl") == TINY.text() and "2 validation episodes x 2 trials" in TINY.text()
    finally:
        classical.tuned_gains.cache_clear()


def test_the_first_trial_is_the_incumbent_clipped_into_the_range():
    result = tune("smc", Protocol(trials=1, episodes=1), start={"k": 10.0, "eta": 7.0, "phi": 0.35})
    assert result.trials[0]["params"] == {"k": 10.0, "eta": 5.0, "phi": 0.1}  # η ends at 5 rad/s², φ at 0.1 rad/s


def test_every_tunable_controller_declares_its_space_and_runs_protocol_gains():
    assert Protocol().trials == SEARCH_TRIALS == 8  # the RL search's budget (docs/results/tuning/ppo_trials.md)
    for name in TUNABLE:
        cls = tunable(name)
        gains = classical.tuned_gains()[name]
        assert set(gains) == set(cls.search_space), name
        assert all(cls.search_space[k].contains(v) for k, v in gains.items()), (name, gains)
        assert classical.tuning(name).startswith(Protocol().text()), name
    # the paper form's unfiltered estimate cannot stand the family's two steps of delay (docs/controllers.md)
    assert classical.tuning("neurorobust").endswith("no trial admissible, paper-scenario gains kept")
    for name in ("oracle", "neurorobust-nolearn", "neurorobust-lp-fixedgain", "pid-papertuned", "no-such"):
        with pytest.raises(ValueError, match="declares no search space"):
            tunable(name)


def test_every_row_states_its_information_tier_and_tuning():
    for name in classical.CLASSES:
        assert registry.information(name) in INFORMATION_TIERS, name
        assert registry.tuning(name), name
    assert registry.information("oracle") == "ground truth"
    assert registry.information("nominal-fl") == "nominal model"
    assert registry.information("neurorobust-lp") == "identified online"
    assert registry.information("formation:neurorobust") == "identified online"
    assert registry.tuning("neurorobust-lp-fixedgain") == f"neurorobust-lp's gains ({Protocol().text()})"


def test_papertuned_rows_run_the_frozen_paper_gains_which_differ_from_the_protocols():
    assert classical.PAPER_TUNED
    for base in classical.PAPER_TUNED:
        name = base + classical.PAPER_TUNED_SUFFIX
        paper = classical.paper_gains()[base]
        options = controllers.make(name).options
        assert {k: options[k] for k in paper} == paper, name
        assert any(options[k] != controllers.make(base).options[k] for k in tunable(base).search_space), name
        assert registry.kind(name).endswith("(ablation: gains tuned on the paper scenario alone)")
        assert registry.tuning(name) == "paper scenario, grid + refinement"
    # the protocol kept these paper gains: no duplicate row (neurorobust-lp's previous gains were not the paper
    # scenario's but its own grid's on 100 validation scenarios: no row either)
    for base in set(TUNABLE) - {*classical.PAPER_TUNED, "neurorobust-lp"}:
        assert base + classical.PAPER_TUNED_SUFFIX not in classical.CLASSES
        if base not in classical.paper_gains():  # lqi, mpc, l1-adaptive came after the paper-scenario procedure
            continue
        assert all(controllers.make(base).options[k] == v for k, v in classical.paper_gains()[base].items()
                   if k in tunable(base).search_space), base


class _SMCProbe(SMC):
    """smc counting the control steps where the sliding variable is outside the boundary layer."""

    outside = 0
    steps = 0

    def _control(self, omega, ref, ref_dot, last_tau, truth):
        s = omega - ref
        self.outside += int(np.sum(np.abs(s) > self.opt("phi")))
        self.steps += s.size
        return super()._control(omega, ref, ref_dot, last_tau, truth)


def test_the_tuned_smc_is_a_sliding_mode_design_not_nominal_fl():
    """Issue 33 item 9: the switching term saturates often, and the law is not a proportional one in disguise."""
    g = classical.option_defaults("smc")
    scenarios = validation_scenarios(4)
    context = ControlContext.from_scenario(scenarios[0])
    probe = _SMCProbe(context, **{k: g[k] for k in ("k", "eta", "phi")})
    smc = rollout(probe, scenarios, [0] * 4)
    assert probe.outside > 0.2 * probe.steps, probe.outside / probe.steps  # η sgn(s), not the layer's slope
    linear = rollout(controllers.make("nominal-fl", context, k=g["k"] + g["eta"] / g["phi"]), scenarios, [0] * 4)
    ours = np.array([episode_metrics(smc, b)["score"] for b in range(4)])
    theirs = np.array([episode_metrics(linear, b)["score"] for b in range(4)])
    assert np.all(np.abs(ours - theirs) > 0.05 * theirs), (ours, theirs)


@pytest.mark.slow  # end to end, seconds long: the slow tier (.ci/run runs it)
def test_the_comparison_table_scores_both_gain_sets_or_says_they_are_the_same():
    table = comparison_table(["nominal-fl", "smc"], classical.tuned_gains(), classical.paper_gains(),
                             Protocol(trials=1, episodes=2))
    header, _, fl, smc = table.splitlines()
    assert header.count("validation IQM") == 2 and fl.endswith("the same | | | |")
    assert "phi = 0.35" in smc and f"phi = {classical.tuned_gains()['smc']['phi']:g}" in smc
    assert all(cell.strip() for cell in smc.strip("|").split("|")), smc
