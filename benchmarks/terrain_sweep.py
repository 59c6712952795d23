"""How much flat-ground gaits lose on rough ground, by block height: is the target a different task?

    python benchmarks/terrain_sweep.py runs/src-k10                    # best flat gaits of a run folder
    python benchmarks/terrain_sweep.py runs/src-k10 --heights 0.01,0.025 0.03,0.06 --terrain-seeds 3

For the reference tripod and each best source gait of the run folder
(``results.json``, ``best_gaits.source``), the robust fitness (mean over
``--starts`` perturbed starts, native MuJoCo at the run's physics) on flat
ground and on rough ground of each block-height range, over
``--terrain-seeds`` terrains. Prints a Markdown table: mean fitness, the
relative loss on rough ground, and the share of failed rollouts by cause.
"""

import argparse
import json
import sys
from pathlib import Path

import mjx_hexapod  # noqa: F401  (CPU hang guard before jax)
import jax
import jax.numpy as jnp
import numpy as np

from mjx_hexapod import gaits as gaits_mod
from mjx_hexapod import genome
from mjx_hexapod.config import from_dict, override
from mjx_hexapod.fitness import CAUSES
from mjx_hexapod.task import HexapodTask


def load_gaits(run_dir: Path):
    meta = json.loads((run_dir / "config.json").read_text())
    res = json.loads((run_dir / "results.json").read_text())
    g = res["best_gaits"]["source"] if "source" in res["best_gaits"] else res["source"]["best_gaits"]
    config = from_dict(meta["config"])
    return config, genome.Chromosome(jnp.asarray(g["postures"], jnp.float32), jnp.asarray(g["length"], jnp.int32))


def robust(task, gaits, starts, key):
    f = task.evaluate(gaits, key, samples=starts)
    return np.asarray(f.total), {c: int(np.sum(getattr(f, c))) for c in CAUSES}


def main():
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("run_dir", type=Path)
    p.add_argument("--heights", nargs="*", default=["0.01,0.025", "0.02,0.04", "0.03,0.06", "0.04,0.08"])
    p.add_argument("--terrain-seeds", type=int, default=3)
    p.add_argument("--starts", type=int, default=8)
    p.add_argument("--json", type=Path, default=None)
    a = p.parse_args()
    config, evolved = load_gaits(a.run_dir)
    everyone = genome.concatenate([genome.stack([gaits_mod.tripod_gait(config)]), evolved])
    names = ["tripod"] + [f"evolved {i}" for i in range(evolved.length.shape[0])]
    key = jax.random.key(0)
    flat, flat_fail = robust(HexapodTask("flat", 0, config, "native"), everyone, a.starts, key)
    rows = []
    print(f"flat ground: {dict(zip(names, np.round(flat, 3)))}", flush=True)
    print("| block height [m] | gait | flat f | rough f | loss | failed rollouts |")
    print("|---|---|---:|---:|---:|---:|")
    for h in a.heights:
        lo, hi = (float(x) for x in h.split(","))
        cfg = override(config, {"terrain.block_height": [lo, hi]})
        per_seed, fails = [], {c: 0 for c in CAUSES}
        for s in range(a.terrain_seeds):
            f, c = robust(HexapodTask("rough", 100 + s, cfg, "native"), everyone, a.starts, jax.random.fold_in(key, s))
            per_seed.append(f)
            fails = {k: fails[k] + c[k] for k in CAUSES}
        rough = np.mean(per_seed, 0)
        n = a.terrain_seeds * a.starts * len(names)
        loss = (flat - rough) / np.abs(flat)
        for name, fl, ro, lo_ in zip(names, flat, rough, loss):
            print(f"| {lo:.3f}-{hi:.3f} | {name} | {fl:.3f} | {ro:.3f} | {100 * lo_:.0f}% | |", flush=True)
        evolved_loss = float(np.mean(loss[1:]))
        share = sum(fails.values()) / n
        print(f"| {lo:.3f}-{hi:.3f} | **evolved mean** | {flat[1:].mean():.3f} | {rough[1:].mean():.3f} | "
              f"**{100 * evolved_loss:.0f}%** | {100 * share:.0f}% ({', '.join(f'{k} {v}' for k, v in fails.items() if v)}) |",
              flush=True)
        rows.append({"block_height": [lo, hi], "flat": flat.tolist(), "rough": rough.tolist(), "loss": loss.tolist(),
                     "evolved_mean_loss": evolved_loss, "failed_share": share, "failures": fails, "gaits": names})
    if a.json:
        a.json.write_text(json.dumps(rows, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
