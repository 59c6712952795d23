"""Transfer metrics and their statistics on hand-made curves with known answers."""

import itertools

import numpy as np
import pytest
from scipy import stats

from mjx_hexapod import metrics


def brute_force_p(d):
    """Exact two-sided signed-rank p by listing all 2^n sign patterns (zeros dropped, mid-ranks)."""
    d = np.asarray(d, float)
    d = d[d != 0]
    r = stats.rankdata(np.abs(d))
    w = r[d > 0].sum()
    mean = r.sum() / 2
    ws = [sum(rr for rr, s in zip(r, signs) if s) for signs in itertools.product([0, 1], repeat=len(r))]
    return np.mean([abs(x - mean) >= abs(w - mean) - 1e-9 for x in ws])


@pytest.mark.parametrize("n", [5, 6, 9, 12])
def test_exact_p_matches_scipy_without_ties(n):
    rng = np.random.default_rng(n)
    for _ in range(4):
        a, b = rng.normal(size=n), rng.normal(size=n) + 0.4
        assert abs(metrics.wilcoxon_exact(a, b)["p_value"] - stats.wilcoxon(a, b, method="exact").pvalue) < 1e-12


def test_exact_p_with_ties_and_zeros_matches_enumeration():
    d = np.array([1.0, 1.0, -2.0, 3.0, 3.0, 3.0, 0.0, -1.0, 4.0])  # tied magnitudes and one zero
    got = metrics.wilcoxon_exact(d, np.zeros_like(d))
    assert got["n"] == 8
    assert abs(got["p_value"] - brute_force_p(d)) < 1e-12


def test_five_seeds_cannot_go_below_one_sixteenth():
    assert metrics.min_p(5) == 0.0625 and metrics.min_p(3) == 0.25 and metrics.min_p(20) < 2e-6
    best = metrics.wilcoxon_exact([1, 2, 3, 4, 5], [0, 0, 0, 0, 0])
    assert best["p_value"] == 0.0625  # all five favour one side: the floor itself
    m = metrics.transfer_metrics(np.tile(np.linspace(1, 2, 11), (5, 1)) + 0.5, np.tile(np.linspace(1, 2, 11), (5, 1)),
                                 np.arange(11) * 10.0, worst=-2.0)
    v = metrics.verdict(m)
    assert not v["jumpstart"]["testable"] and not v["jumpstart"]["significant"]
    assert "cannot be significant" in v["jumpstart"]["says"]


def test_holm_by_hand():
    adj = metrics.holm({"a": 0.01, "b": 0.04, "c": 0.03, "d": 0.5})
    # sorted 0.01, 0.03, 0.04, 0.5 -> x4, x3, x2, x1 with running max
    assert adj == pytest.approx({"a": 0.04, "c": 0.09, "b": 0.09, "d": 0.5})


def test_rank_biserial_bounds_and_sign():
    assert metrics.rank_biserial([2, 3, 4], [1, 1, 1]) == 1.0
    assert metrics.rank_biserial([1, 1, 1], [2, 3, 4]) == -1.0
    assert metrics.rank_biserial([1, 2], [1, 2]) == 0.0
    # d = (+1, -2, +3): ranks 1, 2, 3; W+ = 4, W- = 2 -> (4 - 2) / 6
    assert metrics.rank_biserial([1, 0, 3], [0, 2, 0]) == pytest.approx(1 / 3)


def test_bootstrap_interval_contains_the_mean_and_shrinks_with_n():
    rng = np.random.default_rng(0)
    small, big = rng.normal(1.0, 1.0, 5), rng.normal(1.0, 1.0, 80)
    lo_s, hi_s = metrics.bootstrap_ci(small)
    lo_b, hi_b = metrics.bootstrap_ci(big)
    assert lo_s < small.mean() < hi_s and lo_b < big.mean() < hi_b
    assert hi_b - lo_b < hi_s - lo_s
    assert metrics.bootstrap_ci([0.5]) == [0.5, 0.5]


def test_metrics_on_hand_built_curves():
    evals = np.arange(11) * 10.0
    scratch = np.tile(np.linspace(0.0, 2.0, 11), (3, 1))
    transfer_c = scratch + 0.5
    m = metrics.transfer_metrics(transfer_c, scratch, evals, worst=-2.0, threshold_frac=0.9)
    np.testing.assert_allclose(m["jumpstart"]["per_seed"], 0.5)
    np.testing.assert_allclose(m["asymptotic"]["mean"], 0.5)
    # threshold -2 + 0.9 * 4 = 1.6: scratch reaches it at index 8 (80 evals), transfer at index 6 (60)
    assert m["threshold"] == pytest.approx(1.6)
    np.testing.assert_allclose(m["time_to_threshold"]["per_seed"], 20.0)
    area_s = np.trapezoid(scratch[0] + 2.0, evals)
    np.testing.assert_allclose(m["area_ratio"]["mean"], 0.5 * 100 / area_s, rtol=1e-9)
    assert m["jumpstart"]["ci95"] == [0.5, 0.5]
    assert m["time_to_threshold"]["censored"] == 0
    assert all(metrics.verdict(m)[k]["favours_transfer"] for k in metrics.METRICS)


def test_censored_threshold_counts_the_whole_budget():
    """A run that never reaches the threshold is counted at its total evaluations and flagged."""
    evals = np.arange(6) * 100.0
    scratch = np.array([[0, 0, 0, 0, 0, 0], [0, 1, 2, 3, 4, 5]], float)  # seed 0 never gets anywhere
    transfer_c = np.array([[0, 5, 5, 5, 5, 5], [0, 5, 5, 5, 5, 5]], float)
    m = metrics.transfer_metrics(transfer_c, scratch, evals, worst=-2.0, threshold_frac=0.9)
    # threshold = -2 + 0.9 * (mean final scratch 2.5 + 2) = 2.05
    assert m["threshold"] == pytest.approx(2.05)
    t = m["time_to_threshold"]
    assert t["scratch_reached"] == [False, True] and t["transfer_reached"] == [True, True]
    assert t["scratch_evaluations"] == [500.0, 300.0] and t["transfer_evaluations"] == [100.0, 100.0]
    assert t["censored"] == 1 and t["per_seed"] == [400.0, 200.0]


def test_total_cost_view_charges_the_source_task():
    evals = np.arange(11) * 10.0
    s = np.tile(np.linspace(0.0, 2.0, 11), (3, 1))
    t = s + 0.5
    m = metrics.transfer_metrics(t, s, evals, worst=-2.0, source_evaluations=50.0)
    tc = m["total_cost"]
    np.testing.assert_allclose(tc["time_to_threshold"]["per_seed"], 20.0 - 50.0)  # saved 20, paid 50
    assert tc["area_ratio"]["mean"] < m["area_ratio"]["mean"]
    # a source task as costly as the whole target budget leaves transfer no area at all
    m2 = metrics.transfer_metrics(t, s, evals, worst=-2.0, source_evaluations=100.0)
    np.testing.assert_allclose(m2["total_cost"]["area_ratio"]["per_seed"], -1.0, atol=0.02)
