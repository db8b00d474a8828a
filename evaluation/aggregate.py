"""Aggregation over episodes and training seeds: success rate, IQM, mean and CVaR with 95 % bootstrap CIs.

Every statistic is over all of a policy's episodes: a diverged episode counts at its cap
([`evaluation.success`][]), so no policy's numbers describe only the episodes it survived.
Policies rank by the IQM of the primary score (lower is better, [`rank`][]); the success rate is a
column beside it and breaks exact ties only, so one episode's success can never reorder two rows whose
scores the CIs separate.  The IQM (mean of the middle 50 %, ``scipy.stats.trim_mean(x, 0.25)``) is
robust to the few outlying scenarios a suite always has (Agarwal et al. 2021); CVaR is the mean of the
worst 10 % of the episodes (safe-control-gym's worst-case RMSE).

**Training seeds.**  A learned policy trained with several seeds runs every seed on every episode.
Its score on an episode is the mean over its seeds, and every statistic (IQM, mean, CVaR, the success
rate) is taken over those per-episode means.  Of the two poolings rliable's authors allow (the mean over
runs per task, or a statistic per run and then their mean) this one is chosen because it keeps the
episode as the unit: a three-seed policy and a controller trim the same number of episodes, the paired
comparisons ([`evaluation.paired`][]) compare the same per-episode numbers, and ``k`` identical copies
of one model score exactly that model's IQM (the mean is taken as ``x₀ + mean(x − x₀)``, exact for equal
values; pooling the ``k × n`` values instead trims a different share of a tripled sample, which moved the
IQM of an untrained residual below its base's).  The per-seed IQMs are reported beside it.

**Confidence intervals.**  95 % percentile intervals of a bootstrap that resamples episodes and training
seeds *crossed* ([`crossed_bootstrap`][], [`RESAMPLES`][] resamples, fixed seed): each resample draws
the episodes with replacement and, independently, the training seeds with replacement, one draw of seeds
shared by every episode (the seeds share the scenarios, so a seed's episodes are not independent draws:
resampling them within a seed, as the earlier two-level bootstrap did, made three copies of one model look
more precise than the model alone).  With one seed this is the ordinary percentile bootstrap over episodes,
as rliable's ``get_interval_estimates(..., task_bootstrap=True)`` computes it over tasks; the episode
draws do not depend on the number of seeds, so ``k`` identical copies get exactly the one model's interval.
Performance profiles ([`profile`][]) are rliable's score distributions over runs × episodes, their
bands from the same bootstrap.  ``tests/test_stats.py`` checks the IQM, its CI, the probability of
improvement and the profiles against ``rliable`` 1.2.0.
"""

from __future__ import annotations

import warnings
from collections.abc import Hashable, Sequence
from typing import Any

import numpy as np
from scipy import stats

from evaluation.success import CVAR_FRACTION

CONFIDENCE = 0.95
RESAMPLES = 2000

#: Resamples computed at once: bounds the memory of the (resamples × episodes) arrays.
CHUNK = 250


def iqm(x: Sequence[float] | np.ndarray) -> float:
    """Interquartile mean of ``x``."""
    return float(stats.trim_mean(np.asarray(x, dtype=float), 0.25))


def bootstrap_ci(x: Sequence[float] | np.ndarray, statistic: str = "iqm", seed: int = 0) -> tuple[float, float]:
    """95 % BCa bootstrap CI of the ``"mean"`` or ``"iqm"`` of ``x``; (x, x) for one value, NaN for none.

    A one-sample utility; the leaderboard's intervals are [`crossed_bootstrap`][]'s (module docstring).
    """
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


def cvar(x: Sequence[float] | np.ndarray, fraction: float = CVAR_FRACTION) -> float:
    """Mean of the worst (largest) ``fraction`` of ``x``: at least one value (conditional value at risk)."""
    a = np.sort(np.asarray(x, dtype=float))
    if a.size == 0:
        return float("nan")
    k = max(1, int(np.ceil(fraction * a.size)))
    return float(a[-k:].mean())


def row_statistic(name: str, values: np.ndarray) -> np.ndarray:
    """The statistic ``name`` (``iqm``, ``mean``, ``cvar``) of each row of ``values`` (R, E), NaN left out.

    As [`iqm`][] (``trim_mean(x, 0.25)``: ``int(n / 4)`` values off each end) and [`cvar`][] over each row's
    finite values; NaN for a row with none.
    """
    a = np.sort(values, axis=1)  # NaN sort last
    n = np.isfinite(a).sum(axis=1)[:, None]
    k = np.arange(a.shape[1])[None, :]
    if name == "iqm":
        cut = np.floor(0.25 * n)
        keep = (k >= cut) & (k < n - cut)
    elif name == "mean":
        keep = k < n
    elif name == "cvar":
        keep = (k >= n - np.maximum(1, np.ceil(CVAR_FRACTION * n))) & (k < n)
    else:
        raise ValueError(f"unknown statistic {name!r}: expected iqm, mean or cvar")
    count = keep.sum(axis=1)
    with np.errstate(invalid="ignore"):
        return np.where(keep, a, 0.0).sum(axis=1) / np.where(count > 0, count, np.nan)


