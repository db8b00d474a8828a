"""Paired comparisons of two policies on the same episodes: probability of improvement and the score difference.

Every policy of a suite runs the same (scenario, seed) episodes, so two policies are compared
episode by episode, not through their separate confidence intervals (which overlap where a paired
test still separates them):

* **P(X better than Y)** (rliable's probability of improvement, Agarwal et al. 2021): over the shared
  episodes, the fraction where X's score is lower than Y's, ties (scores within :data:`TIE_RELATIVE` of
  each other) counting one half.  For a policy
  trained with several seeds every model is compared with every model of the other on each episode.
* **ΔIQM = IQM(X) − IQM(Y)** over the shared episodes (negative: X better), an episode's score being the
  mean over the policy's training seeds (so both sides trim the same number of values; pooling three seeds
  against one would trim them differently and show a difference where every episode ties).

Both come with 95 % percentile CIs of a paired bootstrap: resample the shared episodes with
replacement (:data:`RESAMPLES` times, fixed seed) and recompute both on each resample.  A diverged
episode counts at its cap (:func:`evaluation.success.capped_score`).  Reading: X is better than Y on
this suite when the CI of P(X better than Y) lies above 0.5 (and that of ΔIQM below 0); with fewer than
:data:`MIN_EPISODES` shared episodes no verdict is given (and a suite's matrix is not written).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from evaluation.aggregate import CONFIDENCE, RESAMPLES
from evaluation.leaderboard import episodes_of, reads_truth
from evaluation.success import capped_score

#: How many of a suite's best policies (not counting the oracle) the comparison matrix holds.
TOP = 5

#: Scores closer than this fraction of the larger are a tie: float32 round-off of a learned policy and the
#: integration's last digits (1e-8 relative) are not a controller being better; 0.1 % is far below any
#: difference a design change makes and below the tables' printed precision.
TIE_RELATIVE = 1e-3

#: Fewest shared episodes for a verdict: a bootstrap over fewer (one paper scenario) has no spread to show.
MIN_EPISODES = 10


def _scores(episodes: dict[tuple[str, int, str], dict[str, Any]]) -> dict[tuple[str, int], list[float]]:
    out: dict[tuple[str, int], list[float]] = {}
    for (h, seed, _member), rec in sorted(episodes.items()):
        out.setdefault((h, seed), []).append(capped_score(rec))
    return out


def _iqm_rows(values: np.ndarray, counts: np.ndarray) -> np.ndarray:
    """IQM of each row's first ``counts`` sorted values (NaN sort last; vectorized over resamples)."""
    a = np.sort(values, axis=1)  # NaN last
    n = counts[:, None]
    k = np.arange(a.shape[1])[None, :]
    cut = np.floor(0.25 * n)  # as scipy's trim_mean(x, 0.25): int(0.25 n) values off each end
    keep = (k >= cut) & (k < n - cut)
    return np.where(keep, a, 0.0).sum(axis=1) / keep.sum(axis=1)


