"""How the validation's choice of each target run's best gait fares on starts it never saw.

    python benchmarks/validation_choice.py runs/gpu-study-full/default [--test-starts 16] [--selection-starts N]
        [--json OUT.json]

Reads the run's final target populations (last checkpoint, read only), simulates the
``experiment.validation_candidates`` best of each by GA fitness on the validation's selection starts
(exactly as :func:`mjx_hexapod.evaluation.validate`), and compares three choices on a third, independent
set of ``--test-starts`` starts (key ``fold_in(validation key, 7)``, seen by neither the selection nor the
validation's scoring set): the GA's best (rank 0), the best mean on the selection starts (the validation),
and the fewest failed rollouts there (ties broken by the mean). Prints, per choice, the mean fitness on the
test starts, the failed rollouts and how many gaits fell at least once. Simulates on
``experiment.validation_backend``. ``--selection-starts`` replaces the run's ``validation_starts`` for the
selection set (its first starts are the validation's own: start ``c`` has key ``fold_in(., c)``), to ask
whether a longer selection lets the choice by falls find the gaits that fall less.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import mjx_hexapod  # noqa: F401  (CPU hang guard before jax)

import jax
import numpy as np

from mjx_hexapod import evaluation, pipeline
from mjx_hexapod.config import override
from mjx_hexapod.store import RunStore


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("run_dir", type=Path)
    p.add_argument("--test-starts", type=int, default=16, help="independent starts per chosen gait (default 16)")
    p.add_argument("--selection-starts", type=int, default=None,
                   help="starts of the selection set (default: the run's experiment.validation_starts)")
    p.add_argument("--json", type=Path, default=None)
    a = p.parse_args()
    if a.test_starts < 1:
        p.error(f"--test-starts={a.test_starts} is not allowed: 1 or more")
    store = RunStore.open(a.run_dir)
    if a.selection_starts is not None:  # config.validate range-checks it (experiment.validation_starts)
        store.config = override(store.config, {"experiment.validation_starts": a.selection_starts})
    exp = pipeline.Experiment(store, "native", progress=False)
    exp.load_final()
    out = compare(exp, a.test_starts, label=str(a.run_dir))
    if a.json:
        a.json.write_text(json.dumps(out, indent=1))
    return 0


def compare(exp, test_starts: int, label: str = "run") -> dict:
    """The three choices of :mod:`this script <validation_choice>` on ``exp``'s final target populations
    (loaded), each scored on ``test_starts`` independent starts; prints a line per choice."""
    cfg = exp.config
    e = cfg.experiment
    key = evaluation.validation_key(cfg)
    t0 = time.time()
    c = evaluation.selection_set(exp, key)  # exactly the validation's first half
    r, k = c.order.shape
    task = c.task
    mean = c.fitness.total.mean(1).reshape(r, k)
    fails = np.asarray(c.fitness.failures).sum(1).reshape(r, k)
    print(f"{label}: {r} target runs x {k} candidates on {e.validation_starts} x {cfg.fitness.samples} "
          f"selection rollouts ({task.backend}, {time.time() - t0:.0f} s); candidates with a failed rollout "
          f"there: {(fails > 0).mean():.0%}", flush=True)
    choices = {"ga_best": np.zeros(r, int), "validation_mean": mean.argmax(1),
               "fewest_failures": np.lexsort((-mean, fails), axis=-1)[:, 0]}  # ties: the better mean, then rank
    s = e.seeds
    rollouts = test_starts * cfg.fitness.samples
    out = {"run": label, "backend": task.backend, "candidates": k, "selection_starts": e.validation_starts,
           "test_starts": test_starts, "rollouts_per_gait": rollouts,
           "selection": {"mean": mean.tolist(), "failed": fails.astype(int).tolist()},  # [runs, candidates]
           "choices": {}}
    for name, rank in choices.items():
        test = c.packed(task, c.pick(rank), test_starts, jax.random.fold_in(key, 7))
        score = test.total.mean(1)
        f = np.asarray(test.failures).sum(1).astype(int)
        rec = {"rank": rank.tolist(), "fitness": score.tolist(), "mean": float(score.mean()),
               "transfer_mean": float(score[:s].mean()), "scratch_mean": float(score[s:].mean()),
               "failed_rollouts": int(f.sum()), "failed": f.tolist(), "rollouts": int(f.size * rollouts),
               "gaits_with_a_failure": int((f > 0).sum()), "differs_from_validation":
                   int((rank != choices["validation_mean"]).sum())}
        out["choices"][name] = rec
        print(f"{name:16s} test mean {rec['mean']:.4f} (transfer {rec['transfer_mean']:.3f}, scratch "
              f"{rec['scratch_mean']:.3f}); failed rollouts {rec['failed_rollouts']} of {rec['rollouts']}; gaits "
              f"with a failure {rec['gaits_with_a_failure']} of {r}; choices unlike the validation's "
              f"{rec['differs_from_validation']}", flush=True)
    return out


if __name__ == "__main__":
    sys.exit(main())
