"""Transfer metrics of Taylor and Stone (2009) and the statistics of a paired design (paper III.B, Fig. 8).

Curves are the best fitness of each seed's target run per generation, with
transfer (T) and from scratch (S), against evaluations (rollouts) spent.

* ``jumpstart``: ``T[0] - S[0]``, the initial population's best, before any search.
* ``asymptotic``: ``T - S`` averaged over the last 10% of generations.
* ``time_to_threshold``: evaluations S needs to first reach the threshold
  minus those T needs (positive = transfer saves rollouts). The threshold is
  ``worst + threshold_frac * (mean final scratch best - worst)``. A run that
  never reaches it is counted at its total evaluations (right-censored;
  ``reached`` says which, and the summary says how many were censored).
* ``area_ratio``: ``(A_T - A_S) / A_S``, the areas under the curves shifted
  by the worst value, over evaluations (Taylor and Stone's transfer ratio).

Two views of cost: ``target`` (the target task's evaluations only, the
paper's view) and ``total`` (the transfer condition also pays for the
source task that made its knowledge: ``source_evaluations`` per seed are
added in front of its curve, during which it has nothing, i.e. ``worst``).
Time to threshold and area ratio exist in both views.

Statistics, per metric (:func:`paired_stats`): the exact two-sided
Wilcoxon signed-rank test (zeros dropped, ties by mid-ranks, exact null by
enumeration of the signs), the smallest p the number of seeds allows, a
bootstrap 95% interval of the mean difference, the matched-pairs
rank-biserial correlation as effect size, and Holm's correction over the
four metrics (:func:`holm`). :func:`verdict` says per metric whether
transfer helped, and says plainly when the design cannot reach significance.
"""

from __future__ import annotations

import numpy as np
from scipy import stats

METRICS = ("jumpstart", "time_to_threshold", "asymptotic", "area_ratio")
ALPHA = 0.05
BOOTSTRAP = 10000


def _signed_ranks(d):
    d = np.asarray(d, float)
    d = d[d != 0]
    if d.size == 0:
        return d, d
    return d, stats.rankdata(np.abs(d))


def wilcoxon_exact(a, b) -> dict:
    """Exact two-sided Wilcoxon signed-rank test of paired samples ``a`` against ``b``.

    Zero differences are dropped (Wilcoxon's method); tied magnitudes get
    mid-ranks and the null distribution is enumerated exactly over the 2^n
    sign patterns (by dynamic programming over doubled ranks), so ties do
    not make the test approximate. Returns ``statistic`` (W+, the sum of the
    positive ranks), ``p_value``, ``n`` (non-zero pairs).
    """
    d, r = _signed_ranks(np.asarray(a, float) - np.asarray(b, float))
    n = int(d.size)
    if n == 0:
        return {"test": "wilcoxon signed-rank, exact, two-sided", "statistic": 0.0, "p_value": 1.0, "n": 0}
    r2 = np.round(2 * r).astype(int)  # mid-ranks are multiples of 1/2
    total = int(r2.sum())
    dist = np.zeros(total + 1)
    dist[0] = 1.0
    for x in r2:  # each rank enters the positive sum or not
        new = dist.copy()
        new[x:] += dist[:total + 1 - x]
        dist = new
    dist /= dist.sum()
    w = int(r2[d > 0].sum())
    mean = total / 2
    # two-sided: probability of a statistic at least as far from the mean as the observed one
    far = np.abs(np.arange(total + 1) - mean) >= abs(w - mean) - 1e-9
    p = float(min(1.0, dist[far].sum()))
    return {"test": "wilcoxon signed-rank, exact, two-sided", "statistic": w / 2, "p_value": p, "n": n}


def min_p(n: int) -> float:
    """The smallest two-sided p the exact signed-rank test can give with ``n`` pairs (all signs alike)."""
    return 1.0 if n <= 0 else float(min(1.0, 2.0 / 2 ** n))


def rank_biserial(a, b) -> float:
    """Matched-pairs rank-biserial correlation ``(W+ - W-) / (W+ + W-)`` in [-1, 1] (0 if all pairs tie)."""
    d, r = _signed_ranks(np.asarray(a, float) - np.asarray(b, float))
    if d.size == 0:
        return 0.0
    wp, wm = r[d > 0].sum(), r[d < 0].sum()
    return float((wp - wm) / (wp + wm))


def bootstrap_ci(values, level: float = 0.95, resamples: int = BOOTSTRAP, seed: int = 0) -> list:
    """Percentile bootstrap interval of the mean of ``values`` (the value itself for one seed)."""
    v = np.asarray(values, float)
    if v.size < 2 or np.all(v == v[0]):
        m = float(np.mean(v))
        return [m, m]
    rng = np.random.default_rng(seed)
    means = v[rng.integers(0, v.size, size=(resamples, v.size))].mean(1)
    lo, hi = np.quantile(means, [(1 - level) / 2, (1 + level) / 2])
    return [float(lo), float(hi)]


def holm(p_values: dict) -> dict:
    """Holm's step-down adjustment of ``{name: p}``: adjusted p per name (monotone, at most 1)."""
    names = sorted(p_values, key=lambda k: p_values[k])
    m = len(names)
    out, running = {}, 0.0
    for i, k in enumerate(names):
        running = max(running, min(1.0, (m - i) * p_values[k]))
        out[k] = running
    return out


def paired_stats(a, b) -> dict:
    """Everything reported for one metric of paired samples: differences, mean, interval, test, effect size."""
    a, b = np.asarray(a, float), np.asarray(b, float)
    diff = a - b
    test = wilcoxon_exact(a, b)
    return {"per_seed": [float(x) for x in diff], "mean": float(np.mean(diff)), "ci95": bootstrap_ci(diff),
            **test, "min_p": min_p(test["n"]), "effect_size": rank_biserial(a, b),
            "effect_size_kind": "matched-pairs rank-biserial"}


