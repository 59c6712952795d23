"""How many paper-sized runs a side a lever on the fall rate needs before the comparison can show it.

    python benchmarks/lever_power.py docs/data/warp/*/defaults/fall_rate64.json ... [--factor 0.5]
        [--runs 1 2 3 5 8] [--trials 2000] [--look "fresh starts"] [--json OUT.json]

The ``fall_rate.py --json`` files given stand for runs at one setting (the baseline). Their final target gaits'
per-gait fall rates (failed / rollouts in ``--look``) are the population a new run's gaits are drawn from. A
trial simulates ``R`` baseline runs and ``R`` lever runs of as many gaits each: every gait a draw (with
replacement) from the population, its failures binomial over the same number of rollouts as the files', the lever
run's gaits at ``factor`` times their rate. The two sides are then compared as ``fall_rate.py`` compares two runs:
gait by gait, the i-th gait of one side against the i-th of the other, with the exact Wilcoxon signed-rank test
(``metrics.paired_test``) of the per-gait fall rates, and also by the pooled failures (Fisher's exact test of
failed against rollouts, which counts every rollout as independent and so overstates what it shows). Prints, per
``R``, the share of trials with p < 0.05 (the power) for both tests, the same share without a lever (factor
1: how often each test calls a difference that is not there), and, for scale, how the baseline runs' own
failure counts spread against the spread the model gives a run.

The model assumes a lever multiplies every gait's fall rate by one factor and that gaits are independent draws
from the baseline's gaits. A gait that did not fall in the files gets rate 0 (``--floor`` gives it a small one
instead): the lever cannot change it.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np
from scipy.stats import fisher_exact

from mjx_hexapod.metrics import paired_test

LOOKS = ("fresh starts", "unseen terrains")


def gait_rates(rows: list[dict], look: str = "fresh starts") -> tuple[np.ndarray, int, list[int]]:
    """Per-gait fall rates of every run in ``rows`` (``fall_rate.py`` JSON rows), both groups, in ``look``;
    the rollouts a gait (the same for every gait) and each run's total failures."""
    rates, rollouts, totals = [], set(), []
    for row in rows:
        total = 0
        for name, group in row["groups"].items():
            if look not in group:
                raise ValueError(f"{row.get('run', 'a run')}: no {look!r} look in group {name} "
                                 f"(fall_rate.py --terrains 0 writes none for the unseen terrains)")
            s = group[look]
            n = s["rollouts"] // s["gaits"]
            rollouts.add(n)
            rates += [f / n for f in s["gait_failed"]]
            total += s["failed"]
        totals.append(total)
    if len(rollouts) != 1:
        raise ValueError(f"the files' gaits had different rollouts in {look!r}: {sorted(rollouts)}")
    return np.asarray(rates, float), rollouts.pop(), totals


def power(rates, rollouts: int, gaits: int, runs: int, factor: float, trials: int = 2000, seed: int = 0,
          alpha: float = 0.05) -> dict:
    """The share of ``trials`` in which ``runs`` baseline runs and ``runs`` lever runs (``gaits`` gaits each,
    drawn from ``rates``; the lever's at ``factor`` times the rate) differ at p < ``alpha``: paired Wilcoxon
    over the gaits (``wilcoxon``) and Fisher's exact test of the pooled failures (``pooled``); and the
    median failures of a baseline run and of a lever run."""
    rng = np.random.default_rng(seed)
    rates = np.asarray(rates, float)
    n = gaits * runs
    hits = {"wilcoxon": 0, "pooled": 0}
    base_runs, lever_runs = [], []
    for _ in range(trials):
        a = rng.binomial(rollouts, rng.choice(rates, n))
        b = rng.binomial(rollouts, np.clip(factor * rng.choice(rates, n), 0.0, 1.0))
        base_runs.append(a[:gaits].sum())
        lever_runs.append(b[:gaits].sum())
        hits["wilcoxon"] += paired_test(a / rollouts, b / rollouts)["p_value"] < alpha
        table = [[int(a.sum()), n * rollouts - int(a.sum())], [int(b.sum()), n * rollouts - int(b.sum())]]
        hits["pooled"] += fisher_exact(table)[1] < alpha
    return {"runs": runs, "factor": factor, "trials": trials,
            **{k: v / trials for k, v in hits.items()},
            "baseline_run_failed": float(np.median(base_runs)), "lever_run_failed": float(np.median(lever_runs))}


