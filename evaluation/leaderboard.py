"""Leaderboard tables from per-episode records: one row per policy, as Markdown, CSV and rich.

Two tables per suite: the **main table** ([`MAIN_COLUMNS`][]: rank, policy, kind, success %, score IQM
with its CI, CVaR, divergence %, training budget), printed in the terminal and first in
``leaderboard.md``, and the **full table** ([`COLUMNS`][]) after it and in the CSV.  Rows rank by
score IQM, the success rate a column beside it ([`evaluation.aggregate.rank`][]); a policy trained with
several seeds is scored by its per-episode means over its seeds ([`evaluation.aggregate`][]).
"""

from __future__ import annotations

import csv
import io
import re
from collections import defaultdict
from typing import Any

import numpy as np

from evaluation.aggregate import rank, summarize
from evaluation.success import CVAR_FRACTION, cap_text, capped_score, default_tolerance, succeeded
from evaluation.tasks import get_scoring
from evaluation.tasks.base import UNITS_TEXT
from evaluation.tasks.formation import FORMATION_UNITS as FORMATION_UNITS

COLUMNS = ("rank", "policy", "kind", "success_rate", "success_ci", "iqm", "iqm_ci", "seed_iqm", "cvar", "cvar_ci",
           "mean", "mean_ci", "divergence_rate", "episodes", "leader_rmse", "follower_rmse", "separation_rmse",
           "bearing_rmse", "min_distance", "collisions", "peak_error", "control_energy", "torque_variation",
           "estimate_rmse", "training")

#: The main table's columns (the score and its CI in one cell).
MAIN_COLUMNS = ("rank", "policy", "kind", "success_rate", "iqm", "cvar", "divergence_rate", "training")

#: Columns of the formation task only (mean over followers and episodes; min_distance the least, collisions the sum):
#: blank unless the table's task fills them
#: ([`evaluation.tasks.TaskScoring.table_columns`][evaluation.tasks.base.TaskScoring.table_columns]).
FORMATION_COLUMNS = ("separation_rmse", "bearing_rmse", "min_distance", "collisions")


def reads_truth(policy: str) -> bool:
    """True for the oracle, alone or under the formation law: a bound, starred in every table."""
    return policy == "oracle" or policy.endswith(":oracle")


def code(name: str) -> str:
    """``name`` as Markdown inline code (a table cell's policy name: the site does not wrap code mid-word).

    A name already in backticks is kept; one holding a backtick gets a fence one backtick longer than its
    longest run, padded with spaces (CommonMark's rule).
    """
    if len(name) > 1 and name.startswith("`") and name.endswith("`"):
        return name
    run = max((len(ticks) for ticks in re.findall("`+", name)), default=0)
    fence = "`" * (run + 1)
    return f"{fence} {name} {fence}" if run else f"`{name}`"


def _nanmean(values: list[float]) -> float:
    arr = np.asarray(values, dtype=float)
    arr = arr[np.isfinite(arr)]
    return float(arr.mean()) if arr.size else float("nan")


def episode_sets(records: list[dict[str, Any]], suite: str, first: list[str] | None = None) -> list[list[str]]:
    """The policies of ``suite``'s records grouped by the episodes they ran: a table ranks one group only.

    Two policies are comparable when they ran the same (scenario spec, seed) pairs, every model of a policy
    trained with several seeds the same ones.  Groups come largest first (ties: the group holding the
    earliest of ``first``, then by name); a policy whose models ran different episodes is a group of its own.
    """
    runs: dict[str, dict[str, set[tuple[str, int]]]] = defaultdict(lambda: defaultdict(set))
    for r in records:
        if r["suite"] == suite:
            runs[r["policy"]][r.get("member", r["policy"])].add((r["scenario_hash"], r["seed"]))
    groups: dict[Any, list[str]] = defaultdict(list)
    for policy in sorted(runs):
        sets = list(runs[policy].values())
        same = all(s == sets[0] for s in sets)
        groups[frozenset(sets[0]) if same else ("models differ", policy)].append(policy)
    order = {p: i for i, p in enumerate(first or [])}
    return sorted(groups.values(), key=lambda g: (-len(g), min(order.get(p, len(order)) for p in g), g))