def point(name: str, values: Sequence[float] | np.ndarray) -> float:
    """The statistic ``name`` of ``values``: [`iqm`][], the mean or [`cvar`][]; NaN for no value."""
    v = np.asarray(values, dtype=float)
    if v.size == 0:
        return float("nan")
    return iqm(v) if name == "iqm" else cvar(v) if name == "cvar" else float(np.mean(v))


def seed_means(matrix: np.ndarray, counts: np.ndarray | None = None) -> np.ndarray:
    """Each episode's mean over its training seeds: ``matrix`` (E, k), NaN where a seed did not run the episode.

    ``counts`` (R, k) weights the seeds (how often a bootstrap resample drew each); the answer is then (R, E),
    else (E,).  Computed as ``x₀ + Σ c (x − x₀) / Σ c`` with ``x₀`` the episode's first value, so equal values
    average to themselves exactly.  NaN where no weighted seed ran the episode.
    """
    m = np.asarray(matrix, dtype=float)
    valid = np.isfinite(m)
    first = m[np.arange(m.shape[0]), np.argmax(valid, axis=1)] if m.shape[1] else np.full(m.shape[0], np.nan)
    delta = np.where(valid, m - first[:, None], 0.0)
    c = np.ones((1, m.shape[1])) if counts is None else np.asarray(counts, dtype=float)
    with np.errstate(invalid="ignore", divide="ignore"):
        out = first[None, :] + (c @ delta.T) / (c @ valid.T)
    return out[0] if counts is None else out


def crossed_bootstrap(matrix: np.ndarray, statistics: Sequence[str] = ("iqm",), seed: int = 0,
                      resamples: int = RESAMPLES) -> dict[str, tuple[float, float]]:
    """95 % percentile CIs of ``statistics`` of the per-episode seed means, episodes and seeds resampled crossed.

    ``matrix`` is (E episodes, k training seeds), NaN where a seed did not run an episode.  Each resample
    draws E episodes and, independently, k seeds with replacement (module docstring); the episode draws come
    from their own stream, the same whatever k is.  NaN intervals for no episode.
    """
    m = np.asarray(matrix, dtype=float)
    if m.size == 0:
        return {name: (float("nan"), float("nan")) for name in statistics}
    n, k = m.shape
    draw_episodes = np.random.default_rng(seed)
    draw_seeds = np.random.default_rng([seed, 1])
    out: dict[str, list[np.ndarray]] = {name: [] for name in statistics}
    fixed = seed_means(m)[None, :]
    for start in range(0, resamples, CHUNK):
        r = min(CHUNK, resamples - start)
        idx = draw_episodes.integers(0, n, (r, n))
        if k > 1:
            picked = draw_seeds.integers(0, k, (r, k))
            counts = (picked[:, :, None] == np.arange(k)[None, None, :]).sum(axis=1)
            values = np.take_along_axis(seed_means(m, counts), idx, axis=1)
        else:
            values = fixed[0][idx]
        for name in statistics:
            out[name].append(row_statistic(name, values))
    q = [50 * (1 - CONFIDENCE), 50 * (1 + CONFIDENCE)]
    result = {}
    for name, parts in out.items():
        draws = np.concatenate(parts)
        draws = draws[np.isfinite(draws)]
        lo, hi = np.percentile(draws, q) if draws.size else (np.nan, np.nan)
        result[name] = (float(lo), float(hi))
    return result


def episode_matrix(values: Sequence[float] | np.ndarray, episodes: Sequence[Hashable] | None = None,
                   groups: Sequence[str] | None = None) -> tuple[np.ndarray, list[str]]:
    """Values arranged (episodes, training seeds), NaN where a seed did not run an episode; and the seed names.

    ``episodes`` names each value's episode (for a leaderboard: its scenario hash and noise seed), ``groups``
    its model (training seed).  Without ``groups`` every value is its own episode of one model; without
    ``episodes`` a model's i-th value is episode i.  Episodes come in order of first appearance, seeds sorted.
    """
    v = np.asarray(values, dtype=float)
    names = sorted(set(groups)) if groups is not None else []
    if len(names) <= 1:
        return v[:, None].copy(), names
    if len(groups) != v.size or (episodes is not None and len(episodes) != v.size):  # type: ignore[arg-type]
        raise ValueError(f"{v.size} values, {len(groups)} groups and "  # type: ignore[arg-type]
                         f"{'no' if episodes is None else len(episodes)} episode names: expected as many of each")
    if episodes is None:
        seen: dict[str, int] = {}
        keys: list[Hashable] = []
        for g in groups:  # type: ignore[union-attr]
            keys.append(seen.get(g, 0))
            seen[g] = seen.get(g, 0) + 1
        episodes = keys
    rows = {e: i for i, e in enumerate(dict.fromkeys(episodes))}
    cols = {g: j for j, g in enumerate(names)}
    out = np.full((len(rows), len(names)), np.nan)
    for value, e, g in zip(v, episodes, groups, strict=True):  # type: ignore[arg-type]
        out[rows[e], cols[g]] = value
    return out, names


