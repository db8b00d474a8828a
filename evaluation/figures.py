"""Figures as PNG files (matplotlib, Agg): the paper's Figures 3–7, robustness curves, leaderboard bars.

Every function draws one figure and writes it atomically; nothing is shown on screen.
"""

from __future__ import annotations

import dataclasses
import io
from collections import defaultdict
from pathlib import Path
from typing import Any

import numpy as np

from common.io import atomic_write_bytes
from evaluation.palette import Palette, label, line_style
from evaluation.rollout import Trajectory
from evaluation.tasks import get_scoring

_WHEELS = ("right", "left")


def _figure(rows: int, cols: int, size: tuple[float, float]) -> tuple[Any, Any]:
    fig = _blank(size)
    axes = fig.subplots(rows, cols, squeeze=False)
    return fig, axes


def _blank(size: tuple[float, float]) -> Any:
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=size, dpi=110, layout="constrained")
    FigureCanvasAgg(fig)
    return fig


#: How a reference the data should meet (a target, the reference path) is drawn: on top of the data, thin,
#: black and dashed, so that it shows where the data covers it and the data shows where it does not.
_REFERENCE_STYLE: dict[str, Any] = {"color": "k", "ls": (0, (4, 2)), "lw": 0.9, "zorder": 5}
#: The data under a reference: wider and a little transparent.
_DATA_WIDTH = 1.8


def _save(fig: Any, path: Path) -> Path:
    buf = io.BytesIO()
    fig.savefig(buf, format="png")
    atomic_write_bytes(path, buf.getvalue())
    return path


def _edges(traj: Trajectory, b: int) -> list[float]:
    s = traj.scenarios[b]
    return sorted({t for e in s.events for t in (e.start, e.end) if t < s.duration})


#: Zoom panels per robot in Fig. 3 (one per event edge, the first ones).
_ZOOMS = 4


def _zooms(axes: list[Any], t: np.ndarray, series: list[tuple[np.ndarray, str, str]], edges: list[float]) -> None:
    """Zoomed panels (their own axes, below the error axis) around the first `_ZOOMS` event edges."""
    for j, inset in enumerate(axes):
        if j >= len(edges):
            inset.set_visible(False)
            continue
        edge = edges[j]
        window = (t >= edge - 0.1) & (t <= edge + 0.6)
        for y, style, color in series:
            inset.plot(t[window], y[window], style, color=color, lw=0.9)
        inset.axvline(edge, color="grey", lw=0.6, ls=":")
        inset.axhline(0.0, **{**_REFERENCE_STYLE, "lw": 0.6})
        inset.tick_params(labelsize=6)
        inset.set_title(f"zoom at t = {edge:g} s", fontsize=7, pad=2)
        inset.set_xlabel("t [s]", fontsize=6, labelpad=1)


@dataclasses.dataclass(frozen=True)
class _Episode:
    """What every paper figure of one episode needs: its valid span, agents, event edges and title."""

    traj: Trajectory
    b: int
    t: np.ndarray
    n: int
    edges: list[float]
    title: str

    @property
    def agents(self) -> list[str]:
        return self.traj.agents


_COLORS = ("tab:blue", "tab:orange")


def paper_figures(traj: Trajectory, b: int, out_dir: Path, policy: str) -> list[Path]:
    """The paper's Figures 3–7 for episode b of ``traj`` (policy ``policy``), as PNG files in ``out_dir``.

    Figures 4 and 6 are drawn only when the policy forms an estimate or has an identifier state.
    """
    out_dir = Path(out_dir)
    t = traj.time[: traj.valid_steps[b] + 1]
    ep = _Episode(traj, b, t, len(t), _edges(traj, b), f"{policy} on {traj.scenarios[b].name}")
    written = [_save(_fig3(ep), out_dir / "fig3_wheel_speeds.png")]
    if np.isfinite(traj.estimate[1:ep.n, b]).any():
        written.append(_save(_fig4(ep), out_dir / "fig4_estimate.png"))
    written.append(_save(_fig5(ep), out_dir / "fig5_torques.png"))
    if np.isfinite(traj.identifier[:ep.n, b]).any():
        written.append(_save(_fig6(ep), out_dir / "fig6_identifier.png"))
    written.append(_save(_fig7(ep), out_dir / "fig7_paths.png"))
    return written