def episodes_of(records: list[dict[str, Any]], suite: str) -> dict[str, dict[tuple[str, int, str], dict[str, Any]]]:
    """One record per episode of each policy of ``suite``: {policy: {(scenario_hash, seed, member): record}}.

    Every record of an episode (one per robot) carries the episode's score, divergence and scale;
    the leader's is kept.
    """
    out: dict[str, dict[tuple[str, int, str], dict[str, Any]]] = defaultdict(dict)
    for r in records:
        if r["suite"] == suite:
            key = (r["scenario_hash"], r["seed"], r.get("member", r["policy"]))
            if key not in out[r["policy"]] or r["agent"] == "leader":
                out[r["policy"]][key] = r
    return out


def table(records: list[dict[str, Any]], suite: str, kinds: dict[str, str] | None = None,
          training: dict[str, str] | None = None, tolerance: float | None = None) -> list[dict[str, Any]]:
    """Rows of the leaderboard of ``suite``, best first (ranking rule: [`evaluation.aggregate.rank`][]).

    ``tolerance`` is the suite's success tolerance ([`evaluation.success`][]; None: the task's default).
    """
    kinds, training = kinds or {}, training or {}
    episodes = episodes_of(records, suite)
    per_agent: dict[str, dict[str, list[float]]] = defaultdict(lambda: defaultdict(list))
    task = "wheel_speed"  # the table's task: that of its records (another than the wheel-speed task if any)
    for r in records:
        if r["suite"] != suite:
            continue
        if r.get("task", "wheel_speed") != "wheel_speed":
            task = r["task"]
        if r["failed"]:
            continue
        acc = per_agent[r["policy"]]
        role = "leader" if r["agent"] == "leader" else "follower"
        acc[f"{role}_rmse"].append(r["metrics"]["rmse_mean"])
        for key in FORMATION_COLUMNS:
            if key in r["metrics"]:
                acc[key].append(r["metrics"][key])
        peak = get_scoring(r.get("task", "wheel_speed")).peak_error(r["metrics"])
        if peak is not None:
            acc["peak_error"].append(peak)
        acc["control_energy"].append(r["metrics"]["control_energy"])
        acc["torque_variation"].append(sum(r["metrics"]["torque_variation"]))
        if "estimate_rmse" in r["metrics"]:
            acc["estimate_rmse"].append(float(np.mean(r["metrics"]["estimate_rmse"])))
    summaries = {p: summarize([capped_score(e) for e in eps.values()], [e["failed"] for e in eps.values()],
                              [k[2] for k in eps], [succeeded(e, tolerance) for e in eps.values()],
                              episodes=[k[:2] for k in eps])
                 for p, eps in episodes.items()}
    scoring = get_scoring(task)
    rows = []
    for i, policy in enumerate(rank(summaries), start=1):
        s = summaries[policy]
        acc = per_agent[policy]
        rows.append({"rank": i, "policy": policy, "kind": kinds.get(policy, ""),
                     **{k: s[k] for k in ("success_rate", "success_ci", "iqm", "iqm_ci", "cvar", "cvar_ci", "mean",
                                          "mean_ci", "divergence_rate", "episodes")},
                     "seed_iqm": _spread(s),
                     **{k: _nanmean(acc[k]) for k in ("leader_rmse", "follower_rmse", "peak_error", "control_energy",
                                                      "torque_variation", "estimate_rmse")},
                     **dict.fromkeys(FORMATION_COLUMNS, ""),
                     **scoring.table_columns(acc, len({k[2] for k in episodes[policy]})),
                     "task": task, "tolerance": default_tolerance(task) if tolerance is None else tolerance,
                     "training": training.get(policy, "")})
    return rows


