"""Aggregation over scenarios and seeds: success rate, IQM, mean and CVaR with 95 % bootstrap CIs.

Every statistic is over all of a policy's episodes: a diverged episode counts at its cap
(:mod:`evaluation.success`), so no policy's numbers describe only the episodes it survived.
Policies rank by success rate first (an episode succeeds when it does not diverge and tracks
within the suite's tolerance), then by IQM of the primary score (lower is better), so a policy
cannot climb by staying bounded without tracking, nor by failing on the hard scenarios.  The IQM
(mean of the middle 50 %, ``scipy.stats.trim_mean(x, 0.25)``) is robust to the few outlying
scenarios a suite always has (Agarwal et al. 2021); its CI comes from ``scipy.stats.bootstrap``
(BCa, 2 000 resamples, fixed seed) over episodes.  CVaR (mean of the worst 10 % of episodes,
safe-control-gym's worst-case RMSE) and the success rate get percentile bootstrap CIs.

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
    fn = _statistic(statistic)
    stats_ = np.empty(resamples)
    for i in range(resamples):
        picked = rng.integers(0, len(groups), len(groups))
        stats_[i] = fn(np.concatenate([g[rng.integers(0, g.size, g.size)] for g in (groups[j] for j in picked)]))
    lo, hi = np.percentile(stats_, [50 * (1 - CONFIDENCE), 50 * (1 + CONFIDENCE)])
    return float(lo), float(hi)


def cvar(x: Sequence[float] | np.ndarray, fraction: float = 0.10) -> float:
    """Mean of the worst (largest) ``fraction`` of ``x``: at least one value (conditional value at risk)."""
    a = np.sort(np.asarray(x, dtype=float))
    if a.size == 0:
        return float("nan")
    k = max(1, int(np.ceil(fraction * a.size)))
    return float(a[-k:].mean())


def _statistic(name: str) -> Any:
    """The scalar statistic ``name`` of a 1-D sample (iqm, mean, cvar)."""
    return {"iqm": iqm, "mean": lambda a: float(np.mean(a)), "cvar": cvar}[name]


def _ci(values: np.ndarray, statistic: str, groups: list[np.ndarray] | None) -> tuple[float, float]:
    if groups is not None:
        return hierarchical_ci(groups, statistic)
    if statistic == "cvar":
        return percentile_ci(values, cvar)
    return bootstrap_ci(values, statistic)


def percentile_ci(x: Sequence[float] | np.ndarray, fn: Any, seed: int = 0,
                  resamples: int = RESAMPLES) -> tuple[float, float]:
    """95 % percentile bootstrap CI of ``fn`` over the values of ``x`` (for statistics BCa handles badly: tails)."""
    x = np.asarray(x, dtype=float)
    if x.size == 0:
        return float("nan"), float("nan")
    rng = np.random.default_rng(seed)
    draws = np.array([fn(x[rng.integers(0, x.size, x.size)]) for _ in range(resamples)])
    lo, hi = np.percentile(draws, [50 * (1 - CONFIDENCE), 50 * (1 + CONFIDENCE)])
    return float(lo), float(hi)


def summarize(scores: Sequence[float], diverged: Sequence[bool], groups: Sequence[str] | None = None,
              success: Sequence[bool] | None = None) -> dict[str, Any]:
    """Summary of one policy on one set of episodes.

    ``scores`` are the episodes' capped scores (a diverged episode at its cap:
    :func:`evaluation.success.capped_score`), ``diverged`` their divergence flags, ``success`` whether
    each succeeded (:func:`evaluation.success.succeeded`; every non-diverged episode if omitted).
    Every statistic is over all episodes.  ``groups`` names each episode's model (training seed); with
    two or more, the CIs are the two-level bootstrap's and ``group_iqm`` lists each model's IQM.
    """
    s = np.asarray(scores, dtype=float)
    f = np.asarray(diverged, dtype=bool)
    ok = np.asarray(success, dtype=bool) if success is not None else ~f
    out: dict[str, Any] = {"episodes": int(s.size), "divergences": int(f.sum()),
                           "divergence_rate": float(f.mean()) if f.size else float("nan"),
                           "success_rate": float(ok.mean()) if ok.size else float("nan")}
    names = sorted(set(groups)) if groups is not None else []
    per = per_ok = None
    if len(names) > 1:
        g = np.asarray(groups)
        per = [s[g == n] for n in names]
        per_ok = [ok[g == n].astype(float) for n in names]
        out["group_iqm"] = [iqm(x) if x.size else float("nan") for x in per]
        out["group_success_rate"] = [float(x.mean()) for x in per_ok]
    for name in ("iqm", "mean", "cvar"):
        out[name] = _statistic(name)(s) if s.size else float("nan")
        out[f"{name}_ci"] = _ci(s, name, per)
    out["success_ci"] = hierarchical_ci(per_ok, "mean") if per_ok is not None else \
        percentile_ci(ok.astype(float), lambda a: float(np.mean(a)))
    return out


def rank(summaries: dict[str, dict[str, Any]]) -> list[str]:
    """Policy names best first: higher success rate, then lower IQM (NaN last), then name."""
    def key(name: str) -> tuple[float, float, str]:
        s = summaries[name]
        rate = s["success_rate"] if np.isfinite(s["success_rate"]) else -1.0
        return (-rate, s["iqm"] if np.isfinite(s["iqm"]) else np.inf, name)

    return sorted(summaries, key=key)