def _fig3(ep: _Episode) -> Any:
    """Wheel speeds against their targets, and the errors with insets at the event edges."""
    traj, b, t, n = ep.traj, ep.b, ep.t, ep.n
    # Per robot: speeds, errors, then a row of zooms on their own axes (not over the error axis' ticks);
    # no zoom row without events (it was an empty band under every robot).
    rows = 3 if ep.edges else 2
    fig = _blank((9, (6.2 if ep.edges else 4.8) * len(ep.agents)))
    grid = fig.add_gridspec(rows * len(ep.agents), _ZOOMS, height_ratios=[3.0, 2.0, 1.5][:rows] * len(ep.agents))
    for i, name in enumerate(ep.agents):
        ax = fig.add_subplot(grid[rows * i, :])
        ax_e = fig.add_subplot(grid[rows * i + 1, :], sharex=ax)
        zooms = [fig.add_subplot(grid[rows * i + 2, j]) for j in range(_ZOOMS)] if ep.edges else []
        series = []
        for w, color in enumerate(_COLORS):
            ax.plot(t, traj.omega[:n, b, i, w], color=color, lw=_DATA_WIDTH, alpha=0.8, label=f"ω {_WHEELS[w]}")
            ax.plot(t, traj.target[:n, b, i, w], **_REFERENCE_STYLE, label="target" if w == 0 else None)
            err = traj.omega[:n, b, i, w] - traj.target[:n, b, i, w]
            ax_e.plot(t, err, color=color, lw=0.8, label=f"e {_WHEELS[w]}")
            series.append((err, "-", color))
        for edge in ep.edges:
            ax_e.axvline(edge, color="grey", lw=0.6, ls=":")
        _zooms(zooms, t, series, ep.edges)
        ax.set_ylabel(f"{name}\nwheel speed [rad/s]")
        ax_e.set_ylabel("error ω − target\n[rad/s]")
        ax_e.set_xlabel("t [s]")
        ax.legend(loc="lower right", fontsize=7)
        ax_e.legend(loc="lower right", fontsize=7)
    zoomed = ", zoomed at the events" if ep.edges else ""
    fig.suptitle(f"Fig. 3 — wheel speeds, targets and errors{zoomed} ({ep.title})", fontsize=9)
    return fig


def _compare(ax: Any, t: np.ndarray, true: np.ndarray, estimate: np.ndarray, color: str, labels: tuple[str, str],
             ylabel: str, lw: float) -> None:
    """One panel: a true series (black) against its estimate (dashed), labelled, with a legend."""
    ax.plot(t, true, "k", lw=lw, label=labels[0])
    ax.plot(t, estimate, "--", color=color, lw=lw, label=labels[1])
    ax.set_ylabel(ylabel, fontsize=7)
    ax.legend(fontsize=6)


def _per_wheel(ep: _Episode, true: np.ndarray, estimate: np.ndarray, start: int, labels: tuple[str, str],
               ylabel: str, suptitle: str) -> Any:
    """One panel per robot and wheel: a true series (black) against its estimate (dashed), from entry ``start``."""
    t, n = ep.t[start:], ep.n
    fig, axes = _figure(len(ep.agents), 2, (10, 2.8 * len(ep.agents)))
    for i, name in enumerate(ep.agents):
        for w in range(2):
            _compare(axes[i, w], t, true[start:n, ep.b, i, w], estimate[start:n, ep.b, i, w], _COLORS[w], labels,
                     ylabel, 0.9)
            axes[i, w].set_title(f"{name}, {_WHEELS[w]} wheel", fontsize=8)
    for ax in axes[-1]:
        ax.set_xlabel("t [s]")
    fig.suptitle(f"{suptitle} ({ep.title})", fontsize=9)
    return fig


