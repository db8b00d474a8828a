"""Paired comparisons of two policies on the same episodes: probability of improvement and the score difference.

Every policy of a suite runs the same (scenario, seed) episodes, so two policies are compared
episode by episode, not through their separate confidence intervals (which overlap where a paired
test still separates them):

* **P(X better than Y)** (rliable's probability of improvement, Agarwal et al. 2021): over the shared
  episodes, the fraction where X's score is lower than Y's, ties (scores within [`TIE_RELATIVE`][] of
  each other) counting one half.  For a policy trained with several seeds every model is compared with
  every model of the other on each episode (rliable's runs × runs on each task).
* **ΔIQM = IQM(X) − IQM(Y)** over the shared episodes (negative: X better), an episode's score being the
  mean over the policy's training seeds, as in the leaderboard ([`evaluation.aggregate`][]: both sides
  trim the same number of values, and k copies of a model compare as that model).

Both come with 95 % percentile CIs of a paired bootstrap: each resample draws the shared episodes with
replacement (the same draw for both policies) and, independently, each policy's training seeds with
replacement, one draw of seeds for every episode ([`evaluation.aggregate.crossed_bootstrap`][]'s
crossing; [`RESAMPLES`][] resamples, fixed seed).  A diverged episode counts at its cap
([`evaluation.success.capped_score`][]).  The shared episodes are those every model of both policies ran.

**Verdict** ([`verdict`][]): a practical-equivalence margin m = [`EQUIVALENCE`][] (2 %) of the better
(lower) IQM comes first.  *Equivalent* when the whole CI of ΔIQM lies inside (−m, m): whatever the episode
count, the difference is smaller than anything a design change is worth reporting.  *X better* when the CI
of P(X better than Y) lies above 0.5 and |ΔIQM| is at least m (*Y better* mirrored); anything else is *not
separated*.  With fewer than [`MIN_EPISODES`][] shared episodes no verdict is given (and a suite's matrix is
not written).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from evaluation.aggregate import CHUNK, CONFIDENCE, RESAMPLES, iqm, row_statistic, seed_means
from evaluation.leaderboard import code, episodes_of, reads_truth
from evaluation.success import capped_score

#: How many of a suite's best policies (not counting the oracle) the comparison matrix holds.
TOP = 5

#: Scores closer than this fraction of the larger are a tie: float32 round-off of a learned policy and the
#: integration's last digits (1e-8 relative) are not a controller being better; 0.1 % is far below any
#: difference a design change makes and below the tables' printed precision.
TIE_RELATIVE = 1e-3

#: The practical-equivalence margin, a fraction of the better (lower) IQM of the pair: a ΔIQM whose CI lies
#: within it is "equivalent", and no "better" is declared on a smaller ΔIQM.  2 % is below the spread of one
#: policy's IQM across its training seeds and well below what a controller's design changes move.
EQUIVALENCE = 0.02

#: Fewest shared episodes for a verdict: a bootstrap over fewer (one paper scenario) has no spread to show.
MIN_EPISODES = 10


def _matrix(episodes: dict[tuple[str, int, str], dict[str, Any]]) -> tuple[dict[tuple[str, int], int], np.ndarray]:
    """A policy's capped scores as (episodes, training seeds), NaN where a seed did not run; and the episodes' rows."""
    rows = {e: i for i, e in enumerate(sorted({(h, seed) for h, seed, _ in episodes}))}
    members = {m: j for j, m in enumerate(sorted({m for _, _, m in episodes}))}
    out = np.full((len(rows), len(members)), np.nan)
    for (h, seed, member), rec in episodes.items():
        out[rows[(h, seed)], members[member]] = capped_score(rec)
    return rows, out


def _seed_counts(rng: np.random.Generator, resamples: int, k: int) -> np.ndarray:
    """How often each of ``k`` training seeds is drawn in each resample (resamples, k): seeds resampled crossed."""
    picked = rng.integers(0, k, (resamples, k))
    return (picked[:, :, None] == np.arange(k)[None, None, :]).sum(axis=1).astype(float)


def compare(records: list[dict[str, Any]], suite: str, x: str, y: str, seed: int = 0,
            resamples: int = RESAMPLES) -> dict[str, Any]:
    """P(x better than y) and ΔIQM on ``suite``'s shared episodes, with paired bootstrap CIs (module docstring).

    Returns ``{"x", "y", "episodes", "p_better", "p_better_ci", "delta_iqm", "delta_iqm_ci", "iqm_x", "iqm_y",
    "margin"}`` (``margin``: [`EQUIVALENCE`][] of the better IQM); a pair that shares no episode raises
    ``ValueError``.
    """
    eps = episodes_of(records, suite)
    for name in (x, y):
        if name not in eps:
            raise ValueError(f"no episodes of {name!r} on {suite!r} to compare")
    (rx, mx), (ry, my) = _matrix(eps[x]), _matrix(eps[y])
    # shared: the episodes every model of both ran, so that a drawn seed has a score on every drawn episode
    shared = sorted(e for e in set(rx) & set(ry) if np.isfinite(mx[rx[e]]).all() and np.isfinite(my[ry[e]]).all())
    if not shared:
        raise ValueError(f"{x!r} and {y!r} share no episode of {suite!r}: they cannot be compared paired")
    X = mx[[rx[e] for e in shared]]
    Y = my[[ry[e] for e in shared]]
    # per episode and model pair: 1 where x is lower, ½ for a tie (rliable's probability of improvement)
    diff = X[:, :, None] - Y[:, None, :]
    tie = np.abs(diff) <= TIE_RELATIVE * np.maximum(np.abs(X[:, :, None]), np.abs(Y[:, None, :]))
    wins = np.where(tie, 0.5, (diff < 0).astype(float))  # (E, kx, ky)
    n, kx, ky = wins.shape
    iqm_x, iqm_y = iqm(seed_means(X)), iqm(seed_means(Y))
    draw_episodes = np.random.default_rng(seed)
    draw_x, draw_y = np.random.default_rng([seed, 1]), np.random.default_rng([seed, 2])
    ps, ds = [], []
    for start in range(0, resamples, CHUNK):
        r = min(CHUNK, resamples - start)
        idx = draw_episodes.integers(0, n, (r, n))
        cx = _seed_counts(draw_x, r, kx) if kx > 1 else np.ones((r, 1))
        cy = _seed_counts(draw_y, r, ky) if ky > 1 else np.ones((r, 1))
        p = np.einsum("ri,eij,rj->re", cx, wins, cy) / (kx * ky)
        ps.append(np.take_along_axis(p, idx, axis=1).mean(axis=1))
        vx = np.take_along_axis(seed_means(X, cx), idx, axis=1)
        vy = np.take_along_axis(seed_means(Y, cy), idx, axis=1)
        ds.append(row_statistic("iqm", vx) - row_statistic("iqm", vy))
    q = [50 * (1 - CONFIDENCE), 50 * (1 + CONFIDENCE)]
    p_ci = np.percentile(np.concatenate(ps), q)
    d_ci = np.percentile(np.concatenate(ds), q)
    return {"x": x, "y": y, "episodes": n, "p_better": float(wins.mean(axis=(1, 2)).mean()),
            "p_better_ci": (float(p_ci[0]), float(p_ci[1])), "delta_iqm": iqm_x - iqm_y,
            "delta_iqm_ci": (float(d_ci[0]), float(d_ci[1])), "iqm_x": iqm_x, "iqm_y": iqm_y,
            "margin": EQUIVALENCE * min(abs(iqm_x), abs(iqm_y))}


def top_policies(rows: list[dict[str, Any]], n: int = TOP) -> list[str]:
    """The first ``n`` policies of a leaderboard's rows that do not read ground truth."""
    return [r["policy"] for r in rows if not reads_truth(r["policy"])][:n]


