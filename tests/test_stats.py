"""Seeds pooled right: k copies of a model score that model; IQM, CIs, P(improvement), profiles as in rliable.

``rliable.metrics`` (``aggregate_iqm``, ``probability_of_improvement``) is called directly.  ``rliable.library``
(the stratified bootstrap, ``get_interval_estimates``, ``create_performance_profile``) imports ``arch``, and
rliable 1.2.0 requires ``arch<8``, whose last release (7.2) does not import under pandas 3; where it does not
import, :func:`_rliable_bootstrap` is rliable's own definition written out (``rliable/library.py``,
``StratifiedBootstrap.update_indices`` with ``task_bootstrap=True``: tasks drawn with replacement, and for every
(run, task) cell a run drawn with replacement; percentile interval; ``run_score_deviation``: the fraction of
runs × tasks above τ), and the test that calls the library itself is skipped.
"""

from __future__ import annotations

from importlib.metadata import version

import numpy as np
import pytest
from rliable import metrics

from evaluation import paired
from evaluation.aggregate import crossed_bootstrap, iqm, profile, seed_means, summarize
from evaluation.leaderboard import table

RNG = np.random.default_rng(7)
SCORES = RNG.lognormal(-4.5, 0.8, 70)  # one model's 70 episode scores (a suite's spread of difficulty)


def _rec(policy: str, member: str, k: int, score: float) -> dict:
    return {"policy": policy, "member": member, "kind": "RL", "suite": "t", "task": "wheel_speed",
            "scenario": f"s{k}", "scenario_hash": f"s{k}", "seed": 0, "agent": "leader", "failed": False,
            "score": score, "reference_rms": 7.0, "window_error": score, "episode_collisions": 0,
            "scenario_spec": {"omega_max": 100.0},
            "dimension": None, "value": None,
            "metrics": {"rmse_mean": score, "peak_error": [0.0, 0.0], "control_energy": 0.0,
                        "torque_variation": [0.0, 0.0]}}


def _rliable_bootstrap(scores: np.ndarray, func, reps: int, seed: int = 0) -> np.ndarray:
    """rliable's ``get_interval_estimates(..., task_bootstrap=True, method="percentile")``: ``scores`` (runs, tasks)."""
    rs = np.random.RandomState(seed)
    n, m = scores.shape
    runs = rs.choice(n, (reps, n, m), replace=True)
    tasks = rs.choice(m, (reps, 1, m), replace=True)
    draws = [func(scores[r, t]) for r, t in zip(runs, tasks, strict=True)]
    return np.percentile(np.array(draws), [2.5, 97.5], axis=0)


# k copies of one model ---------------------------------------------------------------------------------------------

def test_three_copies_of_a_model_score_exactly_its_iqm_with_a_ci_no_narrower() -> None:
    one = summarize(SCORES, np.zeros(70, bool))
    three = summarize(np.tile(SCORES, 3), np.zeros(210, bool), [f"seed{j}" for j in range(3) for _ in range(70)],
                      episodes=[k for _ in range(3) for k in range(70)])
    assert one["iqm"] == three["iqm"] == iqm(SCORES)  # bit for bit: pooling 210 values would trim another share
    assert iqm(np.tile(SCORES, 3)) != iqm(SCORES)  # what the old pooling scored
    for name in ("iqm_ci", "mean_ci", "cvar_ci", "success_ci"):
        assert three[name][0] <= one[name][0] and three[name][1] >= one[name][1], name
    assert three["cvar"] == one["cvar"] and three["mean"] == one["mean"]
    assert three["group_iqm"] == [iqm(SCORES)] * 3


def test_three_copies_in_a_leaderboard_rank_and_compare_as_the_model() -> None:
    records = [_rec("alone", "alone", k, v) for k, v in enumerate(SCORES)]
    records += [_rec("copies", f"copies@seed{j}", k, v) for j in range(3) for k, v in enumerate(SCORES)]
    rows = {r["policy"]: r for r in table(records, "t", tolerance=10.0)}
    assert rows["copies"]["iqm"] == rows["alone"]["iqm"] and rows["copies"]["iqm_ci"] == rows["alone"]["iqm_ci"]
    assert rows["copies"]["cvar"] == rows["alone"]["cvar"]
    c = paired.compare(records, "t", "copies", "alone")
    assert c["p_better"] == 0.5 and c["delta_iqm"] == 0.0 and c["delta_iqm_ci"] == (0.0, 0.0)
    assert paired.verdict(c) == "equivalent"


def test_seed_means_of_equal_values_are_those_values() -> None:
    x = RNG.lognormal(-4, 1, 10_000)
    assert np.mean(np.stack([x, x, x]), axis=0).tolist() != x.tolist()  # the naive mean rounds
    assert seed_means(np.stack([x, x, x], axis=1)).tolist() == x.tolist()
    counts = np.array([[3.0, 0.0, 0.0], [1.0, 1.0, 1.0], [0.0, 2.0, 1.0]])
    assert (seed_means(np.stack([x, x, x], axis=1), counts) == x[None, :]).all()