def _spread(summary: dict[str, Any]) -> str:
    """Per-seed IQMs of a policy trained with several seeds ('' otherwise), e.g. '0.031 / 0.035 / 0.052'."""
    values = summary.get("group_iqm")
    if not values:
        return ""
    text = " / ".join("–" if not np.isfinite(v) else f"{v:.3g}" for v in values)
    rates = summary.get("group_success_rate", [])
    if any(r < 1 for r in rates):
        text += " (success " + " / ".join(f"{100 * r:.0f} %" for r in rates) + ")"
    return text


def _fmt(value: Any, key: str) -> str:
    if isinstance(value, tuple | list):
        return f"[{_fmt(value[0], key)}, {_fmt(value[1], key)}]"
    if isinstance(value, float):
        if not np.isfinite(value):
            return "–"
        if key in ("divergence_rate", "success_rate"):
            return f"{100 * value:.0f} %" if value in (0.0, 1.0) or 0.01 <= value <= 0.99 else f"{100 * value:.1f} %"
        if key in ("control_energy", "collisions"):
            return f"{value:.3g}"
        return f"{value:.4f}" if abs(value) >= 1e-3 or value == 0 else f"{value:.2e}"
    return str(value)


HEADERS = {"rank": "#", "policy": "policy", "kind": "kind", "success_rate": "success", "success_ci": "95 % CI",
           "iqm": "score IQM", "iqm_ci": "95 % CI", "seed_iqm": "IQM per training seed",
           "cvar": "CVaR 10 %", "cvar_ci": "95 % CI", "mean": "score mean", "mean_ci": "95 % CI",
           "divergence_rate": "diverged", "episodes": "episodes",
           "leader_rmse": "leader RMSE", "follower_rmse": "follower RMSE", "peak_error": "peak |e|",
           "control_energy": "∫τᵀτ dt", "torque_variation": "TV(τ)", "estimate_rmse": "b̂ RMSE",
           "separation_rmse": "l RMSE", "bearing_rmse": "ψ RMSE", "min_distance": "min distance",
           "collisions": "collisions", "training": "training budget"}
MAIN_HEADERS = {**HEADERS, "iqm": "score IQM [95 % CI]", "cvar": "CVaR 10 %"}
UNITS = UNITS_TEXT


def task_of(rows: list[dict[str, Any]]) -> str:
    """The task of a table's rows (the wheel-speed task for none)."""
    return str(rows[0].get("task", "wheel_speed")) if rows else "wheel_speed"


def score_text(rows: list[dict[str, Any]]) -> str:
    """The primary score of a table's rows: their task's (slot error, wheel tracking RMSE, ...)."""
    return get_scoring(task_of(rows)).score_text


def success_text(rows: list[dict[str, Any]]) -> str:
    """How a table's rows decide success and count divergence (the note under every table)."""
    task = task_of(rows)
    tol = rows[0]["tolerance"] if rows else default_tolerance("wheel_speed")
    rule = get_scoring(task).rule_text(tol)
    return (f"Success: the episode did not diverge, with {rule}; rows rank by score IQM (success breaks exact ties "
            f"only).  IQM, mean and CVaR {100 * CVAR_FRACTION:g} % (the mean of the worst tenth of the episodes) are "
            f"over all episodes (a policy trained with several seeds: over each episode's mean over its seeds, CIs "
            f"resampling episodes and seeds crossed); {cap_text(task)}.  Overlapping CIs do not make "
            f"a tie: the paired comparisons (paired_<suite>.md) compare two policies episode by episode.")


def _units(rows: list[dict[str, Any]]) -> str:
    return get_scoring(task_of(rows)).units_text


