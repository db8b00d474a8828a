"""Per-axis robustness scores of the robustness suite (in the style of the RealAIGym robustness leaderboard).

For each perturbation axis of the robustness suite ([`evaluation.suites.ROBUSTNESS_GRID`][]: one
parameter swept over a grid from the nominal plant, nothing else perturbed) a policy's **axis score**
is its success fraction over the axis' sweep points × noise seeds (× training seeds for a learned
policy); its **overall robustness score** is the equal-weight mean of its axis scores.  Success is the
suite's rule ([`evaluation.success`][]).  The table's rows keep the suite's main table's order and
rank (its ``#``), so a policy sits on the same line in both; without one they sort by the overall score.

Learned policies were trained on the heldout family ([`envs.randomize.PERTURBATION_FAMILY`][]);
[`training_range`][] states, per axis, the values that family reaches, and the table marks with † an
axis on which the sweep leaves it (the learned rows there are extrapolating).
"""

from __future__ import annotations

from collections import defaultdict
from typing import Any

import numpy as np

from common.kinds import is_learned
from evaluation.leaderboard import code, episodes_of, reads_truth
from evaluation.success import succeeded


def training_range(axis: str) -> tuple[float, float] | None:
    """The values of ``axis`` the learned policies' training family reaches (None: the axis is not swept there).

    Mass, d and J: the family's base factor times its event factor (both uniform ranges).  The input
    gain r scales M and J by 1/r together, so it is inside while 1/r is inside both their ranges.
    Reference speed: the family draws Lissajous periods of 20-45 s against the paper's 30 s (factors
    0.67-1.5).  Torque limit and chain length are the family's fixed values.
    """
    from envs.randomize import PERTURBATION_FAMILY as f

    def product(event: tuple[float, float]) -> tuple[float, float]:
        return f.base_scale[0] * event[0], f.base_scale[1] * event[1]

    mass, d, J = product(f.mass_scale), product(f.d_scale), product(f.J_scale)
    ranges: dict[str, tuple[float, float]] = {
        "mass_scale": mass, "d_scale": d, "J_scale": J,
        "disturbance_right": (0.0, f.disturbance[1]), "disturbance_left": (0.0, f.disturbance[1]),
        "sensor_noise": f.sensor_noise, "measurement_delay": (float(f.measurement_delay[0]),
                                                              float(f.measurement_delay[1])),
        "torque_limit": (f.base.torque_limit, f.base.torque_limit),
        "input_gain": (1.0 / min(mass[1], J[1]), 1.0 / max(mass[0], J[0])),
        "reference_speed": (30.0 / 45.0, 30.0 / 20.0),
        "followers": (float(f.base.followers), float(f.base.followers)),
    }
    return ranges.get(axis)


def axis_scores(records: list[dict[str, Any]], tolerance: float | None = None,
                suite: str = "robustness") -> dict[str, dict[str, float]]:
    """{policy: {axis: success fraction}} over the records of ``suite`` that carry an axis (``dimension``)."""
    wins: dict[str, dict[str, list[bool]]] = defaultdict(lambda: defaultdict(list))
    for policy, eps in episodes_of(records, suite).items():
        for rec in eps.values():
            if rec.get("dimension") is not None:
                wins[policy][rec["dimension"]].append(succeeded(rec, tolerance))
    return {p: {a: float(np.mean(v)) for a, v in axes.items()} for p, axes in wins.items()}


def table(records: list[dict[str, Any]], kinds: dict[str, str], grid: dict[str, tuple[tuple[float, ...], str]],
          tolerance: float | None = None, ranks: dict[str, int] | None = None) -> list[dict[str, Any]]:
    """Rows ``{"rank", "policy", "kind", "overall", "axes": {axis: fraction}, "outside": [axes]}``.

    Args:
        records: the robustness suite's episode records (those without an axis are ignored).
        kinds: every policy's kind (learned policies get the † of [`training_range`][]).
        grid: the axes and their sweep points ([`evaluation.suites.ROBUSTNESS_GRID`][]).
        tolerance: the suite's success tolerance (None: its task's default).
        ranks: the main table's rank of each policy (its ``#``): the rows keep that order and number,
            policies it does not rank after them; None: best overall first, numbered from 1.
    """
    scores = axis_scores(records, tolerance)
    axes = [a for a in grid if any(a in s for s in scores.values())]
    rows: list[dict[str, Any]] = []
    for policy, per in scores.items():
        values = [per[a] for a in axes if a in per]
        learned = is_learned(kinds.get(policy, ""))
        outside = [a for a in axes if learned and _leaves(a, grid[a][0])]
        rows.append({"policy": policy, "kind": kinds.get(policy, ""), "axes": per, "outside": outside,
                     "overall": float(np.mean(values)) if values else float("nan")})
    rows.sort(key=lambda r: (-r["overall"], r["policy"]))
    if ranks is None:
        for i, r in enumerate(rows, start=1):
            r["rank"] = i
        return rows
    for r in rows:
        r["rank"] = ranks.get(r["policy"])
    return sorted(rows, key=lambda r: (r["rank"] is None, r["rank"] or 0))  # stable: unranked ones by overall


def _leaves(axis: str, values: tuple[float, ...]) -> bool:
    span = training_range(axis)
    return span is not None and any(v < span[0] - 1e-12 or v > span[1] + 1e-12 for v in values)


def markdown(rows: list[dict[str, Any]], grid: dict[str, tuple[tuple[float, ...], str]], source: str = "",
             ranked: bool = False) -> str:
    """The per-axis table: a column per axis, the overall score, † where a learned policy extrapolates.

    ``ranked``: the rows are in the main table's order with its ranks ([`table`][] given ``ranks``),
    which the table's header then says.
    """
    axes = [a for a in grid if any(a in r["axes"] for r in rows)]
    lines = ["**robustness** — per-axis robustness scores: the success fraction over each axis' sweep points × "
             "seeds, and their equal-weight mean (overall)" + ("; rows in the main table's order, # its rank"
                                                                 if ranked else "; best overall first")
             + "." + (f" {source}" if source else ""), "",
             "| # | policy | kind | overall | " + " | ".join(axes) + " |", "|" + "---|" * (4 + len(axes))]
    for i, r in enumerate(rows, start=1):
        name = code(r["policy"] + ("*" if reads_truth(r["policy"]) else ""))
        cells = [f"{100 * r['axes'][a]:.0f} %" + (" †" if a in r["outside"] else "") if a in r["axes"] else "–"
                 for a in axes]
        number = r.get("rank", i)  # a results.json of before the rank was kept: the row's position
        lines.append(f"| {'–' if number is None else number} | {name} | {r['kind']} | {100 * r['overall']:.0f} % | "
                     + " | ".join(cells) + " |")
    notes = []
    for a in axes:
        span = training_range(a)
        values = ", ".join(f"{v:g}" for v in grid[a][0])
        inside = f"; training family: {span[0]:.3g}–{span[1]:.3g}" if span else ""
        notes.append(f"{a} ({grid[a][1]}): {values}{inside}")
    lines += ["", "Sweep points per axis (" + "; ".join(notes) + ").  † the sweep leaves the range the learned "
              "policies were trained on (they extrapolate there).  * the oracle reads ground truth.", ""]
    return "\n".join(lines)