def test_a_seed_that_differs_everywhere_widens_the_interval() -> None:
    """Crossed: a seed bad on every episode moves the whole resample; a within-task (stratified) draw averages it."""
    spread = np.stack([SCORES * f for f in (0.8, 1.0, 1.25)], axis=1)
    ours = crossed_bootstrap(spread, resamples=4000)["iqm"]
    theirs = _rliable_bootstrap(seed_means(spread)[None, :], metrics.aggregate_iqm, 4000)
    assert ours[1] - ours[0] > 1.2 * (theirs[1] - theirs[0])


# rliable cross-checks ---------------------------------------------------------------------------------------------

def test_iqm_is_rliables_aggregate_iqm() -> None:
    m = RNG.lognormal(-4, 1, (70, 3))
    assert iqm(SCORES) == pytest.approx(metrics.aggregate_iqm(SCORES[None, :]), rel=1e-12)
    s = summarize(m.T.ravel(), np.zeros(210, bool), [f"s{j}" for j in range(3) for _ in range(70)],
                  episodes=[k for _ in range(3) for k in range(70)])
    # the mean over runs per task, then rliable's IQM over the tasks
    assert s["iqm"] == pytest.approx(metrics.aggregate_iqm(m.mean(axis=1)[None, :]), rel=1e-12)


def test_iqm_ci_is_rliables_stratified_bootstrap_over_tasks() -> None:
    ours = crossed_bootstrap(SCORES[:, None], resamples=5000)["iqm"]
    theirs = _rliable_bootstrap(SCORES[None, :], metrics.aggregate_iqm, 5000)
    width = theirs[1] - theirs[0]
    assert abs(ours[0] - theirs[0]) < 0.08 * width and abs(ours[1] - theirs[1]) < 0.08 * width  # Monte Carlo error


def test_probability_of_improvement_is_rliables() -> None:
    x = RNG.lognormal(-4, 1, (40, 3))
    y = x * RNG.lognormal(0.1, 0.3, (40, 1))  # correlated with x episode by episode, as on a suite
    y = np.concatenate([y, RNG.lognormal(-4, 1, (40, 1))], axis=1)[:, :2]
    records = [_rec("x", f"x@seed{j}", k, x[k, j]) for j in range(3) for k in range(40)]
    records += [_rec("y", f"y@seed{j}", k, y[k, j]) for j in range(2) for k in range(40)]
    c = paired.compare(records, "t", "x", "y")
    # rliable: higher is better and scores are (runs, tasks); here lower is better
    assert c["p_better"] == pytest.approx(metrics.probability_of_improvement(-x.T, -y.T), abs=1e-12)


def test_performance_profile_is_rliables_score_distribution() -> None:
    m = RNG.lognormal(-4, 1, (60, 3))
    taus = np.geomspace(1e-3, 0.2, 25)
    curve, band = profile(m, taus, resamples=3000)
    np.testing.assert_allclose(curve, [np.mean(-m > -t) for t in taus], atol=1e-12)  # run_score_deviation
    one_curve, one_band = profile(m[:, :1], taus, resamples=3000)
    theirs = _rliable_bootstrap(-m[:, :1].T, lambda s: np.array([np.mean(s > -t) for t in taus]), 3000)
    assert np.abs(one_band - theirs).max() < 0.04  # Monte Carlo error of a fraction's 2.5 % and 97.5 % quantiles
    assert (band[0] <= curve + 1e-12).all() and (curve <= band[1] + 1e-12).all()


def test_rliables_own_library_agrees_where_it_imports() -> None:
    arch, pandas = (int(version(p).split(".")[0]) for p in ("arch", "pandas"))
    if arch < 8 and pandas >= 3:  # arch 7 fails on pandas 3's deprecate_kwarg (a TypeError at import, after seconds)
        pytest.skip(f"rliable.library needs arch<8, and arch {version('arch')} does not import under pandas "
                    f"{version('pandas')}; its definitions are written out in _rliable_bootstrap")
    from rliable import library

    np.random.seed(0)  # rliable draws from numpy's global state
    _, ci = library.get_interval_estimates({"a": SCORES[None, :]}, lambda s: np.array([metrics.aggregate_iqm(s)]),
                                           task_bootstrap=True, reps=5000)
    ours = crossed_bootstrap(SCORES[:, None], resamples=5000)["iqm"]
    width = ci["a"][1, 0] - ci["a"][0, 0]
    assert abs(ours[0] - ci["a"][0, 0]) < 0.08 * width and abs(ours[1] - ci["a"][1, 0]) < 0.08 * width


@pytest.mark.slow
def test_three_copies_of_ppo_seed_0_on_the_robustness_suite_score_its_iqm() -> None:
    """The issue's check: ``ppo@seed0``'s robustness episodes as a three-seed policy of identical copies."""
    from evaluation.suites import load_suite
    from harness.runner import RunConfig, Runner

    records = Runner(RunConfig(["ppo@seed0"], [load_suite("robustness")], seeds=3)).run()
    copies = [{**r, "policy": "copies", "member": f"copies@seed{j}"} for j in range(3) for r in records]
    rows = {r["policy"]: r for r in table(records + copies, "robustness")}
    one, three = rows["ppo@seed0"], rows["copies"]
    assert three["iqm"] == one["iqm"] and three["episodes"] == 3 * one["episodes"]
    assert three["iqm_ci"][0] <= one["iqm_ci"][0] and three["iqm_ci"][1] >= one["iqm_ci"][1]