def _fig4(ep: _Episode) -> Any:
    """The lumped-uncertainty estimate against the truth (from the first step: entry 0 has no step)."""
    # mathtext: the combining hat of "b̂" is not drawn by matplotlib's text layout (it read "estimate b")
    return _per_wheel(ep, ep.traj.lumped, ep.traj.estimate, 1, ("true (mean over step)", r"estimate $\hat{b}$"),
                      "lumped uncertainty [rad/s²]", r"Fig. 4 — estimated $\hat{b}$ and true lumped uncertainty $b$")


def _fig5(ep: _Episode) -> Any:
    """The applied torques."""
    traj, b, t, n = ep.traj, ep.b, ep.t, ep.n
    fig, axes = _figure(len(ep.agents), 1, (9, 2.6 * len(ep.agents)))
    for i, name in enumerate(ep.agents):
        ax = axes[i, 0]
        for w, color in enumerate(_COLORS):
            ax.plot(t[1:], 1e3 * traj.tau[1:n, b, i, w], color=color, lw=0.9, label=f"τ {_WHEELS[w]}")
        for edge in ep.edges:
            ax.axvline(edge, color="grey", lw=0.6, ls=":")
        ax.set_ylabel(f"{name}\ntorque [mN·m]")
        ax.legend(fontsize=7)
    axes[-1, 0].set_xlabel("t [s]")
    fig.suptitle(f"Fig. 5 — control torques ({ep.title})", fontsize=9)
    return fig


def _fig6(ep: _Episode) -> Any:
    """Both identifier states against the plant's, as the paper draws them: ω against x̂, and ω̇ against x̂̇.

    ω̇ is the plant's mean acceleration over each control step, (ω_{k+1} − ω_k)/Δ, and x̂̇ the
    identifier's, (x̂_{k+1} − x̂_k)/Δ: the RHONN's Euler step makes the latter its model's ω̇ exactly.
    """
    traj, b, t, n = ep.traj, ep.b, ep.t, ep.n
    dt = float(t[1] - t[0]) if n > 1 else 1.0
    fig, axes = _figure(2 * len(ep.agents), 2, (10, 5.2 * len(ep.agents)))
    for i, name in enumerate(ep.agents):
        for w in range(2):
            top, bottom = axes[2 * i, w], axes[2 * i + 1, w]
            omega, ident = traj.omega[:n, b, i, w].astype(float), traj.identifier[:n, b, i, w].astype(float)
            _compare(top, t, omega, ident, _COLORS[w], ("ω (plant)", r"$\hat{x}$ (RHONN)"), "wheel speed [rad/s]",
                     0.9)
            top.set_title(f"{name}, {_WHEELS[w]} wheel", fontsize=8)
            _compare(bottom, t[:-1], np.diff(omega) / dt, np.diff(ident) / dt, _COLORS[w],
                     (r"$\dot{\omega}$ (plant, mean over step)", r"$\dot{\hat{x}}$ (RHONN)"),
                     "wheel acceleration [rad/s²]", 0.7)
    for ax in axes[-1]:
        ax.set_xlabel("t [s]")
    fig.suptitle(rf"Fig. 6 — identifier states against the plant's: $\omega$ and $\dot{{\omega}}$ ({ep.title})",
                 fontsize=9)
    return fig


