"""How much of a best gait's GA fitness is start luck: its single-start fitness spread, measured.

    python benchmarks/start_luck.py runs/gpu-study-full/default
    python benchmarks/start_luck.py docs/data/gpu-study-full/default --starts 64 --json OUT.json

For each group of best gaits of a run folder (``results.json``, ``best_gaits``: the source gaits on
flat ground, the target gaits with and without transfer on the run's rough terrain), every gait is
simulated from ``--starts`` perturbed starts, one rollout each, natively at the run's physics (the
perturbations of ``fitness.samples > 1``; a fallen start scores ``fitness.worst``). Per gait: the
mean over the starts (``mu``), the standard deviation of one start (``sd1``) and that of a mean of
``E = fitness.samples`` starts (``sdE = sd1 / sqrt(E)``: the noise of the GA's estimate), the share
of fallen starts, and the GA fitness's excess over ``mu`` in units of ``sdE`` (``z``). A search that
keeps the best of many noisy estimates keeps a positive ``z``: the selection's luck, which a second
look takes away. The last column, ``E for 5%``, is the number of samples whose ``sdE`` is 5% of
``mu`` (``(sd1 / (0.05 mu))^2``): the noise of one estimate, not the selection's excess, which is
larger for the best of many.
"""

import argparse
import json
from pathlib import Path

import mjx_hexapod  # noqa: F401  (CPU hang guard before jax)
import jax
import jax.numpy as jnp
import numpy as np

from mjx_hexapod.config import from_dict
from mjx_hexapod.genome import Chromosome
from mjx_hexapod.task import HexapodTask

GROUPS = {"source": "flat", "target_transfer": "rough", "target_scratch": "rough"}


def start_spread(task: HexapodTask, gaits: Chromosome, starts: int, key) -> np.ndarray:
    """``[G, starts]`` single-start fitness (total of Eq. 2) of every gait, the same starts for every gait."""
    _, per = task.trajectories(gaits, key, samples=starts, perturb=1.0)
    return np.asarray(per.total)


def summary(ga: np.ndarray, per: np.ndarray, samples: int, worst: float) -> dict:
    mu, sd1 = per.mean(1), per.std(1, ddof=1)
    sde = sd1 / np.sqrt(samples)
    return {"ga": ga.tolist(), "mu": mu.tolist(), "sd1": sd1.tolist(), "sdE": sde.tolist(),
            "fallen_share": (per <= worst + 1e-6).mean(1).tolist(),
            "z": ((ga - mu) / np.maximum(sde, 1e-9)).tolist(),
            "samples_for_5pct": ((sd1 / (0.05 * np.abs(mu))) ** 2).tolist(), "per_start": per.tolist()}


def main():
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("run_dir", type=Path)
    p.add_argument("--starts", type=int, default=64, help="perturbed starts per gait (default 64)")
    p.add_argument("--seed", type=int, default=7000, help="key of the starts (another seed: a second look)")
    p.add_argument("--json", type=Path, default=None)
    a = p.parse_args()
    if a.starts < 2:
        p.error(f"--starts={a.starts}: at least 2 (a spread needs two starts)")
    res = json.loads((a.run_dir / "results.json").read_text())
    cfg = from_dict(res["config"])
    e = cfg.fitness.samples
    out = {"run_dir": str(a.run_dir), "starts": a.starts, "seed": a.seed, "samples": e, "groups": {}}
    print(f"run {a.run_dir}: single-start fitness over {a.starts} perturbed starts (seed {a.seed}), native, E = {e}")
    print("| group | gaits | GA fitness | mu | sd1 | sdE | fallen starts | z = (GA - mu) / sdE | E for 5% |")
    print("|---|---:|---:|---:|---:|---:|---:|---:|---:|")
    for name, terrain in GROUPS.items():
        rec = res["best_gaits"].get(name)
        if rec is None:
            continue
        gaits = Chromosome(jnp.asarray(rec["postures"], jnp.float32), jnp.asarray(rec["length"], jnp.int32))
        task = HexapodTask(terrain, cfg.experiment.terrain_seed if terrain == "rough" else 0, cfg, "native")
        per = start_spread(task, gaits, a.starts, jax.random.key(a.seed))
        s = summary(np.asarray(rec["ga_fitness"], np.float64), per, e, cfg.fitness.worst)
        out["groups"][name] = s
        med = lambda k: float(np.median(s[k]))
        print(f"| {name} | {len(s['mu'])} | {med('ga'):.3f} | {med('mu'):.3f} | {med('sd1'):.3f} | {med('sdE'):.3f} "
              f"| {100 * float(np.mean(s['fallen_share'])):.1f}% | {med('z'):+.2f} | {med('samples_for_5pct'):.1f} |",
              flush=True)
    print("(medians over the gaits of a group; fallen starts: share of all the group's starts)")
    if a.json:
        a.json.write_text(json.dumps(out))


if __name__ == "__main__":
    main()
