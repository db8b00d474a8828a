"""Drawing of the chain in the plane (the paper's Figure 7); imported only when rendering.

``rgb_array`` draws on an off-screen Agg canvas; ``human`` shows a pyplot window and
refreshes it at every step.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from envs.reference import reference_pose
from envs.scenarios import Scenario

_COLORS = ("tab:blue", "tab:orange", "tab:green", "tab:red", "tab:purple", "tab:brown")


class PlaneRenderer:
    """Draws the reference, each robot's path and its current pose.

    Args:
        agents: agent names, leader first.
        human: show a window instead of returning pixels.
        size: figure size in inches (at 100 dpi).
    """

    def __init__(self, agents: Sequence[str], human: bool = False, size: tuple[float, float] = (6.0, 4.5)) -> None:
        self.agents = list(agents)
        self.human = human
        if human:
            import matplotlib.pyplot as plt

            self._plt = plt
            self.fig = plt.figure(figsize=size, dpi=100)
        else:
            from matplotlib.backends.backend_agg import FigureCanvasAgg
            from matplotlib.figure import Figure

            self.fig = Figure(figsize=size, dpi=100)
            FigureCanvasAgg(self.fig)
        self.ax = self.fig.add_subplot(1, 1, 1)
        self._curve_key: tuple[float, ...] | None = None
        self._curve_xy: np.ndarray | None = None

    def _reference(self, scenario: Scenario) -> np.ndarray:
        curve = scenario.reference.curve(float(scenario.params.R), float(scenario.params.L))
        key = tuple(curve) + (scenario.duration,)
        if key != self._curve_key:
            t = np.linspace(0.0, scenario.duration, 2000)
            x, y, _ = reference_pose(t, curve)
            self._curve_xy, self._curve_key = np.stack([x, y], -1), key
        assert self._curve_xy is not None
        return self._curve_xy

    def draw(self, scenario: Scenario, trail: np.ndarray, time: float) -> np.ndarray | None:
        """Draw ``trail`` (T, N, 3) of poses (x, y, θ) [m, m, rad] at ``time`` [s]; pixels (H, W, 3) uint8."""
        ax = self.ax
        ax.clear()
        ref = self._reference(scenario)
        ax.plot(ref[:, 0], ref[:, 1], "k--", lw=0.8, label="reference")
        half_axle = float(scenario.params.L)
        for i, name in enumerate(self.agents):
            color = _COLORS[i % len(_COLORS)]
            ax.plot(trail[:, i, 0], trail[:, i, 1], color=color, lw=1.2, label=name)
            x, y, th = trail[-1, i]
            # Body: the wheel axle as a segment and the heading as an arrow.
            nx, ny = -np.sin(th) * half_axle, np.cos(th) * half_axle
            ax.plot([x - nx, x + nx], [y - ny, y + ny], color=color, lw=3)
            ax.annotate("", xy=(x + 0.08 * np.cos(th), y + 0.08 * np.sin(th)), xytext=(x, y),
                        arrowprops={"arrowstyle": "->", "color": color})
        ax.set_aspect("equal", adjustable="datalim")
        ax.set_xlabel("x [m]")
        ax.set_ylabel("y [m]")
        ax.set_title(f"{scenario.name}  t = {time:.2f} s")
        ax.legend(loc="upper right", fontsize=7)
        if self.human:
            self._plt.pause(1e-3)
            return None
        canvas = self.fig.canvas
        canvas.draw()
        return np.asarray(canvas.buffer_rgba())[..., :3].copy()  # type: ignore[attr-defined]

    def close(self) -> None:
        """Close the window (human mode)."""
        if self.human:
            self._plt.close(self.fig)


class CoreView:
    """What an env needs to render episode 0 of its core: the trail of poses and a lazy renderer.

    Both env views use it (``reset`` → [`start`][], ``step`` → [`record`][], ``render`` →
    [`frame`][]); the figure is created on the first frame.
    """

    def __init__(self, agents: Sequence[str], mode: str) -> None:
        self.agents, self.mode = list(agents), mode
        self.trail: list[np.ndarray] = []
        self._renderer: PlaneRenderer | None = None

    def start(self, core: Any) -> None:
        """A new episode: the trail restarts at the reset poses."""
        self.trail = [core.state[0, :, 2:5].copy()]

    def record(self, core: Any) -> np.ndarray | None:
        """Append the poses after a step; in human mode, redraw."""
        self.trail.append(core.state[0, :, 2:5].copy())
        return self.frame(core) if self.mode == "human" else None

    def frame(self, core: Any) -> np.ndarray | None:
        """Draw the current episode (pixels in rgb_array mode)."""
        if self._renderer is None:
            self._renderer = PlaneRenderer(self.agents, human=self.mode == "human")
        return self._renderer.draw(core.scenarios[0], np.asarray(self.trail), float(core.time[0]))

    def close(self) -> None:
        """Release the figure."""
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None