def _fig7(ep: _Episode) -> Any:
    """Paths in the plane with the reference and the robots' positions at the event edges."""
    from envs.reference import reference_pose

    traj, b, t, n = ep.traj, ep.b, ep.t, ep.n
    fig, axes = _figure(1, 1, (6.5, 5))
    ax = axes[0, 0]
    s = traj.scenarios[b]
    rx, ry, _ = reference_pose(t, s.reference.curve(float(s.params.R), float(s.params.L)))
    ax.plot(rx, ry, **_REFERENCE_STYLE, label="reference")
    for i, name in enumerate(ep.agents):
        ax.plot(traj.pose[:n, b, i, 0], traj.pose[:n, b, i, 1], lw=_DATA_WIDTH, alpha=0.8, label=name)
        for edge in ep.edges:
            k = int(round(edge / s.control_dt))
            if k < n:
                ax.plot(traj.pose[k, b, i, 0], traj.pose[k, b, i, 1], "o", ms=4, color="red", zorder=6)
    ax.plot([], [], "o", color="red", ms=4, label="event edges")
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.legend(fontsize=7)
    ax.set_title(f"Fig. 7 — paths in the plane ({ep.title})", fontsize=9)
    return fig


def robustness_curves(records: list[dict[str, Any]], out_dir: Path, units: dict[str, str],
                      palette: Palette | None = None) -> list[Path]:
    """One PNG per robustness dimension: primary score (median over seeds) against the value, a line per policy.

    A sweep point whose median episode diverged is drawn as a cross on the top edge; the title and the
    legend say so only on a dimension where that happens.  The legend sits right of the axes, off the
    data.  Colours and markers are ``palette``'s (default: one of ``records``' policies), line styles
    [`evaluation.palette.line_style`][]'s.
    """
    by_dim: dict[str, dict[str, dict[float, list[float]]]] = defaultdict(lambda: defaultdict(lambda: defaultdict(list)))
    kinds = {r["policy"]: r.get("kind", "") for r in records}
    palette = palette or Palette.of_records(records)
    for r in records:
        if r["suite"] != "robustness" or r["agent"] != "leader" or r.get("dimension") is None:
            continue
        by_dim[r["dimension"]][r["policy"]][r["value"]].append(np.inf if r["failed"] else r["score"])
    written = []
    for dim, policies in by_dim.items():
        fig, axes = _figure(1, 1, (8.5, 4.2))
        ax = axes[0, 0]
        finite = [v for pol in policies.values() for vals in pol.values() for v in vals if np.isfinite(v)]
        top = max(finite) * 2 if finite else 1.0
        diverged = False
        for policy in sorted(policies):
            xs = sorted(policies[policy])
            ys = [float(np.median(policies[policy][x])) for x in xs]
            style = palette[policy]
            ax.plot(xs, [y if np.isfinite(y) else np.nan for y in ys], ls=line_style(policy, kinds.get(policy, "")),
                    marker=style.marker, ms=3.5, lw=1, color=style.color, label=label(policy))
            fails = [x for x, y in zip(xs, ys, strict=True) if not np.isfinite(y)]
            if fails:
                diverged = True
                ax.plot(fails, [top] * len(fails), "x", color=style.color, ms=7, mew=1.5)
        if diverged:
            ax.plot([], [], "x", color="k", ms=7, mew=1.5, label="diverged (× on the top edge)")
        ax.set_yscale("log")
        ax.set_xlabel(f"{dim} [{units.get(dim, '')}]")
        ax.set_ylabel("score: mean tracking RMSE [rad/s]")
        ax.set_title(f"robustness: {dim}" + (" (× on top: diverged)" if diverged else ""), fontsize=9)
        handles, labels = ax.get_legend_handles_labels()
        fig.legend(handles, labels, fontsize=6, loc="outside right upper", ncol=1 + (len(handles) > _LEGEND_ROWS))
        written.append(_save(fig, Path(out_dir) / f"robustness_{dim}.png"))
    return written


#: Most entries of a one-column legend beside an axis (more: two columns).
_LEGEND_ROWS = 24