def summarize(scores: Sequence[float], diverged: Sequence[bool], groups: Sequence[str] | None = None,
              success: Sequence[bool] | None = None, episodes: Sequence[Hashable] | None = None) -> dict[str, Any]:
    """Summary of one policy on one set of episodes.

    ``scores`` are the episodes' capped scores (a diverged episode at its cap:
    [`evaluation.success.capped_score`][]), ``diverged`` their divergence flags, ``success`` whether
    each succeeded ([`evaluation.success.succeeded`][]; every non-diverged episode if omitted).
    ``groups`` names each value's model (training seed) and ``episodes`` its episode ([`episode_matrix`][]):
    with two or more models the statistics are over the per-episode means over the models (module docstring)
    and ``group_iqm`` lists each model's IQM.  ``episodes`` counts every (episode, model) run,
    ``divergences`` every run that diverged.
    """
    s = np.asarray(scores, dtype=float)
    f = np.asarray(diverged, dtype=bool)
    ok = np.asarray(success, dtype=bool) if success is not None else ~f
    matrix, names = episode_matrix(s, episodes, groups)
    successes, _ = episode_matrix(ok.astype(float), episodes, groups)
    out: dict[str, Any] = {"episodes": int(s.size), "divergences": int(f.sum()),
                           "divergence_rate": float(f.mean()) if f.size else float("nan")}
    if len(names) > 1:
        out["group_iqm"] = [iqm(c[np.isfinite(c)]) if np.isfinite(c).any() else float("nan") for c in matrix.T]
        out["group_success_rate"] = [float(np.nanmean(c)) for c in successes.T]
    pooled = seed_means(matrix)
    pooled = pooled[np.isfinite(pooled)]
    cis = crossed_bootstrap(matrix, ("iqm", "mean", "cvar"))
    for name in ("iqm", "mean", "cvar"):
        out[name] = point(name, pooled)
        out[f"{name}_ci"] = cis[name]
    out["success_rate"] = point("mean", seed_means(successes))
    out["success_ci"] = crossed_bootstrap(successes, ("mean",))["mean"]
    return out


def profile(matrix: np.ndarray, taus: Sequence[float] | np.ndarray, seed: int = 0,
            resamples: int = RESAMPLES) -> tuple[np.ndarray, np.ndarray]:
    """Performance profile: the fraction of runs (episode × training seed) scoring at most τ, and its 95 % band.

    ``matrix`` is (E episodes, k seeds), NaN where a seed did not run; ``taus`` (T,).  rliable's score
    distribution (``create_performance_profile``, lower is better here), the band from episodes and seeds
    resampled crossed as in [`crossed_bootstrap`][].  Returns the curve (T,) and the band (2, T).
    """
    m = np.asarray(matrix, dtype=float)
    t = np.asarray(taus, dtype=float)
    valid = np.isfinite(m)
    below = (m[:, :, None] <= t[None, None, :]) & valid[:, :, None]  # (E, k, T)
    curve = below.sum(axis=(0, 1)) / valid.sum()
    n, k = m.shape
    draw_episodes = np.random.default_rng(seed)
    draw_seeds = np.random.default_rng([seed, 1])
    hits = below.sum(axis=1) if k == 1 else None
    draws = []
    for start in range(0, resamples, CHUNK):
        r = min(CHUNK, resamples - start)
        idx = draw_episodes.integers(0, n, (r, n))
        if k > 1:
            picked = draw_seeds.integers(0, k, (r, k))
            counts = (picked[:, :, None] == np.arange(k)[None, None, :]).sum(axis=1).astype(float)  # (r, k)
            hit = np.einsum("rk,ekt->ret", counts, below.astype(float))  # weighted runs at most τ, per episode
            ran = counts @ valid.T.astype(float)  # (r, E)
            hit = np.take_along_axis(hit, idx[:, :, None], axis=1).sum(axis=1)
            ran = np.take_along_axis(ran, idx, axis=1).sum(axis=1)
            draws.append(hit / ran[:, None])
        else:
            draws.append(hits[idx].sum(axis=1) / n)  # type: ignore[index]
    band = np.percentile(np.concatenate(draws), [50 * (1 - CONFIDENCE), 50 * (1 + CONFIDENCE)], axis=0)
    return curve, band


def rank(summaries: dict[str, dict[str, Any]]) -> list[str]:
    """Policy names best first: lower score IQM (NaN last), then higher success rate, then name (module docstring)."""
    def key(name: str) -> tuple[float, float, str]:
        s = summaries[name]
        rate = s["success_rate"] if np.isfinite(s["success_rate"]) else -1.0
        return (s["iqm"] if np.isfinite(s["iqm"]) else np.inf, -rate, name)

    return sorted(summaries, key=key)
