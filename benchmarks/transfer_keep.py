"""How much of its robust flat-ground fitness a best source gait keeps after transfer (features -> IK rebuild).

    python benchmarks/transfer_keep.py runs/quick-cpu
    python benchmarks/transfer_keep.py runs/quick-cpu --knowledge paths vectors harmonic --starts 16

For each best source gait of the run folder (``results.json``, ``best_gaits.source``):
its knowledge features, the chromosome that transfer rebuilds from them (no foot noise), and the
robust fitness of both on flat ground (mean over ``--starts`` keys x ``fitness.samples`` perturbed
starts, the same starts for both, native MuJoCo at the run's physics). Prints the kept share
``rebuilt / source`` per gait and its median and minimum.
"""

import argparse
import json
from pathlib import Path

import mjx_hexapod  # noqa: F401  (CPU hang guard before jax)
import jax
import jax.numpy as jnp
import numpy as np

from mjx_hexapod.config import from_dict, override
from mjx_hexapod.features import batch_features
from mjx_hexapod.genome import Chromosome
from mjx_hexapod.task import HexapodTask, mean_over_keys
from mjx_hexapod.transfer import chromosome_from_features


def main():
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("run_dir", type=Path)
    p.add_argument("--knowledge", nargs="*", default=None, help="transfer.knowledge values (default: the run's)")
    p.add_argument("--starts", type=int, default=8)
    a = p.parse_args()
    res = json.loads((a.run_dir / "results.json").read_text())
    cfg = from_dict(res["config"])
    rec = res["best_gaits"]["source"]
    src = Chromosome(jnp.asarray(rec["postures"], jnp.float32), jnp.asarray(rec["length"], jnp.int32))
    task = HexapodTask("flat", 0, cfg, "native")
    keys = jax.vmap(lambda i: jax.random.key(500 + i))(jnp.arange(a.starts))

    def robust(c):
        return np.asarray(mean_over_keys(task, c, keys))

    f_src = robust(src)
    print(f"run {a.run_dir}: {len(rec['length'])} best source gaits, lengths {rec['length']}, "
          f"{a.starts} x {cfg.fitness.samples} starts each")
    print("| knowledge | source f | rebuilt f | kept | median kept | min kept |")
    print("|---|---|---|---|---:|---:|")
    for kn in a.knowledge or [cfg.transfer.knowledge]:
        c = override(cfg, {"transfer.knowledge": kn})
        feats = batch_features(src, c)
        rebuilt = jax.vmap(lambda f: chromosome_from_features(f, None, c)[0])(feats)
        f_re = robust(rebuilt)
        kept = f_re / f_src
        print(f"| {kn} | {' '.join(f'{x:.3f}' for x in f_src)} | {' '.join(f'{x:.3f}' for x in f_re)} | "
              f"{' '.join(f'{100 * x:.0f}%' for x in kept)} | {100 * np.median(kept):.0f}% | {100 * kept.min():.0f}% |",
              flush=True)


if __name__ == "__main__":
    main()