def run_spread(rates, rollouts: int, gaits: int, trials: int = 2000, seed: int = 1) -> list[float]:
    """A model run's failures (``gaits`` gaits drawn from ``rates``): 5th, 50th and 95th percentiles."""
    rng = np.random.default_rng(seed)
    f = rng.binomial(rollouts, rng.choice(np.asarray(rates, float), (trials, gaits))).sum(-1)
    return np.percentile(f, [5, 50, 95]).tolist()


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("files", nargs="+", type=Path, help="fall_rate.py --json files, one setting")
    ap.add_argument("--factor", type=float, default=0.5, help="the lever's fall rate / the baseline's (>= 0)")
    ap.add_argument("--runs", type=int, nargs="+", default=[1, 2, 3, 5, 8], help="runs a side")
    ap.add_argument("--trials", type=int, default=2000)
    ap.add_argument("--look", choices=LOOKS, default="fresh starts")
    ap.add_argument("--floor", type=float, default=0.0, help="fall rate given to gaits that never fell")
    ap.add_argument("--json", type=Path)
    args = ap.parse_args()
    if args.factor < 0:
        ap.error(f"--factor must be >= 0, got {args.factor}")
    if args.trials < 1 or min(args.runs) < 1:
        ap.error("--trials and --runs must be >= 1")
    if not 0.0 <= args.floor < 1.0:
        ap.error(f"--floor must be in [0, 1), got {args.floor}")
    rows = [r for f in args.files for r in json.loads(f.read_text())]
    rates, rollouts, totals = gait_rates(rows, args.look)
    rates = np.maximum(rates, args.floor)
    gaits = len(rates) // len(rows)
    lo, mid, hi = run_spread(rates, rollouts, gaits, args.trials)
    print(f"{len(rows)} runs, {len(rates)} gaits ({gaits} a run), {rollouts} rollouts a gait in {args.look!r}; "
          f"pooled fall rate {100 * rates.mean():.3f}%; gaits that never fell {int((rates == 0).sum())}", flush=True)
    print(f"the runs' failures {totals}; a model run's 5-50-95%: {lo:.0f}-{mid:.0f}-{hi:.0f}", flush=True)
    out = []
    for r in args.runs:
        p = power(rates, rollouts, gaits, r, args.factor, args.trials)
        null = power(rates, rollouts, gaits, r, 1.0, args.trials, seed=1)  # no lever: how often each test errs
        p["false_alarm"] = {k: null[k] for k in ("wilcoxon", "pooled")}
        out.append(p)
        print(f"  {r} run(s) a side, lever x{args.factor:g}: p < 0.05 in {100 * p['wilcoxon']:.1f}% of trials "
              f"(paired Wilcoxon over {r * gaits} gait pairs; {100 * null['wilcoxon']:.1f}% without a lever), "
              f"{100 * p['pooled']:.1f}% (pooled, Fisher; {100 * null['pooled']:.1f}% without a lever); a run "
              f"fails {p['baseline_run_failed']:.0f} against {p['lever_run_failed']:.0f} (median)", flush=True)
    if args.json:
        args.json.write_text(json.dumps({"files": [str(f) for f in args.files], "look": args.look,
                                         "rollouts": rollouts, "gaits_a_run": gaits, "runs_failed": totals,
                                         "model_run_failed_5_50_95": [lo, mid, hi], "power": out}, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
