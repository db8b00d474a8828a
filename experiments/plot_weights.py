"""Where the RHONN's weights go: ‖W − W₀‖ and the learned constant terms over time, as a PNG.

Usage: ``python experiments/plot_weights.py [--out docs/results/weights.png]``.  Two runs per policy
(``neurorobust``, ``neurorobust-lp``; ``neurorobust-nolearn`` stays at W₀ by construction): the paper
scenario, and ten minutes of a persistent disturbance (5, −3 rad/s²) with 0.05 rad/s of sensor noise,
where the plain gradient law drifts and the σ-modified one does not.  Leader robot.
"""

from __future__ import annotations

import argparse
import io
from pathlib import Path

import numpy as np

import policies
from common.io import atomic_write_bytes
from controllers.base import ControlContext
from envs.core import LeaderFollowerCore
from envs.scenarios import Event, Scenario, paper_scenario

POLICIES = ("neurorobust", "neurorobust-lp")


def drift_scenario() -> Scenario:
    """Ten minutes, a persistent disturbance and sensor noise, the leader alone."""
    return paper_scenario().replace(name="drift", duration=600.0, sensor_noise=0.05, followers=0,
                                    events=(Event(0.0, 600.0, disturbance=(5.0, -3.0)),))


def weight_history(name: str, scenario: Scenario, every: int = 10) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(time [s], ‖W − W₀‖ of the leader, its constant-term weights (R, L)) every ``every`` control steps."""
    core = LeaderFollowerCore(scenario, 1)
    core.reset(seeds=[0])
    policy = policies.make(name, ControlContext.from_scenario(scenario))
    times, norms, const = [], [], []
    for k in range(scenario.num_steps):
        core.step(policy.act(core.obs))
        if (k + 1) % every == 0:
            net = policy.net  # type: ignore[attr-defined]
            times.append((k + 1) * scenario.control_dt)
            norms.append(float(np.sqrt(np.sum((net.W[0, 0] - net.W0[0, 0]) ** 2))))
            const.append(net.W[0, 0, 0].copy())
    return np.array(times), np.array(norms), np.array(const)


def main(argv: list[str] | None = None) -> None:
    """Run, draw and write the figure."""
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--out", type=Path, default=Path("docs/results/weights.png"))
    args = parser.parse_args(argv)
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(11, 6.5), dpi=110, layout="constrained")
    FigureCanvasAgg(fig)
    axes = fig.subplots(2, 2, squeeze=False)
    for col, (scenario, every) in enumerate(((paper_scenario(), 5), (drift_scenario(), 100))):
        for name, style in zip(POLICIES, ("-", "--"), strict=True):
            t, norm, const = weight_history(name, scenario, every)
            axes[0, col].plot(t, norm, style, lw=0.9, label=name)
            for w, color in enumerate(("tab:blue", "tab:orange")):
                axes[1, col].plot(t, const[:, w], style, color=color, lw=0.8,
                                  label=f"{name}, {('right', 'left')[w]} wheel")
        axes[0, col].set_title(f"{scenario.name}: distance of the leader's weights from W₀", fontsize=9)
        axes[0, col].set_ylabel("‖W − W₀‖")
        axes[1, col].set_title("constant-term weights (what carries steps and input-gain mismatch)", fontsize=9)
        axes[1, col].set_ylabel("weight [rad/s²]")
        axes[1, col].set_xlabel("t [s]")
        for ax in axes[:, col]:
            ax.legend(fontsize=7)
    buf = io.BytesIO()
    fig.savefig(buf, format="png")
    atomic_write_bytes(args.out, buf.getvalue())
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