def success_range(rows: list[dict[str, Any]]) -> tuple[float, float]:
    """The success axis [%] of [`leaderboard_dots`][], from the data: the lowest rate or CI bound to 100.

    The start is rounded down to 5 % (and is 90 at most), with a margin of 1.5 points each side so
    that no point sits on the frame.

    Points, unlike bars, need no zero; on a fixed 0–100 axis the committed suites' rates (89–100 %) took a
    tenth of the panel.  The other choice, the failure rate on a log axis, cannot place a 0 % failure
    (the oracle's, and any policy's that always succeeds): the points the reader looks for first.
    """
    low = [100 * float(v) for r in rows for v in (r["success_rate"], *r["success_ci"]) if np.isfinite(v)]
    start = min(5.0 * np.floor(min(low, default=100.0) / 5.0), 90.0)
    return float(start) - 1.5, 101.5


def leaderboard_dots(rows: list[dict[str, Any]], suite: str, path: Path, palette: Palette | None = None) -> Path:
    """Each policy's success rate and score IQM as points with 95 % CI whiskers, in table order (best on top).

    A dot plot, not bars: on the log axis of the score a bar's length would depend on where the axis
    starts, a point's position does not; for the same reason the success axis spans the data
    ([`success_range`][]).  The score is in its task's unit (formation: m, wheel speed: rad/s).  Each
    policy's colour and marker are ``palette``'s (default: one of ``rows``), as in the run's other figures.
    """
    rows = list(rows)[::-1]
    palette = palette or Palette.of_records(rows)
    unit = get_scoring(str(rows[0].get("task", "wheel_speed")) if rows else "wheel_speed").unit
    fig, axes = _figure(1, 2, (9, 0.3 * len(rows) + 1.6))
    y = np.arange(len(rows))
    for ax, key, name in ((axes[0, 0], "success_rate", "success rate [%]"), (axes[0, 1], "iqm", "score IQM")):
        scale = 100.0 if key == "success_rate" else 1.0
        value = np.array([r[key] for r in rows], dtype=float) * scale
        ci = np.array([r["success_ci" if key == "success_rate" else "iqm_ci"] for r in rows], dtype=float) * scale
        err = np.vstack([np.maximum(value - ci[:, 0], 0), np.maximum(ci[:, 1] - value, 0)])
        ok = np.isfinite(value)
        ax.errorbar(value[ok], y[ok], xerr=err[:, ok], fmt="none", ecolor="0.4", capsize=2, lw=1)
        for k in np.flatnonzero(ok):
            style = palette[rows[k]["policy"]]
            ax.scatter(value[k], y[k], color=style.color, marker=style.marker, s=22, zorder=3,
                       edgecolors="0.2", linewidths=0.4)
        ax.grid(axis="x", which="both", alpha=0.3)
        ax.set_xlabel(name + ("" if key == "success_rate" else f" [{unit}]"), fontsize=8)
    axes[0, 0].set_xlim(*success_range(rows))
    axes[0, 0].set_yticks(y, [label(r["policy"]) for r in rows], fontsize=7)
    axes[0, 1].set_yticks(y, [""] * len(rows))
    axes[0, 1].set_xscale("log")
    fig.suptitle(f"leaderboard: {suite} (95 % CIs; * reads ground truth)", fontsize=9)
    return _save(fig, path)


