"""Which physics settings make a gait's fitness a property of the gait? (the table in docs/design.md)

    python benchmarks/conditioning.py                               # every candidate, about 5 min each on 2 cores
    python benchmarks/conditioning.py v01 default --runs 4 --generations 30

For each candidate setting (:data:`CANDIDATES`, config overrides), on flat
ground with the native simulator:

1. *chaos*: 12 gaits (3 tripods, 9 random) each started 6 times with the
   torso moved by at most 1e-5 m; the spread of f over those 6 starts;
2. *exploitation*: ``--runs`` MGG runs (K = 10 families) for
   ``--generations``, then each run's best gait re-evaluated (a) with the
   same settings, (b) with a converged solver (50 Newton and line-search
   iterations) at half the timestep, (c) from 8 perturbed starts
   (``fitness.start_*``); the relative drop ``(GA - re) / |GA|`` of (b) and
   (c), failed rollouts, MuJoCo instability warnings, and the best gaits'
   speed.

MJX steps per second of each setting come from ``benchmarks/rollout.py
--set ...`` on a GPU (docs/performance.md).
"""

import argparse
import json
import sys
import time

import mjx_hexapod  # noqa: F401  (CPU hang guard before jax)
import jax
import jax.numpy as jnp
import numpy as np

from mjx_hexapod import evaluation, evolution, genome, gaits, operators, pipeline, rollout, study
from mjx_hexapod.config import DEFAULT, override
from mjx_hexapod.task import HexapodTask

# the candidates of docs/design.md's conditioning table (2026-12-14), each with every physics field it ran
# with, so the table reads the same whatever the defaults ("default" is the package's defaults now)
V01 = {"control.solver_iterations": 1, "control.ls_iterations": 4, "robot.contact_solref": [0.01, 1.0],
       "robot.max_torque": 3.0}
ITER2 = study.CONDITIONS["iter2_torque3.0"]  # the defaults until 2026-12-22
CANDIDATES = {
    "v01": V01,
    "v01_iter4": {**V01, "control.solver_iterations": 4, "control.ls_iterations": 8},
    "v01_dt2.5ms_iter3": {**V01, "control.solver_iterations": 3, "control.ls_iterations": 6, "control.timestep": 0.0025},
    "solref0.02_iter1": {**V01, "robot.contact_solref": [0.02, 1.0]},
    "solref0.02_iter2": ITER2,  # Newton 2 iterations, 6 line-search, solref 0.02, dt 5 ms
    "solref0.02_iter3": {**ITER2, "control.solver_iterations": 3},
    "solref0.02_iter4": {**ITER2, "control.solver_iterations": 4, "control.ls_iterations": 8},
    "default": {},  # since 2026-12-22: solref 0.02, 4 and 8 iterations, max_torque 1.0 (iter4_torque1.0)
}


def chaos(task, config):
    tri = [gaits.tripod_gait(config, swing_deg=s) for s in (10.0, 20.0, 30.0)]
    pop = genome.concatenate([genome.stack(tri), operators.init_population(jax.random.key(0), config, n=9)])
    reps = jax.tree.map(lambda x: jnp.repeat(x, 6, 0), pop)
    off = jnp.zeros((72, 3)).at[:, 0].set(jnp.tile(jnp.linspace(-1e-5, 1e-5, 6), 12))
    traj = task.rollout(reps, off)
    from mjx_hexapod.fitness import fitness

    f = fitness(traj, config, task.area_half_width, task.launch_height)
    tot = np.asarray(f.total).reshape(12, 6)
    failed = np.asarray(f.failures).reshape(12, 6) > 0
    spread = np.where(failed.any(1), np.nan, tot.max(1) - tot.min(1))
    return {"spread_median": float(np.nanmedian(spread)) if np.isfinite(spread).any() else None,
            "spread_max": float(np.nanmax(spread)) if np.isfinite(spread).any() else None,
            "mixed_fail": int(np.sum(failed.any(1) & ~failed.all(1)))}


