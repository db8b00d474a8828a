"""Copy the committed result tables into the README's table markers.

The leaderboards (docs/results/<suite>/leaderboard.md, the formation suites' too, and the formation task
on the paper's scenario), their paired comparisons (paired_<suite>.md), the per-axis robustness scores, the
formation law's ablation and gain search, the learned policies' ablations
(docs/results/{interface,learners}_ablation.md), the hyperparameter search
(docs/results/tuning/ppo_trials.md), the table of shipped models (made here from their meta.json) and the
headline table (``headline``: the best policy of each kind on each suite, from the suites' leaderboard.csv; a
learned row counts only when its model is shipped and trained, [`policies.catalog.is_trained`][]: a model kept
at its untrained start is its base, not a learned row).

Usage: ``python scripts/update_readme.py`` after regenerating the results with the commands the
README shows beside each table; ``--check`` changes nothing and exits 1 if the README's tables
differ from the committed files (the tests run it).
"""

from __future__ import annotations

import argparse
import csv
import re
import sys
from pathlib import Path
from typing import Any

from common.io import atomic_write_text
from common.kinds import is_learned
from policies.catalog import is_trained

ROOT = Path(__file__).resolve().parents[1]
SUITES = ("paper", "robustness", "heldout", "formation", "formation-heldout")
FILES = {**{s: f"docs/results/{s}/leaderboard.md" for s in SUITES},
         **{f"paired_{s}": f"docs/results/{s}/paired_{s}.md" for s in SUITES if s != "paper"},  # one episode
         "robustness_scores": "docs/results/robustness/robustness_scores.md",
         "formation_paper": "docs/results/formation-paper/leaderboard.md",
         "formation_ablation": "docs/results/formation_ablation.md",
         "formation_gains": "docs/results/formation_gains.md",
         "interface_ablation": "docs/results/interface_ablation.md",
         "learners_ablation": "docs/results/learners_ablation.md", "tuning": "docs/results/tuning/ppo_trials.md"}


def shipped_table() -> str:
    """The shipped learned policies: configuration, seeds, budget and kept checkpoints, from their meta.json."""
    from policies.catalog import group_budget, shipped, trained_groups

    metas = shipped()
    lines = ["| policy | algorithm | task | interface | residual base, β | seeds | training budget | checkpoint kept "
             "(validation score per seed) |", "|---|---|---|---|---|---|---|---|"]
    for name, members in trained_groups(metas).items():  # what the catalog offers: no model kept at step 0
        ms = [metas[m] for m in members]
        it = ms[0].get("interface") or {}
        iface = ", ".join(str(it.get(k)) for k in ("observation", "action", "reward")) if it else "raw, torque"
        base = f"{ms[0]['residual']}, {ms[0]['residual_scale']:g}" if ms[0].get("residual") else "–"
        kept = "; ".join(f"{v['timesteps']:,} ({v['score']:.4f})" if v else "final" for v in
                         (m.get("kept") for m in ms))
        task = ms[0].get("task", "wheel_speed")
        lines.append(f"| `{name}` | {ms[0]['algo'].upper()} | {task} | {iface} | {base} | {len(ms)} | "
                     f"{group_budget(ms)} | {kept} |")
    return "\n".join(lines)


HEADLINE_KINDS = ("oracle", "classical", "neuro-robust", "learned")


def _family(kind: str) -> str | None:
    """The headline column of a leaderboard's ``kind`` (None for ablations, which are not contenders)."""
    if "ablation" in kind:
        return None
    for prefix, family in (("oracle", "oracle"), ("classical", "classical"), ("neuro-robust", "neuro-robust")):
        if kind.startswith(prefix):
            return family
    return "learned" if is_learned(kind) else None


def _number(x: float) -> str:
    return f"{x:.4f}" if abs(x) >= 1e-3 else f"{x:.2e}"


def _percent(fraction: float) -> str:
    """A success rate in percent to 0.1 (99.5, not a rounded-up 100), whole numbers without decimals."""
    text = f"{100 * fraction:.1f}"
    return text[:-2] if text.endswith(".0") else text