def compare(records: list[dict[str, Any]], suite: str, x: str, y: str, seed: int = 0,
            resamples: int = RESAMPLES) -> dict[str, Any]:
    """P(x better than y) and ΔIQM on ``suite``'s shared episodes, with paired bootstrap CIs (module docstring).

    Returns ``{"x", "y", "episodes", "p_better", "p_better_ci", "delta_iqm", "delta_iqm_ci"}``; a pair that
    shares no episode raises ``ValueError``.
    """
    eps = episodes_of(records, suite)
    for name in (x, y):
        if name not in eps:
            raise ValueError(f"no episodes of {name!r} on {suite!r} to compare")
    sx, sy = _scores(eps[x]), _scores(eps[y])
    shared = sorted(set(sx) & set(sy))
    if not shared:
        raise ValueError(f"{x!r} and {y!r} share no episode of {suite!r}: they cannot be compared paired")
    mx = max(len(sx[e]) for e in shared)
    my = max(len(sy[e]) for e in shared)
    X = np.full((len(shared), mx), np.nan)
    Y = np.full((len(shared), my), np.nan)
    for i, e in enumerate(shared):
        X[i, :len(sx[e])], Y[i, :len(sy[e])] = sx[e], sy[e]
    # per episode: the fraction of model pairs where x is lower (ties one half)
    with np.errstate(invalid="ignore"):
        diff = X[:, :, None] - Y[:, None, :]
        tie = np.abs(diff) <= TIE_RELATIVE * np.maximum(np.abs(X[:, :, None]), np.abs(Y[:, None, :]))
    valid = np.isfinite(diff)
    wins = np.where(valid, (diff < 0) & ~tie, 0.0) + np.where(valid & tie, 0.5, 0.0)
    wins = wins.sum(axis=(1, 2)) / valid.sum(axis=(1, 2))
    # an episode's score for ΔIQM: the mean over the policy's training seeds, so both IQMs trim the same count
    xm, ym = np.nanmean(X, axis=1), np.nanmean(Y, axis=1)

    def stats(idx: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """P and ΔIQM for each row of episode indices ``idx`` (resamples × episodes)."""
        n = np.full(idx.shape[0], idx.shape[1])
        return wins[idx].mean(axis=1), _iqm_rows(xm[idx], n) - _iqm_rows(ym[idx], n)

    everything = np.arange(len(shared))[None, :]
    p0, d0 = stats(everything)
    rng = np.random.default_rng(seed)
    ps, ds = [], []
    for start in range(0, resamples, 250):  # chunks bound the memory of the (resamples × pooled values) arrays
        idx = rng.integers(0, len(shared), (min(250, resamples - start), len(shared)))
        p, d = stats(idx)
        ps.append(p)
        ds.append(d)
    q = [50 * (1 - CONFIDENCE), 50 * (1 + CONFIDENCE)]
    p_ci = np.percentile(np.concatenate(ps), q)
    d_ci = np.percentile(np.concatenate(ds), q)
    return {"x": x, "y": y, "episodes": len(shared), "p_better": float(p0[0]),
            "p_better_ci": (float(p_ci[0]), float(p_ci[1])), "delta_iqm": float(d0[0]),
            "delta_iqm_ci": (float(d_ci[0]), float(d_ci[1]))}


def top_policies(rows: list[dict[str, Any]], n: int = TOP) -> list[str]:
    """The first ``n`` policies of a leaderboard's rows that do not read ground truth."""
    return [r["policy"] for r in rows if not reads_truth(r["policy"])][:n]


def matrix(records: list[dict[str, Any]], suite: str, policies: list[str]) -> list[dict[str, Any]]:
    """Every ordered pair (x before y in ``policies``) compared."""
    return [compare(records, suite, x, y) for i, x in enumerate(policies) for y in policies[i + 1:]]


def verdict(c: dict[str, Any]) -> str:
    """'x better', 'y better' or 'not separated' from the CI of P(x better than y) (or too few episodes)."""
    if c["episodes"] < MIN_EPISODES:
        return f"too few episodes ({c['episodes']} < {MIN_EPISODES})"
    lo, hi = c["p_better_ci"]
    if lo > 0.5:
        return f"{c['x']} better"
    if hi < 0.5:
        return f"{c['y']} better"
    return "not separated"


def markdown(comparisons: list[dict[str, Any]], suite: str, units: str = "rad/s") -> str:
    """The comparisons of ``suite`` as a Markdown table with how to read it."""
    lines = [f"**{suite}** — paired comparisons of the best policies (module `evaluation.paired`): "
             f"P(X better than Y) is the fraction of shared episodes on which X scores lower (ties, within "
             f"{100 * TIE_RELATIVE:g} %, ½; every training seed against every other); ΔIQM = IQM(X) − IQM(Y) "
             f"[{units}]; 95 % paired-bootstrap CIs over the episodes.  X is better when the CI of P lies above "
             f"0.5.", "",
             "| X | Y | episodes | P(X better than Y) [95 % CI] | ΔIQM [95 % CI] | verdict |",
             "|---|---|---|---|---|---|"]
    for c in comparisons:
        p, (plo, phi) = c["p_better"], c["p_better_ci"]
        d, (dlo, dhi) = c["delta_iqm"], c["delta_iqm_ci"]
        lines.append(f"| {c['x']} | {c['y']} | {c['episodes']} | {p:.2f} [{plo:.2f}, {phi:.2f}] | "
                     f"{d:+.3g} [{dlo:+.3g}, {dhi:+.3g}] | {verdict(c)} |")
    return "\n".join(lines + [""])
