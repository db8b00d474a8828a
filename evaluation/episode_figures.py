"""The figures of one episode, by its scenario's task: the paper's Figures 3–7, or the task's own.

[`episode_figures`][] draws what [`EPISODE_FIGURES`][] names for the episode's task (the formation
task's paths, slot errors and animation, [`evaluation.formation_figures`][]), else the paper's wheel
figures ([`evaluation.figures.paper_figures`][]); a task adds its own with [`register_figures`][].
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

from evaluation import figures
from evaluation.formation_figures import formation_figures
from evaluation.rollout import Trajectory

#: ``figures(traj, b, out_dir, policy) -> [paths]`` of a task, by task name.
EPISODE_FIGURES: dict[str, Callable[[Trajectory, int, Path, str], list[Path]]] = {"formation": formation_figures}


def register_figures(task: str, figures: Callable[[Trajectory, int, Path, str], list[Path]]) -> None:
    """Make ``figures`` the episode figures of ``task`` (instead of the paper's wheel figures)."""
    EPISODE_FIGURES[task] = figures


def episode_figures(traj: Trajectory, b: int, out_dir: Path, policy: str) -> list[Path]:
    """The figures of episode b of ``traj`` (policy ``policy``) as PNG/GIF files in ``out_dir``: the task's own."""
    own = EPISODE_FIGURES.get(traj.scenarios[b].task)
    return (own or figures.paper_figures)(traj, b, out_dir, policy)  # looked up now: a test may replace it
