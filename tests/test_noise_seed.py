"""A scenario's ``seed`` key reaches the core: its noise realizations are seeded from (seed, realization)."""

from __future__ import annotations

from envs.scenarios import paper_scenario
from evaluation.suites import Suite, SuiteEntry
from harness.jobs import noise_seed
from harness.runner import RunConfig, Runner


def _scores(seeds: int, *scenario_seeds: int) -> dict[tuple[str, int], float]:
    base = paper_scenario().truncate(1.0, sensor_noise=0.05)
    entries = tuple(SuiteEntry(base.replace(name=f"s{k}", seed=k)) for k in scenario_seeds)
    records = Runner(RunConfig(["nominal-fl"], [Suite("noise", 0, "test", entries)], seeds=seeds)).run()
    return {(r["scenario"], r["seed"]): r["score"] for r in records if r["agent"] == "leader"}


def test_two_scenarios_that_differ_only_in_seed_run_different_noise():
    scores = _scores(2, 1, 2)
    assert scores[("s1", 0)] != scores[("s2", 0)]
    assert scores[("s1", 1)] != scores[("s2", 1)]
    assert scores[("s1", 0)] != scores[("s1", 1)]  # and each realization is its own stream


def test_the_same_scenario_and_realization_run_the_same_noise():
    once = _scores(1, 3)
    assert len(once) == 1 and once == _scores(1, 3)


def test_noise_seed_mixes_both_numbers():
    seeds = {noise_seed(s, r) for s in range(4) for r in range(4)}
    assert len(seeds) == 16 and all(0 <= x < 2**63 for x in seeds)
    assert noise_seed(1, 0) != noise_seed(0, 1)