def summary(values) -> dict:
    """Mean and bootstrap interval of ``values`` (no test)."""
    v = np.asarray(values, float)
    return {"per_seed": [float(x) for x in v], "mean": float(np.mean(v)), "ci95": bootstrap_ci(v)}


def paired_test(a, b) -> dict:
    """The exact Wilcoxon test plus its floor: ``{test, statistic, p_value, n, min_p}``."""
    t = wilcoxon_exact(a, b)
    return {**t, "min_p": min_p(t["n"])}


def first_reach(curve, evals, threshold):
    """``(evaluations at which curve first reaches threshold, reached?)``; censored at the last evaluation."""
    hit = np.nonzero(np.asarray(curve) >= threshold)[0]
    return (float(evals[hit[0]]), True) if hit.size else (float(evals[-1]), False)


def area(curve, evals, worst: float) -> float:
    """Area under ``curve - worst`` over ``evals`` (trapezoids; the value itself for a single point)."""
    y = np.asarray(curve, float) - worst
    e = np.asarray(evals, float)
    return float(np.sum(0.5 * (y[1:] + y[:-1]) * np.diff(e))) if len(e) > 1 else float(y[0])


def shifted_curve(curve, evals, offset: float, worst: float, grid):
    """A curve started ``offset`` evaluations late, sampled on ``grid`` (``worst`` before it starts;
    its last value after it ends)."""
    x = np.asarray(evals, float) + offset
    c = np.asarray(curve, float)
    g = np.asarray(grid, float)
    y = np.interp(g, x, c, left=worst, right=c[-1])
    return np.where(g < x[0], worst, y)


def transfer_metrics(transfer_best, scratch_best, evaluations, worst: float, threshold_frac: float = 0.9,
                     source_evaluations: float = 0.0) -> dict:
    """All metrics from curves ``[seeds, generations + 1]`` and ``evaluations[generations + 1]``.

    ``source_evaluations``: what the source task cost per seed (all its
    trials), for the total-cost view.
    """
    t = np.asarray(transfer_best, float)
    s = np.asarray(scratch_best, float)
    e = np.asarray(evaluations, float)
    g = t.shape[1]
    tail = max(1, int(round(0.1 * g)))
    threshold = worst + threshold_frac * (float(np.mean(s[:, -1])) - worst)

    reach_t = [first_reach(c, e, threshold) for c in t]
    reach_s = [first_reach(c, e, threshold) for c in s]
    ttt_t = np.array([x for x, _ in reach_t])
    ttt_s = np.array([x for x, _ in reach_s])
    a_t = np.array([area(c, e, worst) for c in t])
    a_s = np.array([area(c, e, worst) for c in s])

    # total cost: the transfer run starts after its source task
    grid = np.linspace(0.0, e[-1], 4 * len(e))
    t_total = np.stack([shifted_curve(c, e, source_evaluations, worst, grid) for c in t])
    s_total = np.stack([shifted_curve(c, e, 0.0, worst, grid) for c in s])
    a_t_total = np.array([area(c, grid, worst) for c in t_total])
    a_s_total = np.array([area(c, grid, worst) for c in s_total])
    ttt_t_total = ttt_t + source_evaluations

    out = {
        "jumpstart": paired_stats(t[:, 0], s[:, 0]),
        "asymptotic": {**paired_stats(t[:, -tail:].mean(1), s[:, -tail:].mean(1)), "tail_generations": tail},
        "time_to_threshold": {
            **paired_stats(ttt_s, ttt_t),
            "transfer_evaluations": [float(x) for x in ttt_t], "scratch_evaluations": [float(x) for x in ttt_s],
            "transfer_reached": [bool(r) for _, r in reach_t], "scratch_reached": [bool(r) for _, r in reach_s],
            "censored": int(sum(not r for _, r in reach_t) + sum(not r for _, r in reach_s)),
        },
        "area_ratio": {**paired_stats((a_t - a_s) / np.maximum(a_s, 1e-12), np.zeros_like(a_s)),
                       "transfer_area": a_t.tolist(), "scratch_area": a_s.tolist()},
        "threshold": float(threshold),
        "threshold_frac": float(threshold_frac),
        "total_cost": {
            "source_evaluations": float(source_evaluations),
            "time_to_threshold": {**paired_stats(ttt_s, ttt_t_total),
                                  "transfer_evaluations": [float(x) for x in ttt_t_total]},
            "area_ratio": {**paired_stats((a_t_total - a_s_total) / np.maximum(a_s_total, 1e-12),
                                          np.zeros_like(a_s_total)),
                           "over_evaluations": [0.0, float(e[-1])]},
        },
    }
    adj = holm({k: out[k]["p_value"] for k in METRICS})
    for k in METRICS:
        out[k]["p_holm"] = adj[k]
    return out


def verdict(m: dict, alpha: float = ALPHA) -> dict:
    """Per metric: favours transfer (mean > 0), significant after Holm's correction, and whether the
    design could reach significance at all (``min_p <= alpha``); plus a plain sentence."""
    out = {}
    for k in METRICS:
        x = m[k]
        testable = x["min_p"] <= alpha
        sig = testable and x["p_holm"] < alpha
        favours = x["mean"] > 0
        if not testable:
            say = f"cannot be significant with {x['n']} non-tied seeds (smallest possible p = {x['min_p']:.3g})"
        elif sig:
            say = "transfer helped (significant)" if favours else "transfer hurt (significant)"
        else:
            say = "no significant difference"
        out[k] = {"favours_transfer": bool(favours), "significant": bool(sig), "testable": bool(testable),
                  "says": say}
    return out
