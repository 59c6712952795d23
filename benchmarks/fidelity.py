"""The fidelity check of any run folder: its best gaits simulated again, GA fitness against re-evaluated.

    python benchmarks/fidelity.py runs/quick-cpu
    python benchmarks/fidelity.py runs/paper-gpu --backend mjx --starts 16

Reads ``results.json`` (best gaits and their GA fitness) and ``config.json``
of RUN_DIR without writing there, re-evaluates every best gait (a) on the
other backend, (b) with a converged solver at half the timestep, (c) from
fresh perturbed starts and (d), for target gaits, on the unseen terrains
(:mod:`mjx_hexapod.evaluation`), and prints the same table as the run's
summary. ``--json`` writes the checks.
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
    p.add_argument("--json", type=Path, default=None)
    a = p.parse_args()
    store = RunStore.open(a.run_dir)
    res = json.loads((a.run_dir / "results.json").read_text())
    if a.starts:
        store.config = override(store.config, {"experiment.fidelity_starts": a.starts})
    exp = pipeline.Experiment(store, a.backend or store.meta["backend"], progress=False)
    groups = {}
    for name, rec in res["best_gaits"].items():
        task = "source" if name == "source" else "target"
        g = Chromosome(jnp.asarray(rec["postures"], jnp.float32), jnp.asarray(rec["length"], jnp.int32))
        groups[name] = (task, g, rec["ga_fitness"])
    fid = evaluation.fidelity_checks(groups, exp, jax.random.key(2024))
    print(f"run folder {a.run_dir} (backend {exp.backend})")
    print(analysis.summary_table({"fidelity": fid}))
    o = fid["overall"]
    print(f"overall (other backend and converged solver): median drop {o['median_drop']:+.1%}, "
          f"worst {o['worst_drop']:+.1%}, gaits with a failed rollout: {o['failed_gaits']}")
    print(f"of which the simulator (against the run's own physics from the same starts): median "
          f"{o['simulator_median_drop']:+.1%}, worst {o['simulator_worst_drop']:+.1%}")
    if a.json:
        a.json.write_text(json.dumps(fid, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
