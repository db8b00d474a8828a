"""Per-agent tables for the terminal (what one scenario did to each robot), and notes on a run's seeds."""

from __future__ import annotations

import re
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

#: The committed tables (``docs/results/<suite>/leaderboard.md``) that [`seeds_notes`][] compares a run with.
COMMITTED = Path(__file__).resolve().parents[1] / "docs" / "results"

#: A task's own per-agent table by task name ([`register_agent_table`][]); a task not here gets the wheel table.
AGENT_TABLES: dict[str, Callable[[list[dict[str, Any]], str], Any]] = {}


def register_agent_table(task: str, make: Callable[[list[dict[str, Any]], str], Any]) -> None:
    """Make ``make(records, suite)`` the per-agent table of ``task``'s suites (instead of the wheel table)."""
    AGENT_TABLES[task] = make


def _cell(value: float, spec: str) -> str:
    """``value`` formatted by ``spec``; ``–`` where there is none (NaN: no episode had it), as the leaderboard."""
    return format(value, spec) if np.isfinite(value) else "–"


def agent_table(records: list[dict[str, Any]], suite: str, title: str | None = None) -> Any:
    """Rich table: per policy × scenario × agent, RMSE per wheel, peak error, effort, chattering, b̂ error.

    A task with a table of its own ([`AGENT_TABLES`][]) gets it instead: for the formation task slot,
    separation and bearing errors, the closest distance and collisions.  ``title``: what the table is
    called (default the suite's name).
    """
    own = next((AGENT_TABLES[t] for r in records if r["suite"] == suite and (t := r.get("task")) in AGENT_TABLES),
               None)
    if own is not None:
        table = own(records, suite)
        if title is not None:
            table.title = f"{title}: per agent (mean over seeds)"
        return table

    t = _table(title or suite, "RMSE, peak |e| in rad/s; ∫τᵀτ dt in N²·m²·s; TV(τ) in N·m; b̂ RMSE in rad/s²; "
                      "follower 'vs ref' is its error against the chain's original reference",
               ("RMSE R", "RMSE L", "peak |e|", "∫τᵀτ dt", "TV(τ)", "b̂ RMSE", "vs ref", "diverged"))
    for (policy, scenario, agent), rs in _groups(records, suite).items():
        ok = [r for r in rs if not r["failed"]]

        def mean(f: Any, ok: list[dict[str, Any]] = ok) -> float:
            vals = [f(r["metrics"]) for r in ok]
            vals = [v for v in vals if v is not None]
            return float(np.mean(vals)) if vals else float("nan")

        t.add_row(policy, scenario, agent, _cell(mean(lambda m: m['rmse'][0]), ".4f"),
                  _cell(mean(lambda m: m['rmse'][1]), ".4f"), _cell(mean(lambda m: max(m['peak_error'])), ".4f"),
                  _cell(mean(lambda m: m['control_energy']), ".3g"),
                  _cell(mean(lambda m: sum(m['torque_variation'])), ".4f"),
                  _cell(mean(lambda m: np.mean(m['estimate_rmse']) if 'estimate_rmse' in m else None), ".3f"),
                  _cell(mean(lambda m: np.mean(m['rmse_vs_reference'])), ".4f") if agent != "leader" else "",
                  f"{len(rs) - len(ok)}/{len(rs)}")
    return t


def _formation_table(records: list[dict[str, Any]], suite: str) -> Any:
    columns = (("slot RMSE", "formation_rmse"), ("l RMSE", "separation_rmse"), ("ψ RMSE", "bearing_rmse"),
               ("peak slot", "peak_slot_error"), ("min distance", "min_distance"), ("collisions", "collisions"))
    t = _table(suite, "slot, l errors and distances in m, ψ in rad (after the first 5 s, less 5 s after each formation "
                      "change); the leader's RMSE is its wheel tracking [rad/s]",
               ("wheel RMSE", *(c for c, _ in columns), "diverged"))
    for (policy, scenario, agent), rs in _groups(records, suite).items():
        ok = [r["metrics"] for r in rs if not r["failed"]]

        def cell(key: str, ok: list[dict[str, Any]] = ok) -> str:
            vals = [m[key] for m in ok if key in m]
            return f"{np.mean(vals):.4g}" if vals else ""

        wheel = cell("rmse_mean") if agent == "leader" else ""
        t.add_row(policy, scenario, agent, wheel, *(cell(k) for _, k in columns), f"{len(rs) - len(ok)}/{len(rs)}")
    return t


register_agent_table("formation", _formation_table)


def _table(suite: str, caption: str, columns: tuple[str, ...]) -> Any:
    """An empty per-agent rich table: policy, scenario and agent, then ``columns`` (right-aligned)."""
    from rich.table import Table

    t = Table(title=f"{suite}: per agent (mean over seeds)", title_justify="left", caption=caption)
    for col in ("policy", "scenario", "agent", *columns):
        t.add_column(col, justify="left" if col in ("policy", "scenario", "agent") else "right")
    return t


def _groups(records: list[dict[str, Any]], suite: str) -> dict[tuple[str, str, str], list[dict[str, Any]]]:
    """The records of ``suite`` by (policy, scenario, agent), in the order they first appear."""
    groups: dict[tuple[str, str, str], list[dict[str, Any]]] = {}
    for r in records:
        if r["suite"] == suite:
            groups.setdefault((r["policy"], r["scenario"], r["agent"]), []).append(r)
    return groups


def committed_seeds(suite: str, results: Path | None = None) -> int | None:
    """The seeds per noisy scenario of ``suite``'s committed table (its leaderboard.md's first line), None if none."""
    path = (COMMITTED if results is None else results) / suite / "leaderboard.md"
    try:
        with path.open(encoding="utf-8") as f:
            first = f.readline(4096)
    except OSError:
        return None
    match = re.search(r"seeds per noisy scenario: (\d+)", first)
    return int(match[1]) if match else None


def seeds_notes(config: Any, results: Path | None = None) -> list[str]:
    """One line per named suite whose noisy scenarios ran with fewer seeds than its committed table.

    Fewer noise realizations move the scores and can reorder close rows (at ``--seeds 1`` the robustness
    suite ranks pid first, at the committed ``--seeds 3`` it does not), so the run says why it differs.
    """
    notes = []
    for suite in config.suites:
        if not any(e.scenario.sensor_noise > 0 for e in suite.entries):
            continue
        committed = committed_seeds(suite.name, results)
        if committed is not None and config.seeds < committed:
            notes.append(f"note: the {suite.name} suite's noisy scenarios ran with --seeds {config.seeds}; its "
                         f"committed table (docs/results/{suite.name}/leaderboard.md, the README's) used --seeds "
                         f"{committed}, so scores and close ranks differ from it")
    return notes