def performance_profiles(records: list[dict[str, Any]], suite: str, path: Path, policies: list[str],
                         palette: Palette | None = None, resamples: int = 200) -> Path:
    """Performance profiles (rliable): the fraction of episodes whose score is at most τ, against τ (log axis).

    One curve per policy (in ``policies`` order: over every run, episode × training seed), with a 95 % band
    from the bootstrap of [`evaluation.aggregate.profile`][] (episodes and seeds resampled crossed);
    diverged episodes count at their cap ([`evaluation.success.capped_score`][]), so a curve that stops
    short of 1 shows the share of divergences.  Higher and further left is better.  Colours and markers
    are ``palette``'s (default: one of ``policies``), so that a policy reads alike in the run's figures; the
    markers are spread along each curve at offsets of their own, the legend sits right of the axes.
    """
    from evaluation.aggregate import episode_matrix, profile
    from evaluation.leaderboard import episodes_of
    from evaluation.success import capped_score

    eps = episodes_of(records, suite)
    scores = {p: episode_matrix([capped_score(r) for r in eps[p].values()], [k[:2] for k in eps[p]],
                                [k[2] for k in eps[p]])[0] for p in policies if p in eps}
    finite = np.concatenate([v[np.isfinite(v)] for v in scores.values()]) if scores else np.array([1.0])
    positive = finite[finite > 0]
    low = float(positive.min()) / 2 if positive.size else 1e-4
    taus = np.geomspace(low, float(finite.max()) * 1.05, 200)
    palette = palette or Palette(policies)
    kinds = {p: next((str(r.get("kind", "")) for r in eps[p].values()), "") for p in scores}
    fig, axes = _figure(1, 1, (8.5, 4.6))
    ax = axes[0, 0]
    for j, (policy, x) in enumerate(scores.items()):
        curve, band = profile(x, taus, resamples=resamples)
        style = palette[policy]
        ax.plot(taus, curve, ls=line_style(policy, kinds[policy]), color=style.color, lw=1.2, marker=style.marker,
                ms=3.5, markevery=(3 * j % 25, 25), label=label(policy))
        ax.fill_between(taus, band[0], band[1], color=style.color, alpha=0.12, lw=0)
    ax.set_xscale("log")
    ax.set_ylim(-0.02, 1.02)
    task = next((t for e in eps.values() for r in e.values() if (t := r.get("task", "wheel_speed")) != "wheel_speed"),
                "wheel_speed")
    ax.set_xlabel(f"τ: score [{get_scoring(task).unit}] (diverged episodes at the cap)")
    ax.set_ylabel("fraction of episodes with score ≤ τ")
    ax.set_title(f"performance profiles: {suite} (95 % bootstrap bands)", fontsize=9)
    ax.grid(which="both", alpha=0.3)
    fig.legend(fontsize=6, loc="outside right upper", ncol=1 + (len(scores) > _LEGEND_ROWS))
    return _save(fig, path)


def paired_matrix(comparisons: list[dict[str, Any]], suite: str, path: Path) -> Path:
    """The probability-of-improvement matrix: cell (X, Y) is P(X better than Y) with its 95 % CI."""
    names = list(dict.fromkeys([c["x"] for c in comparisons] + [c["y"] for c in comparisons]))
    n = len(names)
    P = np.full((n, n), np.nan)
    text: dict[tuple[int, int], str] = {}
    for c in comparisons:
        i, j = names.index(c["x"]), names.index(c["y"])
        lo, hi = c["p_better_ci"]
        P[i, j], P[j, i] = c["p_better"], 1 - c["p_better"]
        text[i, j] = f"{c['p_better']:.2f}\n[{lo:.2f}, {hi:.2f}]"
        text[j, i] = f"{1 - c['p_better']:.2f}\n[{1 - hi:.2f}, {1 - lo:.2f}]"
    fig, axes = _figure(1, 1, (1.3 * n + 2.5, 1.0 * n + 1.5))
    ax = axes[0, 0]
    image = ax.imshow(P, cmap="RdBu", vmin=0, vmax=1)
    for (i, j), t in text.items():
        ax.text(j, i, t, ha="center", va="center", fontsize=6, color="white" if abs(P[i, j] - 0.5) > 0.3 else "black")
    ax.set_xticks(range(n), names, rotation=30, ha="right", fontsize=7)
    ax.set_yticks(range(n), names, fontsize=7)
    ax.set_xlabel("Y")
    ax.set_ylabel("X")
    fig.colorbar(image, ax=ax, label="P(X better than Y) on the same episodes")
    ax.set_title(f"paired comparisons: {suite} (95 % CIs)", fontsize=9)
    return _save(fig, path)


#: The vertical spread [percentage points] over which [`robustness_success`][] offsets its policies' lines.
SUCCESS_SPREAD = 12.0


