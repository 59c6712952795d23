"""Transfer metrics of Taylor and Stone (2009), paired over seeds (paper III.B, Fig. 8).

Curves are the best fitness of each seed's target run per generation, with
transfer (T) and from scratch (S), against evaluations (rollouts) spent.

* ``jumpstart``: ``T[0] - S[0]``, the initial population's best, before any search.
* ``asymptotic``: ``T - S`` averaged over the last 10% of generations.
* ``time_to_threshold``: evaluations S needs to first reach the threshold
  minus those T needs (positive = transfer saves rollouts). The threshold is
  ``worst + threshold_frac * (mean final scratch best - worst)`` (fitness is
  shifted by the worst value so it is positive). A run that never reaches it
  is counted at its total evaluations (censored; ``reached`` says which).
* ``area_ratio``: ``(A_T - A_S) / A_S``, the areas under the shifted curves
  over evaluations (Taylor and Stone's transfer ratio).

Every metric is ``{"per_seed", "mean", "ci95"}`` (Student t interval of the
mean; for one seed the interval is the value itself) plus a paired two-sided
Wilcoxon signed-rank test of T against S with its p-value.
"""

from __future__ import annotations

import math

import numpy as np
from scipy import stats


def summary(values) -> dict:
    v = np.asarray(values, float)
    mean = float(np.mean(v))
    if v.size < 2 or np.all(v == v[0]):
        lo = hi = mean
    else:
        half = stats.t.ppf(0.975, v.size - 1) * np.std(v, ddof=1) / math.sqrt(v.size)
        lo, hi = mean - half, mean + half
    return {"per_seed": [float(x) for x in v], "mean": mean, "ci95": [float(lo), float(hi)]}


def paired_test(a, b) -> dict:
    """Two-sided Wilcoxon signed-rank test of paired samples ``a`` vs ``b``."""
    a, b = np.asarray(a, float), np.asarray(b, float)
    d = a - b
    if d.size == 0 or np.all(d == 0):
        return {"test": "wilcoxon signed-rank, two-sided", "statistic": 0.0, "p_value": 1.0, "n": int(d.size)}
    res = stats.wilcoxon(a, b, alternative="two-sided")
    return {"test": "wilcoxon signed-rank, two-sided", "statistic": float(res.statistic),
            "p_value": float(res.pvalue), "n": int(d.size)}


def _first_reach(curve, evals, threshold):
    hit = np.nonzero(curve >= threshold)[0]
    return (float(evals[hit[0]]), True) if hit.size else (float(evals[-1]), False)


def transfer_metrics(transfer_best, scratch_best, evaluations, worst: float, threshold_frac: float = 0.9) -> dict:
    """All four metrics from curves ``[seeds, generations + 1]`` and ``evaluations[generations + 1]``."""
    t = np.asarray(transfer_best, float)
    s = np.asarray(scratch_best, float)
    e = np.asarray(evaluations, float)
    g = t.shape[1]
    tail = max(1, int(round(0.1 * g)))
    threshold = worst + threshold_frac * (float(np.mean(s[:, -1])) - worst)

    jump = t[:, 0] - s[:, 0]
    asym_t, asym_s = t[:, -tail:].mean(1), s[:, -tail:].mean(1)
    reach_t = [_first_reach(c, e, threshold) for c in t]
    reach_s = [_first_reach(c, e, threshold) for c in s]
    ttt_t = np.array([x for x, _ in reach_t])
    ttt_s = np.array([x for x, _ in reach_s])

    def area(c):
        y = c - worst
        return float(np.sum(0.5 * (y[1:] + y[:-1]) * np.diff(e))) if len(e) > 1 else float(y[0])

    a_t = np.array([area(c) for c in t])
    a_s = np.array([area(c) for c in s])
    ratio = (a_t - a_s) / np.maximum(a_s, 1e-12)
    out = {
        "jumpstart": {**summary(jump), **paired_test(t[:, 0], s[:, 0])},
        "asymptotic": {**summary(asym_t - asym_s), **paired_test(asym_t, asym_s), "tail_generations": tail},
        "time_to_threshold": {
            **summary(ttt_s - ttt_t), **paired_test(ttt_s, ttt_t),
            "transfer_evaluations": [float(x) for x in ttt_t], "scratch_evaluations": [float(x) for x in ttt_s],
            "transfer_reached": [bool(r) for _, r in reach_t], "scratch_reached": [bool(r) for _, r in reach_s],
        },
        "area_ratio": {**summary(ratio), **paired_test(a_t, a_s)},
        "threshold": float(threshold),
        "threshold_frac": float(threshold_frac),
    }
    return out


def verdict(m: dict) -> dict:
    """Whether each metric favours transfer (mean > 0) and is significant at p < 0.05."""
    return {k: {"favours_transfer": m[k]["mean"] > 0, "significant": m[k]["p_value"] < 0.05}
            for k in ("jumpstart", "time_to_threshold", "asymptotic", "area_ratio")}
