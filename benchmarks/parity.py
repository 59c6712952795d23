"""How far MJX (float32) and native MuJoCo (float64) drift apart, and MJX batch 1 vs batch 8.

    python benchmarks/parity.py                       # solver iterations 1 (default) and 10

Rolls out the reference tripod gait and 7 variants (swing 5-40 deg) for 0.2 s
settle + 0.5 s walk on flat ground and prints, per solver setting, the largest
torso-position difference (m) between the backends and between an MJX batch
of 1 and the same gait inside a batch of 8. Also prints the tripod's 4 s walk
on both terrains (native).
"""

import argparse
import dataclasses

import mjx_hexapod as mh  # noqa: F401  (CPU hang guard before jax)
from mjx_hexapod import fitness as _fitness  # noqa: F401  (mh.fitness)
import jax
import numpy as np

from mjx_hexapod import genome, rollout
from mjx_hexapod.config import DEFAULT


def main():
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--iterations", type=int, nargs="*", default=[DEFAULT.control.solver_iterations, 10])
    a = p.parse_args()
    print(f"device: {jax.devices()[0]}")
    for terrain in ("flat", "rough"):
        traj = rollout.rollout_native(genome.stack([mh.tripod_gait()]), terrain, 0)
        f = mh.fitness.fitness(traj)
        print(f"tripod, native, {DEFAULT.control.episode_time} s on {terrain}: forward "
              f"{traj.body_pos[0, -1, 0] - traj.body_pos[0, 0, 0]:.3f} m, f = {float(f.total[0]):.3f}", flush=True)
    print("| solver iterations | max torso diff MJX vs native (m) | max torso diff MJX batch 1 vs 8 (m) |")
    print("|---:|---:|---:|")
    for it in a.iterations:
        cfg = DEFAULT.replace(control=dataclasses.replace(DEFAULT.control, episode_time=0.5, settle_time=0.2,
                                                          solver_iterations=it, ls_iterations=max(it, 4)))
        pop = genome.stack([mh.tripod_gait(cfg, swing_deg=s) for s in np.linspace(5, 40, 8)])
        ref = rollout.rollout(pop, "flat", 0, "native", cfg)
        eight = jax.tree.map(np.asarray, rollout.rollout(pop, "flat", 0, "mjx", cfg))
        one = np.concatenate([np.asarray(rollout.rollout(pop[i:i + 1], "flat", 0, "mjx", cfg).body_pos)
                              for i in range(8)])
        backends = np.abs(eight.body_pos - ref.body_pos).max()
        batches = np.abs(one - eight.body_pos).max()
        print(f"| {it} | {backends:.2e} | {batches:.2e} |", flush=True)


if __name__ == "__main__":
    main()