def robustness_success(records: list[dict[str, Any]], path: Path, grid: dict[str, tuple[tuple[float, ...], str]],
                       policies: list[str], tolerance: float | None = None, palette: Palette | None = None) -> Path:
    """The curves the per-axis robustness scores summarize: success fraction against each axis' sweep value.

    Most policies succeed everywhere on most axes, so their lines coincide at 100 % and only the last one
    drawn showed: each policy's line is offset vertically by its own share of [`SUCCESS_SPREAD`][]
    (in ``policies`` order, first on top; the figure says so), so equal rates show as a band of every
    colour.  Colours and markers are ``palette``'s (default: one of ``policies``).
    """
    from evaluation.leaderboard import episodes_of
    from evaluation.success import succeeded

    wins: dict[str, dict[str, dict[float, list[bool]]]] = defaultdict(lambda: defaultdict(lambda: defaultdict(list)))
    kinds: dict[str, str] = {}
    for policy, eps in episodes_of(records, "robustness").items():
        for r in eps.values():
            kinds.setdefault(policy, str(r.get("kind", "")))
            if r.get("dimension") is not None:
                wins[r["dimension"]][policy][r["value"]].append(succeeded(r, tolerance))
    palette = palette or Palette(policies)
    drawn = [p for p in policies if any(p in wins[a] for a in wins)]
    step = SUCCESS_SPREAD / max(len(drawn) - 1, 1)
    offset = {p: SUCCESS_SPREAD / 2 - j * step for j, p in enumerate(drawn)}
    axes_names = [a for a in grid if a in wins]
    cols = 4
    rows = max(1, -(-len(axes_names) // cols))
    fig, axes = _figure(rows, cols, (12, 2.6 * rows + 0.8))
    for k, axis in enumerate(axes_names):
        ax = axes[k // cols, k % cols]
        for policy in (p for p in drawn if p in wins[axis]):
            xs = sorted(wins[axis][policy])
            style = palette[policy]
            ax.plot(xs, [100 * np.mean(wins[axis][policy][x]) + offset[policy] for x in xs],
                    ls=line_style(policy, kinds.get(policy, "")), marker=style.marker, ms=2.5, lw=0.9,
                    color=style.color, label=label(policy))
        ax.set_title(f"{axis} [{grid[axis][1].split(':')[0]}]", fontsize=7)
        ax.set_ylim(-5 - SUCCESS_SPREAD / 2, 105 + SUCCESS_SPREAD / 2)
        ax.set_yticks([0, 25, 50, 75, 100])
        ax.tick_params(labelsize=6)
        if k % cols == 0:
            ax.set_ylabel("success [%]", fontsize=7)
    from matplotlib.lines import Line2D

    # every drawn policy, whichever panels it has (the first panel's legend missed the others')
    handles = [Line2D([], [], ls=line_style(p, kinds.get(p, "")), marker=palette.marker(p), ms=2.5, lw=0.9,
                      color=palette.color(p)) for p in drawn]
    labels = [label(p) for p in drawn]
    if len(axes_names) < rows * cols:  # the legend in the first free panel, so it covers no curve
        spare = axes[len(axes_names) // cols, len(axes_names) % cols]
        spare.axis("off")
        spare.legend(handles, labels, fontsize=6, ncol=2, loc="center")
    else:
        fig.legend(handles, labels, fontsize=6, ncol=6, loc="outside lower center")
    for k in range(len(axes_names) + 1, rows * cols):
        axes[k // cols, k % cols].set_visible(False)
    fig.suptitle("robustness: success rate [%] against each axis' value (what the per-axis scores average); each "
                 f"policy's line offset by up to ±{SUCCESS_SPREAD / 2:g} points so that equal rates stay visible",
                 fontsize=9)
    return _save(fig, path)


def learning_curves(curves: dict[str, list[list[dict[str, Any]]]], path: Path,
                    references: dict[str, float] | None = None) -> Path:
    """Validation score against environment steps and wall time: per label, mean and min–max band over seeds.

    Args:
        curves: label → one validation history per seed (``validation.json`` rows: ``timesteps``,
            ``score`` [rad/s], ``wall_time_s`` when recorded).  Seeds are aligned by validation index.
        path: the PNG to write.
        references: horizontal lines (e.g. a controller's score on the same validation scenarios).
    """
    fig, grid = _figure(1, 2, (11, 4))
    axes = grid[0]
    palette = Palette(curves)
    for name, runs in curves.items():
        runs = [r for r in runs if r]
        if not runs:
            continue
        n = min(len(r) for r in runs)
        score = np.array([[row["score"] for row in r[:n]] for r in runs], dtype=float)
        steps = np.array([row["timesteps"] for row in runs[0][:n]], dtype=float)
        walls = [[row.get("wall_time_s", np.nan) for row in r[:n]] for r in runs]
        wall = np.nanmean(np.array(walls, dtype=float), axis=0) / 60
        color = palette.color(name)
        for ax, x in ((axes[0], steps), (axes[1], wall)):
            if not np.isfinite(x).all():
                continue
            with np.errstate(invalid="ignore"):
                seeds = f"{len(runs)} seed" + ("s" if len(runs) > 1 else "")
                ax.plot(x, np.nanmean(score, axis=0), color=color, label=f"{name} ({seeds})")
                if len(runs) > 1:
                    ax.fill_between(x, np.nanmin(score, axis=0), np.nanmax(score, axis=0), color=color, alpha=0.2)
    for j, (name, value) in enumerate(sorted((references or {}).items(), key=lambda kv: kv[1])):
        for ax in axes:
            ax.axhline(value, color="k", linestyle="--", linewidth=0.8)
            lo, hi = ax.get_xlim()
            ax.text(lo + (hi - lo) * 0.3 * (j % 3), value, f" {name}", va="bottom" if j % 2 else "top", fontsize=7)
    for ax, xlabel in zip(axes, ("environment steps", "wall time [min]"), strict=True):
        ax.set_xlabel(xlabel)
        ax.set_ylabel("validation score [rad/s]")
        ax.set_yscale("log")
        _log_ticks(ax)
        ax.grid(True, which="both", alpha=0.3)
    axes[0].legend(fontsize=7)
    fig.suptitle("Learning curves: mean over training seeds, band min–max (validation scenarios only)")
    return _save(fig, path)


def _log_ticks(ax: Any) -> None:
    """Labelled ticks on a log y axis at 1, 2, 5 × 10ᵏ (1…9 × 10ᵏ, or round steps, where that gives fewer than 3).

    Matplotlib's default labels only the decades, so a curve within one decade got two labels, one of
    them a minor tick's ``9 × 10⁰``; these are plain numbers (``0.02``, ``5``, ``10``).
    """
    from matplotlib.ticker import FixedLocator, FuncFormatter, MaxNLocator, NullFormatter, NullLocator

    lo, hi = ax.get_ylim()
    if not (np.isfinite(lo) and np.isfinite(hi) and 0 < lo < hi):
        return
    decades = range(int(np.floor(np.log10(lo))), int(np.ceil(np.log10(hi))) + 1)
    for mantissas in ((1.0,), (1.0, 2.0, 5.0), tuple(float(m) for m in range(1, 10))):
        ticks = [m * 10.0**k for k in decades for m in mantissas if lo <= m * 10.0**k <= hi]
        if len(ticks) >= 3:
            break
    if len(ticks) < 3:  # within a factor of about two: evenly spaced round numbers
        ticks = [v for v in MaxNLocator(nbins=4, steps=[1, 2, 2.5, 5, 10]).tick_values(lo, hi) if lo <= v <= hi]
    ax.yaxis.set_major_locator(FixedLocator(ticks))
    ax.yaxis.set_major_formatter(FuncFormatter(lambda v, _: f"{v:.3g}"))
    ax.yaxis.set_minor_locator(NullLocator())
    ax.yaxis.set_minor_formatter(NullFormatter())
    ax.set_ylim(lo, hi)