def exploit(name, config, runs, generations):
    cfg = override(config, {"experiment.seeds": runs, "experiment.source_trials": 1, "mgg.families": 10})
    task = HexapodTask("flat", 0, cfg, "native")
    keys, _ = pipeline.source_populations(cfg)
    warn0 = sum(rollout.WARNINGS.values())
    st = jax.jit(lambda k, t: evolution.init_runs(k, t.evaluate, cfg))(keys, task)
    params = evolution.make_strategy(cfg).default_params
    block = jax.jit(lambda s, t, p: evolution.run_block(s, t.evaluate, p, 10, cfg))
    fails = samples = 0
    for _ in range(generations // 10):
        st, stats = block(st, task, params)
        fails += int(np.asarray(stats.failures).sum())
        samples += int(np.asarray(stats.samples).sum())
    warnings = sum(rollout.WARNINGS.values()) - warn0
    best = evolution.best_individuals(st)
    ga = np.asarray(st.fitness).max(-1)
    same = np.asarray(task.evaluate(best).total)
    conv = HexapodTask("flat", 0, evaluation.converged_config(cfg), "native").evaluate(best)
    pert = task.evaluate(best, jax.random.key(9), samples=8)
    drop = lambda re: evaluation.relative_drop(ga, np.asarray(re))
    speed = np.asarray(pert.distance) / cfg.fitness.eta_d / (cfg.walk_steps * cfg.control.timestep)
    return {"ga": ga.tolist(), "same": same.tolist(), "converged": np.asarray(conv.total).tolist(),
            "perturbed": np.asarray(pert.total).tolist(),
            "converged_drop_median": float(np.median(drop(conv.total))), "converged_drop_worst": float(drop(conv.total).max()),
            "perturbed_drop_median": float(np.median(drop(pert.total))), "perturbed_drop_worst": float(drop(pert.total).max()),
            "converged_failed": int(np.sum(np.asarray(conv.failures) > 0)), "perturbed_failed_rollouts": int(np.sum(pert.failures)),
            "ga_failed_share": fails / max(samples, 1), "instability_warnings": int(warnings), "speed": speed.tolist()}


def main():
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("candidates", nargs="*", default=list(CANDIDATES))
    p.add_argument("--runs", type=int, default=4)
    p.add_argument("--generations", type=int, default=30)
    p.add_argument("--json", default=None)
    a = p.parse_args()
    rows = {}
    print("| setting | chaos: spread of f over 1e-5 m starts (median / max) | converged half-dt drop (median / worst) | "
          "perturbed-start drop (median / worst) | failed re-evaluations | GA failed rollouts | warnings | best speed m/s |")
    print("|---|---|---|---|---|---|---|---|")
    for name in a.candidates:
        t0 = time.time()
        cfg = override(DEFAULT, CANDIDATES[name])
        c = chaos(HexapodTask("flat", 0, cfg, "native"), cfg)
        e = exploit(name, cfg, a.runs, a.generations)
        rows[name] = {"overrides": CANDIDATES[name], "chaos": c, **e, "seconds": time.time() - t0}
        fmt = lambda x: "-" if x is None else f"{x:.3f}"
        print(f"| {name} | {fmt(c['spread_median'])} / {fmt(c['spread_max'])} | "
              f"{100 * e['converged_drop_median']:+.1f}% / {100 * e['converged_drop_worst']:+.1f}% | "
              f"{100 * e['perturbed_drop_median']:+.1f}% / {100 * e['perturbed_drop_worst']:+.1f}% | "
              f"{e['converged_failed']} of {a.runs} gaits, {e['perturbed_failed_rollouts']} of {8 * a.runs} rollouts | "
              f"{100 * e['ga_failed_share']:.0f}% | {e['instability_warnings']} | "
              f"{min(e['speed']):.2f}-{max(e['speed']):.2f} |", flush=True)
        if a.json:
            with open(a.json, "w") as fh:
                json.dump(rows, fh, indent=1)
    return 0


if __name__ == "__main__":
    sys.exit(main())
