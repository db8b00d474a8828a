"""What a residual over nominal feedback linearization learned: its correction against the true lumped uncertainty.

    python experiments/residual_learned.py [--policy nominal-fl+ppo] [--validation 9] \
        [--figure docs/results/residual_learned.png]

A residual a = a_base + Δa over ``nominal-fl`` (τ_base = An⁻¹(ṙ − b_n(ω) − k e)) acts as feedback
linearization with the implied estimate of the lumped uncertainty

    b̂ = b_n(ω) − An Δτ,   Δτ = τ − τ_base   [rad/s²],

(τ the torque applied, the clip included), which the script scores against the true lumped uncertainty
ξ = ω̇ − An τ (mean over each control step: b(ω) + (A − An)τ + d, docs/model.md §6) the way the
leaderboard scores an estimator's b̂ (RMSE over the episode, every robot and wheel,
[`evaluation.scoring.episode_metrics`][]).  Printed for the paper scenario and one validation
scenario (index ``--validation`` of [`envs.randomize.VALIDATION_SEEDS`][]: the training family,
never a heldout seed), beside nominal FL (b̂ = b_n) and the RHONN of ``neurorobust`` and ``neurorobust-lp``;
a residual policy of several seeds is its first seed (``NAME@seed0``).
"""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

import numpy as np

from envs.dynamics import input_matrix
from envs.params import PlantParams
from envs.scenarios import Scenario, paper_scenario
from evaluation.rollout import Trajectory, rollout
from policies import registry


class ImpliedEstimate:
    """A residual policy over ``nominal-fl`` whose ``estimate`` is the implied b̂ = b_n − An Δτ (module docstring)."""

    uses_ground_truth = False

    def __init__(self, policy: Any, torque_limit: float) -> None:
        self.policy = policy
        self.limit = float(torque_limit)
        self.base = policy.base
        self.An = input_matrix(PlantParams.paper_nominal())
        self.estimate: np.ndarray | None = None
        self._base_action: np.ndarray | None = None
        act = self.base.act

        def recording(obs: np.ndarray, truth: Any = None) -> np.ndarray:
            self._base_action = np.asarray(act(obs, truth), dtype=float)
            return self._base_action

        self.base.act = recording  # the policy calls its base once per step: keep what it returned

    def reset(self, indices: Any = None) -> None:
        """Reset the policy (and its base)."""
        self.policy.reset(indices)
        self.estimate = None

    def act(self, obs: np.ndarray, truth: Any = None) -> np.ndarray:
        """The policy's action; sets `estimate` from its correction of the base's action."""
        action = np.asarray(self.policy.act(obs, truth), dtype=float)
        assert self._base_action is not None
        delta_tau = (np.clip(action, -1, 1) - np.clip(self._base_action, -1, 1)) * self.limit
        b_n = np.asarray(self.base.estimate, dtype=float)
        self.estimate = b_n - delta_tau @ self.An.T
        return action


def b_hat_rmse(traj: Trajectory, b: int) -> float:
    """RMSE of the logged estimate against the true lumped uncertainty, every robot and wheel of episode ``b``."""
    err = (traj.estimate[1:, b] - traj.lumped[1:, b]).astype(float)
    return float(np.sqrt(np.nanmean(err**2)))


def run(name: str, scenario: Scenario) -> tuple[Trajectory, float, float]:
    """(trajectory, tracking score, b̂ RMSE) of policy ``name`` on ``scenario`` (reset seed 0)."""
    from evaluation.scoring import episode_metrics

    policy: Any = registry.make(registry.resolve(name))
    if getattr(policy, "base", None) is not None:
        policy = ImpliedEstimate(policy, scenario.torque_limit)
    traj = rollout(policy, [scenario], [0])
    return traj, float(episode_metrics(traj, 0)["score"]), b_hat_rmse(traj, 0)


def figure(path: Path, name: str, runs: dict[str, dict[str, tuple[Trajectory, float, float]]]) -> None:
    """The leader's right-wheel lumped uncertainty, nominal FL's b_n and the residual's implied b̂, per scenario."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(len(runs), 1, figsize=(9, 3.2 * len(runs)), squeeze=False)
    for ax, (title, by_policy) in zip(axes[:, 0], runs.items(), strict=True):
        traj = by_policy[name][0]
        t = traj.time[1:]
        ax.plot(t, traj.lumped[1:, 0, 0, 0], "k", lw=1.2, label="true lumped uncertainty ξ (mean over step)")
        ax.plot(t, by_policy["nominal-fl"][0].estimate[1:, 0, 0, 0], "C0", lw=0.8, label="nominal FL: b_n(ω)")
        ax.plot(t, traj.estimate[1:, 0, 0, 0], "C3", lw=0.8, alpha=0.8, label=f"{name}: b_n − An Δτ")
        if "neurorobust-lp" in by_policy:
            ax.plot(t, by_policy["neurorobust-lp"][0].estimate[1:, 0, 0, 0], "C2", lw=0.8, alpha=0.6,
                    label="neurorobust-lp: RHONN b̂")
        ax.set_title(f"{title}: leader, right wheel")
        ax.set_ylabel("rad/s²")
        ax.grid(alpha=0.3)
    axes[-1, 0].set_xlabel("time [s]")
    axes[0, 0].legend(fontsize=7, loc="best")
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    print(f"figure: {path}")


def main() -> None:
    """Print the tracking score and b̂ RMSE of each policy on each scenario (module docstring)."""
    from agents.training import validation_scenarios

    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--policy", default="nominal-fl+ppo", help="a residual over nominal-fl (default nominal-fl+ppo)")
    p.add_argument("--validation", type=int, default=9, help="index of the validation scenario")
    p.add_argument("--figure", type=Path, default=None)
    args = p.parse_args()
    name = args.policy
    if "@" not in name and ":" not in name and registry.members(name):
        name = registry.members(name)[0]
    scenarios = {"paper": paper_scenario(),
                 f"validation {args.validation}": validation_scenarios(args.validation + 1)[args.validation]}
    runs: dict[str, dict[str, tuple[Trajectory, float, float]]] = {}
    for title, scenario in scenarios.items():
        runs[title] = {}
        for policy in (name, "nominal-fl", "neurorobust", "neurorobust-lp"):
            runs[title][policy] = run(policy, scenario)
            _, score, rmse = runs[title][policy]
            print(f"{title:14s} {policy:26s} tracking {score:.4f} rad/s   b̂ RMSE {rmse:.3f} rad/s²")
    if args.figure is not None:
        figure(args.figure, name, runs)


if __name__ == "__main__":
    main()