def _checked_rows(path: Path, reader: Any) -> list[dict[str, str]]:
    """The rows of a leaderboard.csv, each with a rank, kind, policy and finite IQM; ``ValueError`` naming the row."""
    import math

    rows = []
    for line, row in enumerate(reader, start=2):
        missing = [k for k in ("rank", "kind", "policy", "iqm") if not row.get(k)]
        try:
            if missing:
                raise ValueError(f"no {', '.join(missing)}")
            int(row["rank"])
            values = [float(row["iqm"])] + ([float(row["success_rate"])] if row.get("success_rate") else [])
            if not all(math.isfinite(v) for v in values):
                raise ValueError("a value that is not finite")
        except (ValueError, TypeError) as err:
            raise ValueError(f"{path}: line {line} is not a leaderboard row ({err}); regenerate it with "
                             f"evaluate.py") from None
        rows.append(row)
    return rows


def headline_table(root: Path = ROOT) -> str:
    """The best-ranked policy of each kind on each suite: name, success rate and score IQM (leaderboard.csv)."""
    lines = ["| suite (score, lower is better) | oracle* (bound) | best classical | best neuro-robust | best learned |",
             "|---|---|---|---|---|"]
    for suite in SUITES:
        path = root / "docs" / "results" / suite / "leaderboard.csv"
        if not path.is_file():
            continue
        with path.open(newline="") as f:
            # the suite's own table (a folder that also ran other episodes has "SUITE (episode set 2)" rows)
            rows = sorted((r for r in _checked_rows(path, csv.DictReader(f)) if r.get("suite", suite) == suite),
                          key=lambda r: int(r["rank"]))
        best: dict[str, dict[str, str]] = {}
        for row in rows:
            family = _family(row["kind"])
            if family == "learned" and not is_trained(row["policy"]):
                continue  # not offered, or kept at step 0: its rows are its base's (an older table may list it)
            if family and family not in best:
                best[family] = row
        unit = "slot error [m]" if rows and rows[0].get("task") == "formation" else "tracking RMSE [rad/s]"
        cells = []
        for family in HEADLINE_KINDS:
            row = best.get(family)
            if row is None:
                cells.append("–")
                continue
            success = f"{_percent(float(row['success_rate']))} %" if row.get("success_rate") else "–"
            name = row["policy"] + ("*" if family == "oracle" else "")
            cells.append(f"`{name}` {success} · {_number(float(row['iqm']))}")
        lines.append(f"| [{suite}](docs/results/{suite}/leaderboard.md) ({unit}) | " + " | ".join(cells) + " |")
    lines += ["", "Each cell: the policy ranked first among its kind on that suite, its success rate (no divergence, "
              "tracking within the suite's tolerance) and its score IQM; ablations left out.  * the oracle reads "
              "ground truth: a bound, not a competitor."]
    return "\n".join(lines)


def updated(text: str, root: Path = ROOT) -> str:
    """``text`` with every ``<!-- table:NAME -->…<!-- /table:NAME -->`` block replaced by its file's table."""
    blocks = {name: (root / rel).read_text().strip() for name, rel in FILES.items() if (root / rel).is_file()}
    blocks["shipped"] = shipped_table()
    blocks["headline"] = headline_table(root)
    for name, body in blocks.items():
        start, end = f"<!-- table:{name} -->", f"<!-- /table:{name} -->"
        if text.count(start) != text.count(end) or text.count(start) > 1 or (
                start in text and text.index(end) < text.index(start)):
            raise ValueError(f"README.md: the {name} table needs one {start} followed by one {end} (found "
                             f"{text.count(start)} and {text.count(end)}); fix the markers by hand")
        pattern = re.compile(rf"<!-- table:{name} -->.*?<!-- /table:{name} -->", re.S)
        block = f"<!-- table:{name} -->\n{body}\n<!-- /table:{name} -->"
        text = pattern.sub(block.replace("\\", "\\\\"), text)  # the block literally (escape backslashes)
    return text


def main(argv: list[str] | None = None) -> int:
    """Rewrite the README (or, with ``--check``, report whether it is up to date)."""
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--check", action="store_true", help="exit 1 if the README's tables are out of date")
    args = parser.parse_args(argv)
    readme = ROOT / "README.md"
    text = readme.read_text()
    try:
        new = updated(text)
    except ValueError as err:
        raise SystemExit(f"update_readme.py: {err}") from None
    if args.check:
        if new != text:
            print("README.md tables differ from docs/results/*/leaderboard.md: run python scripts/update_readme.py")
            return 1
        return 0
    atomic_write_text(readme, new)
    return 0


if __name__ == "__main__":
    sys.exit(main())
