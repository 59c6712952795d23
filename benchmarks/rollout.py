"""Rollout throughput of both backends: physics steps per second, flat and rough terrain.

    python benchmarks/rollout.py --batches 16 64 --native-batches 16 64
    python benchmarks/rollout.py --batches 256 1024 4096 --representations boxes hfield   # on a GPU

Each row: warm-up call (compile) first, then the median of --repeats timed
calls with block_until_ready. Diverged rollouts are counted and excluded
from the throughput (a diverged native rollout stops working and would
inflate it). Prints a Markdown table and, with --json, writes the rows.
"""

import argparse
import dataclasses
import json
import sys
import time

import mjx_hexapod  # noqa: F401  (CPU hang guard before jax)
import jax
import numpy as np

from mjx_hexapod import fitness, genome, mgg, rollout, terrain
from mjx_hexapod.config import DEFAULT


def bench(backend, terrain_name, batch, config, repeats):
    pop = mgg.init_population(jax.random.key(batch), config)
    reps = -(-batch // pop.length.shape[0])
    chrom = jax.tree.map(lambda x: np.concatenate([np.asarray(x)] * reps)[:batch], pop)
    chrom = genome.Chromosome(jax.numpy.asarray(chrom.postures), jax.numpy.asarray(chrom.length))
    run = lambda: jax.block_until_ready(rollout.rollout(chrom, terrain_name, 0, backend, config))
    t0 = time.perf_counter()
    traj = run()
    first = time.perf_counter() - t0
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        traj = run()
        times.append(time.perf_counter() - t0)
    f = fitness.fitness(traj, config, terrain.area_half_width(config) if terrain_name == "rough" else np.inf)
    bad = int(np.sum(np.asarray(f.failed)))
    med = float(np.median(times))
    healthy = batch - bad
    return {"backend": backend, "terrain": terrain_name, "representation": config.terrain.representation,
            "batch": batch, "steps": config.total_steps, "first_call_s": round(first, 2), "median_s": round(med, 4),
            "steps_per_s": healthy * config.total_steps / med, "failed": bad}


def main():
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--batches", type=int, nargs="*", default=[16, 64], help="MJX batch sizes")
    p.add_argument("--native-batches", type=int, nargs="*", default=[16, 64], help="native batch sizes")
    p.add_argument("--terrains", nargs="*", default=["flat", "rough"])
    p.add_argument("--representations", nargs="*", default=["boxes"], help="rough terrain: boxes and/or hfield")
    p.add_argument("--episode-time", type=float, default=1.0, help="seconds of walking per rollout")
    p.add_argument("--solver-iterations", type=int, default=DEFAULT.control.solver_iterations)
    p.add_argument("--ls-iterations", type=int, default=DEFAULT.control.ls_iterations)
    p.add_argument("--repeats", type=int, default=3)
    p.add_argument("--json", default=None, help="also write the rows to this file")
    a = p.parse_args()
    rows = []
    print(f"device: {jax.devices()[0]}", flush=True)
    print("| backend | terrain | repr | batch | steps/s | median s | first call s | failed |", flush=True)
    print("|---|---|---|---:|---:|---:|---:|---:|", flush=True)
    for terrain_name in a.terrains:
        reprs = a.representations if terrain_name == "rough" else ["-"]
        for rep in reprs:
            cfg = DEFAULT.replace(
                control=dataclasses.replace(DEFAULT.control, episode_time=a.episode_time, settle_time=0.2,
                                            solver_iterations=a.solver_iterations, ls_iterations=a.ls_iterations),
                terrain=dataclasses.replace(DEFAULT.terrain, representation=rep if rep != "-" else "boxes"))
            for backend, batches in (("native", a.native_batches), ("mjx", a.batches)):
                for b in batches:
                    r = bench(backend, terrain_name, b, cfg, a.repeats)
                    rows.append(r)
                    print(f"| {backend} | {terrain_name} | {rep} | {b} | {r['steps_per_s']:,.0f} | {r['median_s']} | "
                          f"{r['first_call_s']} | {r['failed']} |", flush=True)
                    if a.json:
                        with open(a.json, "w") as fh:
                            json.dump(rows, fh, indent=1)
    return 0


if __name__ == "__main__":
    sys.exit(main())
