"""Figures of one formation-task episode: paths in the plane, formation errors over time, an animation.

``formation_figures`` writes ``formation_paths.png`` (every robot's path, the robots drawn at a few
instants with their slots marked), ``formation_errors.png`` (separation and bearing error of every
follower against time, events shaded) and ``formation.gif`` (the episode as at most [`GIF_FRAMES`][]
evenly spaced frames at [`GIF_FPS`][] frames per second), each written atomically.
"""

from __future__ import annotations

import os
import tempfile
from pathlib import Path
from typing import Any

import numpy as np

from evaluation.figures import _figure, _save
from evaluation.rollout import Trajectory

#: Most frames of the animation, and its frame rate [1/s].
GIF_FRAMES = 120
GIF_FPS = 10

_COLORS = ("black", "tab:blue", "tab:orange", "tab:green", "tab:red", "tab:purple")


def _color(i: int) -> str:
    return _COLORS[i % len(_COLORS)]


def slots(traj: Trajectory, b: int) -> np.ndarray:
    """Slot positions s_i (x, y) ``(T + 1, N, 2)`` [m]: the reference point q_i less the slot error (leader: NaN)."""
    assert traj.formation is not None
    task = traj.scenarios[b].formation
    assert task is not None
    pose = traj.pose[:, b].astype(float)
    q = pose[..., :2] + task.offset * np.stack([np.cos(pose[..., 2]), np.sin(pose[..., 2])], axis=-1)
    out = q - traj.formation[:, b, :, 2:4].astype(float)
    out[:, 0] = np.nan
    return out


def _robot(ax: Any, pose: np.ndarray, radius: float, color: str) -> None:
    """A robot as a circle of its radius with a heading tick."""
    from matplotlib.patches import Circle

    x, y, th = pose
    ax.add_patch(Circle((x, y), radius, fill=False, color=color, lw=1.0))
    ax.plot([x, x + 1.6 * radius * np.cos(th)], [y, y + 1.6 * radius * np.sin(th)], color=color, lw=1.0)


def formation_figures(traj: Trajectory, b: int, out_dir: Path, policy: str) -> list[Path]:
    """Write the three formation figures of episode b into ``out_dir``; returns their paths."""
    out_dir = Path(out_dir)
    n = int(traj.valid_steps[b]) + 1
    return [_paths(traj, b, n, out_dir / "formation_paths.png", policy),
            _errors(traj, b, n, out_dir / "formation_errors.png", policy),
            _animation(traj, b, n, out_dir / "formation.gif", policy)]


def _title(traj: Trajectory, b: int, policy: str) -> str:
    return f"{policy} on {traj.scenarios[b].name}"


def _paths(traj: Trajectory, b: int, n: int, path: Path, policy: str) -> Path:
    fig, axes = _figure(1, 1, (7.0, 5.5))
    ax = axes[0, 0]
    pose, slot = traj.pose[:n, b].astype(float), slots(traj, b)[:n]
    radius = float(traj.scenarios[b].params.L)
    for i, name in enumerate(traj.agents):
        ax.plot(pose[:, i, 0], pose[:, i, 1], color=_color(i), lw=0.8, label=name)
    for k in np.linspace(0, n - 1, 6).astype(int):
        for i in range(len(traj.agents)):
            _robot(ax, pose[k, i], radius, _color(i))
            if i:
                ax.plot(*slot[k, i], "x", color=_color(i), ms=6)
        ax.annotate(f"{traj.time[k]:.0f} s", pose[k, 0, :2], fontsize=7, xytext=(4, 4), textcoords="offset points")
    ax.plot([], [], "kx", label="slots (×)")
    ax.set_aspect("equal")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_title(_title(traj, b, policy), fontsize=9)
    ax.legend(fontsize=7, loc="best")
    return _save(fig, path)


def _errors(traj: Trajectory, b: int, n: int, path: Path, policy: str) -> Path:
    assert traj.formation is not None
    fig, axes = _figure(2, 1, (7.5, 5.0))
    t = traj.time[:n]
    err = traj.formation[:n, b].astype(float)
    for row, (col, label, scale) in enumerate(((0, "separation error l − l_d [m]", 1.0),
                                               (1, "bearing error ψ − ψ_d [deg]", 180.0 / np.pi))):
        ax = axes[row, 0]
        for i, name in enumerate(traj.agents[1:], start=1):
            ax.plot(t, err[:, i, col] * scale, color=_color(i), lw=0.9, label=name)
        for e in traj.scenarios[b].events:
            ax.axvspan(e.start, e.end, color="tab:blue" if e.formation is not None else "grey", alpha=0.1, lw=0)
        ax.axhline(0.0, color="grey", lw=0.5)
        ax.set_ylabel(label)
        ax.set_xlabel("time [s]")
        ax.legend(fontsize=7)
    axes[0, 0].set_title(_title(traj, b, policy) + " (blue: formation change, grey: other events)", fontsize=9)
    return _save(fig, path)


def _animation(traj: Trajectory, b: int, n: int, path: Path, policy: str) -> Path:
    from matplotlib.animation import FuncAnimation, PillowWriter

    pose, slot = traj.pose[:n, b].astype(float), slots(traj, b)[:n]
    frames = np.unique(np.linspace(0, n - 1, min(GIF_FRAMES, n)).astype(int))
    radius = float(traj.scenarios[b].params.L)
    fig, axes = _figure(1, 1, (5.0, 4.0))
    fig.set_dpi(80)
    ax = axes[0, 0]
    pad = 0.3
    ax.set_xlim(np.nanmin(pose[..., 0]) - pad, np.nanmax(pose[..., 0]) + pad)
    ax.set_ylim(np.nanmin(pose[..., 1]) - pad, np.nanmax(pose[..., 1]) + pad)
    ax.set_aspect("equal")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")

    def draw(k: int) -> list[Any]:
        for artist in list(ax.lines) + list(ax.patches):
            artist.remove()
        for i in range(len(traj.agents)):
            ax.plot(pose[: k + 1, i, 0], pose[: k + 1, i, 1], color=_color(i), lw=0.6)
            _robot(ax, pose[k, i], radius, _color(i))
            if i:
                ax.plot(*slot[k, i], "x", color=_color(i), ms=5)
        ax.set_title(f"{_title(traj, b, policy)}  t = {traj.time[k]:.1f} s", fontsize=8)
        return []

    animation = FuncAnimation(fig, draw, frames=frames, blit=False)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(suffix=".gif", dir=path.parent)
    os.close(fd)
    try:
        animation.save(tmp, writer=PillowWriter(fps=GIF_FPS))
        os.chmod(tmp, 0o644)  # mkstemp makes it private; a result file is as readable as the PNGs
        os.replace(tmp, path)
    finally:
        if os.path.exists(tmp):
            os.unlink(tmp)
    return path