def _columns(rows: list[dict[str, Any]], which: tuple[str, ...] = COLUMNS) -> list[str]:
    """Columns with content; CIs and the episode count only when some policy has several episodes."""
    several = any(r["episodes"] > 1 for r in rows)
    return [c for c in which if any(r.get(c) not in ("", None) for r in rows)
            and (several or not (c.endswith("_ci") or c in ("mean", "cvar")))]


def _cell(r: dict[str, Any], c: str, main: bool) -> str:
    if c == "policy":
        return r["policy"] + ("*" if reads_truth(r["policy"]) else "")
    if main and c == "iqm" and r["episodes"] > 1:
        return f"{_fmt(r['iqm'], c)} {_fmt(r['iqm_ci'], c)}"
    return _fmt(r[c], c)


def _markdown_table(rows: list[dict[str, Any]], cols: list[str], headers: dict[str, str], main: bool) -> list[str]:
    lines = ["| " + " | ".join(headers[c].replace("|", "\\|") for c in cols) + " |", "|" + "---|" * len(cols)]
    lines += ["| " + " | ".join(code(_cell(r, c, main)) if c == "policy" else _cell(r, c, main) for c in cols) + " |"
              for r in rows]
    return lines


def markdown(rows: list[dict[str, Any]], suite: str, provenance: str = "") -> str:
    """The main table, then the full one, as Markdown with the primary score stated in the header."""
    lines = [f"**{suite}** — primary score: {score_text(rows)}." + (f" {provenance}" if provenance else ""), ""]
    lines += _markdown_table(rows, _columns(rows, MAIN_COLUMNS), MAIN_HEADERS, main=True)
    lines += ["", success_text(rows), "", f"All metrics of **{suite}**:", ""]
    lines += _markdown_table(rows, _columns(rows), HEADERS, main=False)
    lines += ["", _units(rows) + "  Per-robot columns (RMSE, peak, energy, TV, b̂) average the episodes that did "
              "not diverge.", ""]
    return "\n".join(lines)


_INTERVALS = ("success_ci", "iqm_ci", "cvar_ci", "mean_ci")


def csv_text(rows: list[dict[str, Any]], suite: str) -> str:
    """The full table as CSV, one row per policy, CIs split into low/high columns."""
    buf = io.StringIO()
    fields = ["suite", "task", "tolerance"] + [c for c in COLUMNS if c not in _INTERVALS] + \
        [f"{c}_{end}" for c in _INTERVALS for end in ("low", "high")]
    writer = csv.DictWriter(buf, fieldnames=fields, extrasaction="ignore")
    writer.writeheader()
    for r in rows:
        row = {k: v for k, v in r.items() if k not in _INTERVALS}
        row["suite"] = suite
        for c in _INTERVALS:
            row[f"{c}_low"], row[f"{c}_high"] = r[c]
        writer.writerow(row)
    return buf.getvalue()


def rich_table(rows: list[dict[str, Any]], suite: str) -> Any:
    """The main table as a ``rich.table.Table`` for the terminal (the full one is in leaderboard.md/.csv)."""
    from rich.markup import escape
    from rich.table import Table

    cols = _columns(rows, MAIN_COLUMNS)
    t = Table(title=escape(f"{suite}: primary score = {score_text(rows)}"),
              caption=escape(success_text(rows)), title_justify="left")
    one = bool(rows) and all(r["episodes"] == 1 for r in rows)  # no interquartile mean of a single episode
    for c in cols:
        header = "score (one episode)" if c == "iqm" and one else MAIN_HEADERS[c]
        # The policy's name is what --policy takes: folded onto more lines if it must, never cut to "ppo:runs/p…".
        policy = c == "policy" and bool(rows)
        t.add_column(header, justify="left" if c in ("policy", "kind", "training") else "right",
                     overflow="fold" if policy else "ellipsis",
                     min_width=min(40, max(len(r["policy"]) for r in rows) + 1) if policy else None)
    for r in rows:
        t.add_row(*(escape(_cell(r, c, main=True)) for c in cols))
    return t
