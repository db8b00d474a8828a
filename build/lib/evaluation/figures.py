"""Figures as PNG files (matplotlib, Agg): the paper's Figures 3–7, robustness curves, leaderboard bars.

Every function draws one figure and writes it atomically; nothing is shown on screen.
"""

from __future__ import annotations

import io
from collections import defaultdict
from pathlib import Path
from typing import Any

import numpy as np

from evaluation.io import atomic_write_bytes
from evaluation.rollout import Trajectory

_WHEELS = ("right", "left")


def _figure(rows: int, cols: int, size: tuple[float, float]) -> tuple[Any, Any]:
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=size, dpi=110, layout="constrained")
    FigureCanvasAgg(fig)
    axes = fig.subplots(rows, cols, squeeze=False)
    return fig, axes


def _save(fig: Any, path: Path) -> Path:
    buf = io.BytesIO()
    fig.savefig(buf, format="png")
    atomic_write_bytes(path, buf.getvalue())
    return path


def _edges(traj: Trajectory, b: int) -> list[float]:
    s = traj.scenarios[b]
    return sorted({t for e in s.events for t in (e.start, e.end) if t < s.duration})


def _insets(ax: Any, t: np.ndarray, series: list[tuple[np.ndarray, str, str]], edges: list[float]) -> None:
    """Zoomed insets around up to four event edges, along the top of ``ax``."""
    for j, edge in enumerate(edges[:4]):
        inset = ax.inset_axes((0.02 + 0.245 * j, 0.62, 0.22, 0.34))
        window = (t >= edge - 0.1) & (t <= edge + 0.6)
        for y, style, color in series:
            inset.plot(t[window], y[window], style, color=color, lw=0.9)
        inset.axvline(edge, color="grey", lw=0.6, ls=":")
        inset.tick_params(labelsize=5)
        inset.set_title(f"t = {edge:g} s", fontsize=6, pad=1)


def paper_figures(traj: Trajectory, b: int, out_dir: Path, policy: str) -> list[Path]:
    """The paper's Figures 3–7 for episode b of ``traj`` (policy ``policy``), as PNG files in ``out_dir``."""
    out_dir = Path(out_dir)
    t = traj.time[: traj.valid_steps[b] + 1]
    n = len(t)
    agents = traj.agents
    edges = _edges(traj, b)
    title = f"{policy} on {traj.scenarios[b].name}"
    colors = ("tab:blue", "tab:orange")
    written = []

    fig, axes = _figure(2 * len(agents), 1, (9, 4.6 * len(agents)))
    for i, name in enumerate(agents):
        ax, ax_e = axes[2 * i, 0], axes[2 * i + 1, 0]
        series = []
        for w, color in enumerate(colors):
            ax.plot(t, traj.target[:n, b, i, w], "--", color="k", lw=0.8, label="target" if w == 0 else None)
            ax.plot(t, traj.omega[:n, b, i, w], color=color, lw=1.0, label=f"ω {_WHEELS[w]}")
            err = traj.omega[:n, b, i, w] - traj.target[:n, b, i, w]
            ax_e.plot(t, err, color=color, lw=0.8, label=f"e {_WHEELS[w]}")
            series.append((err, "-", color))
        for edge in edges:
            ax_e.axvline(edge, color="grey", lw=0.6, ls=":")
        peak = float(np.nanmax(np.abs([s_[0] for s_ in series]))) if n > 1 else 1.0
        ax_e.set_ylim(-1.15 * peak, 2.9 * peak)  # headroom for the insets
        _insets(ax_e, t, series, edges)
        ax.set_ylabel(f"{name}\nwheel speed [rad/s]")
        ax_e.set_ylabel("error ω − target\n[rad/s]")
        ax.legend(loc="lower right", fontsize=7)
        ax_e.legend(loc="lower right", fontsize=7)
    axes[-1, 0].set_xlabel("t [s]")
    fig.suptitle(f"Fig. 3 — wheel speeds, targets and errors, zoomed at the events ({title})", fontsize=9)
    written.append(_save(fig, out_dir / "fig3_wheel_speeds.png"))

    if np.isfinite(traj.estimate[1:n, b]).any():
        fig, axes = _figure(len(agents), 2, (10, 2.8 * len(agents)))
        for i, name in enumerate(agents):
            for w in range(2):
                ax = axes[i, w]
                ax.plot(t[1:], traj.lumped[1:n, b, i, w], "k", lw=0.9, label="true (mean over step)")
                ax.plot(t[1:], traj.estimate[1:n, b, i, w], "--", color=colors[w], lw=0.9, label="estimate b̂")
                ax.set_title(f"{name}, {_WHEELS[w]} wheel", fontsize=8)
                ax.set_ylabel("lumped uncertainty [rad/s²]", fontsize=7)
                ax.legend(fontsize=6)
        fig.suptitle(f"Fig. 4 — estimated and true lumped uncertainty b ({title})", fontsize=9)
        written.append(_save(fig, out_dir / "fig4_estimate.png"))

    fig, axes = _figure(len(agents), 1, (9, 2.6 * len(agents)))
    for i, name in enumerate(agents):
        ax = axes[i, 0]
        for w, color in enumerate(colors):
            ax.plot(t[1:], 1e3 * traj.tau[1:n, b, i, w], color=color, lw=0.9, label=f"τ {_WHEELS[w]}")
        for edge in edges:
            ax.axvline(edge, color="grey", lw=0.6, ls=":")
        ax.set_ylabel(f"{name}\ntorque [mN·m]")
        ax.legend(fontsize=7)
    axes[-1, 0].set_xlabel("t [s]")
    fig.suptitle(f"Fig. 5 — control torques ({title})", fontsize=9)
    written.append(_save(fig, out_dir / "fig5_torques.png"))

    if np.isfinite(traj.identifier[:n, b]).any():
        fig, axes = _figure(len(agents), 2, (10, 2.8 * len(agents)))
        for i, name in enumerate(agents):
            for w in range(2):
                ax = axes[i, w]
                ax.plot(t, traj.omega[:n, b, i, w], "k", lw=0.9, label="ω (plant)")
                ax.plot(t, traj.identifier[:n, b, i, w], "--", color=colors[w], lw=0.9, label="x̂ (RHONN)")
                ax.set_title(f"{name}, {_WHEELS[w]} wheel", fontsize=8)
                ax.legend(fontsize=6)
        fig.suptitle(f"Fig. 6 — plant states and their RHONN estimates ({title})", fontsize=9)
        written.append(_save(fig, out_dir / "fig6_identifier.png"))

    fig, axes = _figure(1, 1, (6.5, 5))
    ax = axes[0, 0]
    curve = traj.scenarios[b].reference
    from envs.reference import reference_pose

    s = traj.scenarios[b]
    rx, ry, _ = reference_pose(t, curve.curve(float(s.params.R), float(s.params.L)))
    ax.plot(rx, ry, "k--", lw=0.8, label="reference")
    for i, name in enumerate(agents):
        ax.plot(traj.pose[:n, b, i, 0], traj.pose[:n, b, i, 1], lw=1.0, label=name)
        for edge in edges:
            k = int(round(edge / s.control_dt))
            if k < n:
                ax.plot(traj.pose[k, b, i, 0], traj.pose[k, b, i, 1], "o", ms=4, color="red")
    ax.plot([], [], "o", color="red", ms=4, label="event edges")
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.legend(fontsize=7)
    ax.set_title(f"Fig. 7 — paths in the plane ({title})", fontsize=9)
    written.append(_save(fig, out_dir / "fig7_paths.png"))
    return written


