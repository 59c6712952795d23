"""How far MJX (float32) and native MuJoCo (float64) drift apart, and MJX batch 1 vs batch 8.

    python benchmarks/parity.py                        # default solver iterations and 10
    python benchmarks/parity.py --iterations 1 2 10 --episode 1.0

Rolls out the reference tripod gait and 7 variants (swing 5-40 deg) for
0.2 s settle + ``--episode`` s walk, one unperturbed start each, and prints,
per solver setting and terrain, the largest torso-position difference (m)
between the backends and between an MJX batch of 1 and the same gait inside
a batch of 8, with the fitness of the tripod on each backend.
"""

import argparse

import mjx_hexapod as mh  # CPU hang guard before jax
import jax
import numpy as np

from mjx_hexapod import genome
from mjx_hexapod.config import DEFAULT, override
from mjx_hexapod.task import HexapodTask


def main():
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--iterations", type=int, nargs="*", default=[DEFAULT.control.solver_iterations, 10])
    p.add_argument("--episode", type=float, default=0.5, help="walk time [s] after the 0.2 s settle")
    p.add_argument("--terrains", nargs="*", default=["flat", "rough"])
    a = p.parse_args()
    print(f"device: {jax.devices()[0]}", flush=True)
    print("| terrain | solver iterations | torso MJX vs native (m) | torso MJX batch 1 vs 8 (m) "
          "| tripod f native | tripod f MJX |")
    print("|---|---:|---:|---:|---:|---:|", flush=True)
    for terrain in a.terrains:
        for it in a.iterations:
            cfg = override(DEFAULT, {"control.episode_time": a.episode, "control.settle_time": 0.2,
                                     "control.solver_iterations": it,
                                     "control.ls_iterations": max(it, DEFAULT.control.ls_iterations)})
            pop = genome.stack([mh.tripod_gait(cfg, swing_deg=s) for s in np.linspace(5, 40, 8)])
            pop = genome.concatenate([genome.stack([mh.tripod_gait(cfg)]), pop[1:]])
            native, mjx = (HexapodTask(terrain, 0, cfg, b) for b in ("native", "mjx"))
            ref, f_ref = native.trajectories(pop, samples=1)
            eight, f_mjx = mjx.trajectories(pop, samples=1)
            one = np.concatenate([np.asarray(mjx.trajectories(pop[i:i + 1], samples=1)[0].body_pos)
                                  for i in range(8)])
            backend = np.abs(np.asarray(eight.body_pos) - np.asarray(ref.body_pos)).max()
            batch = np.abs(one - np.asarray(eight.body_pos)).max()
            print(f"| {terrain} | {it} | {backend:.2e} | {batch:.2e} | {float(f_ref.total[0, 0]):.3f} "
                  f"| {float(f_mjx.total[0, 0]):.3f} |", flush=True)


if __name__ == "__main__":
    main()
