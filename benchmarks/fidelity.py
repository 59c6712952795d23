"""The fidelity check of any run folder: its best gaits simulated again, GA fitness against re-evaluated.

    python benchmarks/fidelity.py runs/quick-cpu
    python benchmarks/fidelity.py runs/paper-gpu --backend mjx --starts 16

Reads ``results.json`` (best gaits and their GA fitness) and ``config.json``
of RUN_DIR without writing there, re-evaluates every best gait (a) on the
other backend, (b) with a converged solver at half the timestep, (c) from
fresh perturbed starts and (d), for target gaits, on the unseen terrains
(:mod:`mjx_hexapod.evaluation`), and prints the same table as the run's
summary. ``--json`` writes the checks; a file named ``second_look*.json`` in
the run folder is shown by ``experiments/report.py`` beside the run's own.

The jumpstart's gaits get the same look (``--groups initial``): each target
run's initial population is rebuilt from the features the run stored
(``transfer_features``; for runs older than that, from its last checkpoint,
or from the best source gaits when ``source_trials`` is 1), evaluated with the
run's keys on ``--backend``, compared with the recorded generation-0 best, and
each run's best re-simulated.

    python benchmarks/fidelity.py runs/gpu-study/default --backend native --groups initial
"""

import argparse
import json
import sys
from pathlib import Path

import mjx_hexapod  # noqa: F401  (CPU hang guard before jax)
import jax
import jax.numpy as jnp

from mjx_hexapod import analysis, evaluation, pipeline
from mjx_hexapod.config import override
from mjx_hexapod.genome import Chromosome
from mjx_hexapod.store import RunStore


def main():
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("run_dir", type=Path)
    p.add_argument("--backend", default=None, help="the run's own backend unless given (mjx | native)")
    p.add_argument("--starts", type=int, default=None, help="fresh starts per gait (default: the run's fidelity_starts)")
    p.add_argument("--copies", type=int, default=None,
                   help="starts per gait of the same-starts, other-backend and converged looks (default: the "
                        "run's fidelity_copies; a run made before that field existed checked with 1 and gets "
                        "today's default, 8: --copies 1 repeats its own check's shape)")
    p.add_argument("--groups", choices=("final", "initial", "all"), default="all",
                   help="final: the best gaits at the end; initial: the initial populations' best (jumpstart)")
    p.add_argument("--validate", action="store_true",
                   help="choose and score each target run's best gait on fresh starts first (the validation of "
                        "mjx_hexapod.evaluation.validate, from the run's last checkpoint), as a run at this "
                        "version does; for runs made before it")
    p.add_argument("--validation-starts", type=int, default=None, help="default: the run's (8 for older runs)")
    p.add_argument("--validation-candidates", type=int, default=None, help="default: the run's (5 for older runs)")
    p.add_argument("--seed", type=int, default=2024,
                   help="key of the checks' starts (another seed: another draw of starts)")
    p.add_argument("--json", type=Path, default=None)
    a = p.parse_args()
    store = RunStore.open(a.run_dir)
    res = json.loads((a.run_dir / "results.json").read_text())
    changes = {"experiment.fidelity_starts": a.starts, "experiment.fidelity_copies": a.copies,
               "experiment.validation_starts": a.validation_starts,
               "experiment.validation_candidates": a.validation_candidates}
    changes = {k: v for k, v in changes.items() if v is not None}
    if changes:
        store.config = override(store.config, changes)
    exp = pipeline.Experiment(store, a.backend or store.meta["backend"], progress=False)
    groups = {}
    if a.groups in ("final", "all"):
        groups.update(evaluation.results_groups(res))
    validation = None
    if a.validate:
        if "target" not in res or store.config.experiment.validation_starts < 1:
            p.error("--validate: the run has no target task, or --validation-starts is 0")
        exp.load_final()
        with evaluation.timed(exp, "validation_s"):
            validated, validation = evaluation.validate(exp, evaluation.validation_key(exp.config))
        if a.groups in ("final", "all"):
            groups.update(validated)
    initial_check = None
    if a.groups in ("initial", "all") and "target" in res:
        features = run_features(res, exp)
        recorded = [row[0] for row in res["target"]["transfer"]["best"] + res["target"]["scratch"]["best"]]
        with evaluation.timed(exp, "initial_check_s"):
            initial, initial_check = evaluation.initial_best(exp, features, recorded)  # GA fitness: the record
        groups.update(initial)
    if not groups:
        p.error(f"--groups {a.groups}: {a.run_dir} has no such gaits")
    fid = evaluation.fidelity_checks(groups, exp, jax.random.key(a.seed))
    print(f"run folder {a.run_dir} (backend {exp.backend})")
    look = {"fidelity": fid, "backend": exp.backend,
            "command": "python benchmarks/fidelity.py " + " ".join(sys.argv[1:]),
            **({"initial_check": initial_check} if initial_check else {}),
            **({"validation": analysis.validation_section(validation)} if validation else {})}
    print(analysis.summary_table(look))
    o = fid["overall"]
    print(f"overall (other backend and converged solver): median drop {o['median_drop']:+.1%}, "
          f"worst {o['worst_drop']:+.1%}, gaits with a failed rollout: {o['failed_gaits']}")
    print(f"of which the simulator (against the run's own physics from the same starts): median "
          f"{o['simulator_median_drop']:+.1%}, worst {o['simulator_worst_drop']:+.1%}")
    look["timings"] = {k: v for k, v in exp.timings.items() if k.endswith("_s")}
    print("seconds: " + ", ".join(f"{k[:-2]} {v:.1f}" for k, v in look["timings"].items()))
    if a.json:
        a.json.write_text(json.dumps(look, indent=1))
    return 0


def run_features(res: dict, exp):
    """The features the run built its transferred individuals from: stored in results.json, else in the
    run's last checkpoint (read only), else (one source trial, or the tripod) recomputed from the best
    source gaits."""
    if "transfer_features" in res:
        return jnp.asarray(res["transfer_features"], jnp.float32)
    stored = exp.checkpointed_features()
    if stored is not None:
        return jnp.asarray(stored, jnp.float32)
    config = exp.config
    if config.experiment.source_trials != 1 and config.transfer.source != "tripod":
        sys.exit(f"{exp.out}: no transfer_features in results.json, no checkpoint with them, and "
                 f"source_trials = {config.experiment.source_trials}: the initial populations cannot be rebuilt")
    rec = res["best_gaits"]["source"]
    best = Chromosome(jnp.asarray(rec["postures"], jnp.float32), jnp.asarray(rec["length"], jnp.int32))
    return pipeline.knowledge_features(best, config)


if __name__ == "__main__":
    sys.exit(main())