def robustness_curves(records: list[dict[str, Any]], out_dir: Path, units: dict[str, str]) -> list[Path]:
    """One PNG per robustness dimension: primary score (median over seeds) against the value, a line per policy.

    Failed episodes are drawn as crosses on the top edge.
    """
    by_dim: dict[str, dict[str, dict[float, list[float]]]] = defaultdict(lambda: defaultdict(lambda: defaultdict(list)))
    kinds = {r["policy"]: r.get("kind", "") for r in records}
    for r in records:
        if r["suite"] != "robustness" or r["agent"] != "leader" or r.get("dimension") is None:
            continue
        by_dim[r["dimension"]][r["policy"]][r["value"]].append(np.inf if r["failed"] else r["score"])
    written = []
    for dim, policies in by_dim.items():
        fig, axes = _figure(1, 1, (7, 4.2))
        ax = axes[0, 0]
        finite = [v for pol in policies.values() for vals in pol.values() for v in vals if np.isfinite(v)]
        top = max(finite) * 2 if finite else 1.0
        from matplotlib import colormaps

        palette = colormaps["tab20"].colors  # type: ignore[attr-defined]
        for j, policy in enumerate(sorted(policies)):
            xs = sorted(policies[policy])
            ys = [float(np.median(policies[policy][x])) for x in xs]
            style = "--" if kinds.get(policy, "").startswith("RL") else "-"  # learned policies dashed
            line = ax.plot(xs, [y if np.isfinite(y) else np.nan for y in ys], "o" + style, ms=3, lw=1,
                           color=palette[j % len(palette)], label=policy)[0]
            fails = [x for x, y in zip(xs, ys, strict=True) if not np.isfinite(y)]
            if fails:
                ax.plot(fails, [top] * len(fails), "x", color=line.get_color(), ms=7)
        ax.set_yscale("log")
        ax.set_xlabel(f"{dim} [{units.get(dim, '')}]")
        ax.set_ylabel("score: mean tracking RMSE [rad/s]")
        ax.set_title(f"robustness: {dim} (x on top: diverged)", fontsize=9)
        ax.legend(fontsize=6, ncol=2)
        written.append(_save(fig, Path(out_dir) / f"robustness_{dim}.png"))
    return written


def leaderboard_bars(rows: list[dict[str, Any]], suite: str, path: Path) -> Path:
    """Horizontal bars of each policy's IQM score with its 95 % CI (log scale), best on top."""
    fig, axes = _figure(1, 1, (7, 0.35 * len(rows) + 1.5))
    ax = axes[0, 0]
    rows = [r for r in rows if np.isfinite(r["iqm"])][::-1]
    y = np.arange(len(rows))
    iqm = np.array([r["iqm"] for r in rows])
    lo = np.array([r["iqm_ci"][0] for r in rows])
    hi = np.array([r["iqm_ci"][1] for r in rows])
    ax.barh(y, iqm, color=["tab:gray" if r["policy"] == "oracle" else "tab:blue" for r in rows])
    xerr = np.vstack([np.maximum(iqm - lo, 0), np.maximum(hi - iqm, 0)])
    ax.errorbar(iqm, y, xerr=xerr, fmt="none", ecolor="k", capsize=3)
    ax.set_yticks(y, [r["policy"] + ("*" if r["policy"] == "oracle" else "") +
                      (f" ({100 * r['failure_rate']:.0f} % failed)" if r["failure_rate"] else "") for r in rows],
                  fontsize=7)
    ax.set_xscale("log")
    ax.set_xlabel("score IQM, mean tracking RMSE [rad/s] (95 % CI)")
    ax.set_title(f"leaderboard: {suite}", fontsize=9)
    return _save(fig, path)