def matrix(records: list[dict[str, Any]], suite: str, policies: list[str]) -> list[dict[str, Any]]:
    """Every ordered pair (x before y in ``policies``) compared."""
    return [compare(records, suite, x, y) for i, x in enumerate(policies) for y in policies[i + 1:]]


def verdict(c: dict[str, Any]) -> str:
    """'equivalent', 'x better', 'y better' or 'not separated' (module docstring), or too few episodes."""
    if c["episodes"] < MIN_EPISODES:
        return f"too few episodes ({c['episodes']} < {MIN_EPISODES})"
    margin = c["margin"]
    lo, hi = c["delta_iqm_ci"]
    if -margin < lo and hi < margin:
        return "equivalent"
    if abs(c["delta_iqm"]) >= margin:
        plo, phi = c["p_better_ci"]
        if plo > 0.5:
            return f"{c['x']} better"
        if phi < 0.5:
            return f"{c['y']} better"
    return "not separated"


def markdown(comparisons: list[dict[str, Any]], suite: str, units: str = "rad/s") -> str:
    """The comparisons of ``suite`` as a Markdown table with how to read it."""
    lines = [f"**{suite}** — paired comparisons of the best policies (module `evaluation.paired`): "
             f"P(X better than Y) is the fraction of shared episodes on which X scores lower (ties, within "
             f"{100 * TIE_RELATIVE:g} %, ½; every training seed against every other); ΔIQM = IQM(X) − IQM(Y) "
             f"[{units}]; 95 % paired-bootstrap CIs (episodes and training seeds resampled crossed).  Equivalent: "
             f"the CI of ΔIQM lies within ±{100 * EQUIVALENCE:g} % of the better IQM; X better: the CI of P lies above "
             f"0.5 and |ΔIQM| is at least that margin.", "",
             "| X | Y | episodes | P(X better than Y) [95 % CI] | ΔIQM [95 % CI] | verdict |",
             "|---|---|---|---|---|---|"]
    for c in comparisons:
        p, (plo, phi) = c["p_better"], c["p_better_ci"]
        d, (dlo, dhi) = c["delta_iqm"], c["delta_iqm_ci"]
        lines.append(f"| {code(c['x'])} | {code(c['y'])} | {c['episodes']} | {p:.2f} [{plo:.2f}, {phi:.2f}] | "
                     f"{d:+.3g} [{dlo:+.3g}, {dhi:+.3g}] | {verdict(c)} |")
    return "\n".join(lines + [""])
