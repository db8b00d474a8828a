"""Per-agent tables for the terminal (what one scenario did to each robot)."""

from __future__ import annotations

from typing import Any

import numpy as np


def agent_table(records: list[dict[str, Any]], suite: str) -> Any:
    """Rich table: per policy × scenario × agent, RMSE per wheel, peak error, effort, chattering, b̂ error."""
    from rich.table import Table

    t = Table(title=f"{suite}: per agent (mean over seeds)", title_justify="left",
              caption="RMSE, peak |e| in rad/s; ∫τᵀτ dt in N²·m²·s; TV(τ) in N·m; b̂ RMSE in rad/s²; "
                      "follower 'vs ref' is its error against the chain's original reference")
    for col in ("policy", "scenario", "agent", "RMSE R", "RMSE L", "peak |e|", "∫τᵀτ dt", "TV(τ)", "b̂ RMSE",
                "vs ref", "failed"):
        t.add_column(col, justify="left" if col in ("policy", "scenario", "agent") else "right")
    groups: dict[tuple[str, str, str], list[dict[str, Any]]] = {}
    for r in records:
        if r["suite"] == suite:
            groups.setdefault((r["policy"], r["scenario"], r["agent"]), []).append(r)
    for (policy, scenario, agent), rs in groups.items():
        ok = [r for r in rs if not r["failed"]]

        def mean(f: Any, ok: list[dict[str, Any]] = ok) -> float:
            vals = [f(r["metrics"]) for r in ok]
            vals = [v for v in vals if v is not None]
            return float(np.mean(vals)) if vals else float("nan")

        t.add_row(policy, scenario, agent, f"{mean(lambda m: m['rmse'][0]):.4f}", f"{mean(lambda m: m['rmse'][1]):.4f}",
                  f"{mean(lambda m: max(m['peak_error'])):.4f}", f"{mean(lambda m: m['control_energy']):.3g}",
                  f"{mean(lambda m: sum(m['torque_variation'])):.4f}",
                  f"{mean(lambda m: np.mean(m['estimate_rmse']) if 'estimate_rmse' in m else None):.3f}",
                  f"{mean(lambda m: np.mean(m['rmse_vs_reference'])):.4f}" if agent != "leader" else "",
                  f"{len(rs) - len(ok)}/{len(rs)}")
    return t
