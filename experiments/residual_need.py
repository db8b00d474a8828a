"""What a residual over nominal feedback linearization must supply, against the residual's range.

    python experiments/residual_need.py [--episodes 16] [--scale 0.05 0.1 0.2]

Runs ``nominal-fl`` on the first ``--episodes`` validation scenarios (the seeds a residual's training
validates on, [`envs.randomize.VALIDATION_SEEDS`][]) and on the paper scenario, and logs per control
step the true lumped uncertainty ξ = ω̇ − An τ (mean over the step: b(ω) + (A − An)τ + d, docs/model.md §6)
against nominal FL's assumption b_n(ω).  The residual must add what nominal FL misses,

    Δτ = −An⁻¹ (ξ − b_n(ω))   [N·m],   Δa = Δτ / τ_max   (normalized action units),

and a residual of scale β adds at most β per wheel in those units (agents/residual.py).  Prints the
quantiles of |Δa| (per wheel, over the live steps of every episode) and the share of steps each β
covers; a β that covers nearly every step, and not much more, is the choice.
"""

from __future__ import annotations

import argparse

import numpy as np

from common.cli_args import OneLineParser, int_between, positive_float
from controllers import make
from envs.dynamics import input_matrix
from envs.params import PlantParams
from envs.scenarios import paper_scenario
from evaluation.rollout import rollout


def needed_correction(scenarios: list, seeds: list[int]) -> np.ndarray:
    """|Δa| of every live step, wheel and robot of nominal FL on ``scenarios``: a flat array (normalized units)."""
    traj = rollout(make("nominal-fl"), scenarios, seeds)
    An_inv = np.linalg.inv(input_matrix(PlantParams.paper_nominal()))
    miss = (traj.lumped - traj.estimate).astype(float)[1:]  # (T, B, N, 2) rad/s²: ξ − b_n(ω)
    limit = np.array([s.torque_limit for s in scenarios])[None, :, None, None]
    delta = -(miss @ An_inv.T) / limit
    delta = np.abs(delta[np.isfinite(delta)])
    return delta


def main(argv: list[str] | None = None) -> None:
    """Print the quantiles of the needed correction and what each residual scale covers (module docstring)."""
    from agents.training import VALIDATION_SEEDS, validation_scenarios

    p = OneLineParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--episodes", type=int_between(1, len(VALIDATION_SEEDS)), default=16,
                   help="validation episodes (at most the validation seeds)")
    p.add_argument("--scale", type=positive_float, nargs="+", default=[0.05, 0.1, 0.15, 0.2, 0.3],
                   help="residual scales β (finite, > 0)")
    args = p.parse_args(argv)
    sets = {"validation": validation_scenarios(args.episodes), "paper": [paper_scenario()]}
    for name, scenarios in sets.items():
        d = needed_correction(scenarios, [0] * len(scenarios))
        q = np.quantile(d, [0.5, 0.9, 0.99, 1.0])
        cover = "  ".join(f"β={b:g}: {np.mean(d <= b):.1%}" for b in args.scale)
        print(f"{name} ({len(scenarios)} episodes, {d.size} wheel-steps): |Δa| median {q[0]:.3f}, "
              f"90 % {q[1]:.3f}, 99 % {q[2]:.3f}, max {q[3]:.3f}; steps covered {cover}")


if __name__ == "__main__":
    main()
