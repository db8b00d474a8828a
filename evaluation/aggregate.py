"""Aggregation over scenarios and seeds: mean and interquartile mean with 95 % bootstrap CIs.

Failed episodes have no score: they count in ``failure_rate`` and are left out of the means.
Policies rank by failure rate first, then by IQM of the primary score (lower is better), so a
policy cannot climb by failing on the hard scenarios.  The IQM (mean of the middle 50 %,
``scipy.stats.trim_mean(x, 0.25)``) is robust to the few outlying scenarios a suite always
has (Agarwal et al. 2021); its CI comes from ``scipy.stats.bootstrap`` (BCa, 2 000
resamples, fixed seed) over episodes.

A learned policy trained with several seeds is scored over seeds × episodes, and its CIs come
from a two-level bootstrap (:func:`hierarchical_ci`): resample the training seeds, then the
episodes within each drawn seed, so the interval carries the seed-to-seed spread and not only the
episode noise; the per-seed IQMs are reported beside it.
"""

from __future__ import annotations

import warnings
from collections.abc import Sequence
from typing import Any

import numpy as np
from scipy import stats

CONFIDENCE = 0.95
RESAMPLES = 2000


def iqm(x: Sequence[float] | np.ndarray) -> float:
    """Interquartile mean of ``x``."""
    return float(stats.trim_mean(np.asarray(x, dtype=float), 0.25))


def bootstrap_ci(x: Sequence[float] | np.ndarray, statistic: str = "iqm", seed: int = 0) -> tuple[float, float]:
    """95 % BCa bootstrap CI of the ``"mean"`` or ``"iqm"`` of ``x``; (x, x) for one value, NaN for none."""
    x = np.asarray(x, dtype=float)
    if x.size == 0:
        return float("nan"), float("nan")
    if x.size == 1 or np.all(x == x[0]):
        return float(x[0]), float(x[0])
    fn = (lambda a, axis: stats.trim_mean(a, 0.25, axis=axis)) if statistic == "iqm" else np.mean
    with warnings.catch_warnings():
        # Few or tied values make BCa's acceleration degenerate: scipy warns and returns NaN, which the
        # percentile fallback below handles; the warning would only alarm the user.
        warnings.simplefilter("ignore", stats.DegenerateDataWarning)
        warnings.simplefilter("ignore", RuntimeWarning)  # the NaN arithmetic of that degenerate case
        return _bootstrap(x, fn, seed)


def _bootstrap(x: np.ndarray, fn: Any, seed: int) -> tuple[float, float]:
    res = stats.bootstrap((x,), fn, confidence_level=CONFIDENCE, n_resamples=RESAMPLES, method="BCa",
                          random_state=np.random.default_rng(seed), vectorized=True, axis=-1)
    lo, hi = float(res.confidence_interval.low), float(res.confidence_interval.high)
    if not (np.isfinite(lo) and np.isfinite(hi)):  # degenerate BCa (e.g. ties): fall back to percentile
        res = stats.bootstrap((x,), fn, confidence_level=CONFIDENCE, n_resamples=RESAMPLES, method="percentile",
                              random_state=np.random.default_rng(seed), vectorized=True, axis=-1)
        lo, hi = float(res.confidence_interval.low), float(res.confidence_interval.high)
    return lo, hi


def hierarchical_ci(groups: Sequence[np.ndarray], statistic: str = "iqm", seed: int = 0,
                    resamples: int = RESAMPLES) -> tuple[float, float]:
    """95 % percentile CI of the statistic of pooled values under a two-level bootstrap.

    Each resample draws len(groups) groups (training seeds) with replacement, then, within each
    drawn group, as many of its values (episodes) with replacement, and pools them.
    """
    groups = [np.asarray(g, dtype=float) for g in groups if len(g)]
    if not groups:
        return float("nan"), float("nan")
    rng = np.random.default_rng(seed)
    fn = iqm if statistic == "iqm" else (lambda a: float(np.mean(a)))
    stats_ = np.empty(resamples)
    for i in range(resamples):
        picked = rng.integers(0, len(groups), len(groups))
        stats_[i] = fn(np.concatenate([g[rng.integers(0, g.size, g.size)] for g in (groups[j] for j in picked)]))
    lo, hi = np.percentile(stats_, [50 * (1 - CONFIDENCE), 50 * (1 + CONFIDENCE)])
    return float(lo), float(hi)


def summarize(scores: Sequence[float], failed: Sequence[bool], groups: Sequence[str] | None = None) -> dict[str, Any]:
    """Summary of one policy on one suite from per-episode primary scores and failure flags.

    ``groups`` names each episode's model (training seed); with two or more, the CIs are the
    two-level bootstrap's and ``group_iqm`` lists each model's IQM.
    """
    s = np.asarray(scores, dtype=float)
    f = np.asarray(failed, dtype=bool)
    keep = ~f & np.isfinite(s)
    ok = s[keep]
    out: dict[str, Any] = {"episodes": int(s.size), "failures": int(f.sum()),
                           "failure_rate": float(f.mean()) if f.size else float("nan")}
    out["mean"] = float(np.mean(ok)) if ok.size else float("nan")
    out["iqm"] = iqm(ok) if ok.size else float("nan")
    names = sorted(set(groups)) if groups is not None else []
    if len(names) > 1:
        g = np.asarray(groups)
        per = [s[keep & (g == n)] for n in names]
        out["mean_ci"] = hierarchical_ci(per, "mean")
        out["iqm_ci"] = hierarchical_ci(per, "iqm")
        out["group_iqm"] = [iqm(x) if x.size else float("nan") for x in per]
        out["group_failure_rate"] = [float(f[g == n].mean()) for n in names]
    else:
        out["mean_ci"] = bootstrap_ci(ok, "mean")
        out["iqm_ci"] = bootstrap_ci(ok, "iqm")
    return out


def rank(summaries: dict[str, dict[str, Any]]) -> list[str]:
    """Policy names best first: lower failure rate, then lower IQM (NaN last)."""
    def key(name: str) -> tuple[float, float]:
        s = summaries[name]
        return (s["failure_rate"], s["iqm"] if np.isfinite(s["iqm"]) else np.inf)

    return sorted(summaries, key=key)
