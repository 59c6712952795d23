"""When in the walk the best target gaits fall: per fallen rollout, which gait, its number of postures, the time
into the walk when the torso first tilts past 30 degrees (the onset, as ``fall_rate.fall_axes``) and its place
in the gait's cycle. The same gaits, starts (``fall_rate.py``'s default key, ``STARTS`` x E fresh perturbed
starts on the run's terrain) and native simulation as ``benchmarks/fall_rate.py RUN --starts STARTS``;
``PHYSICS`` (JSON) changes config fields as its ``--physics`` does. From the repository's root:

    MJX_HEXAPOD_PIN_XLA=0 python docs/data/cpu-start-ramp/onset.py RUN STARTS OUT.json ['{"control.start_ramp": 0.8}']

Kept for the lists made with it (fifty-second and fifty-third sessions). Since the fifty-fourth session
``fall_rate.py --json`` records the same rows itself (``how[look]["falls"]``: gait, rollout, onset; ``gaits``:
postures and cycle length), with no second simulation.
"""
import json, sys
from pathlib import Path
sys.path.insert(0, "benchmarks")
import mjx_hexapod  # noqa
import jax, numpy as np
from fall_rate import GROUPS, KEY, RunStore, override, gaits_from_records, HexapodTask, torso_axes, fall_onsets, cycle_seconds

run = Path(sys.argv[1]); starts = int(sys.argv[2]); out = sys.argv[3]
physics = json.loads(sys.argv[4]) if len(sys.argv) > 4 else {}
store = RunStore.open(run)
cfg = override(store.config, {"fitness.aggregate": "mean", **physics})
res = json.loads((run / "results.json").read_text())
best = [res["best_gaits"][g] for g in GROUPS]
lengths = [int(n) for g in best for n in g["length"]]
gaits = gaits_from_records(*best)
e = cfg.fitness.samples
task = HexapodTask("rough", cfg.experiment.terrain_seed, cfg, backend="native")
traj, per = task.trajectories(gaits, jax.random.fold_in(jax.random.key(KEY), 0), samples=starts * e, perturb=True)
fallen = np.asarray(per.fallen, bool); failed = np.asarray(per.failures, bool)
q = np.asarray(traj.body_quat)
frame = cfg.control.timestep * cfg.control.record_every
_, up = (np.asarray(a, float) for a in torso_axes(q[fallen]))
rows, cycles = [], cycle_seconds(lengths, cfg)
for (g, r), onset in zip(zip(*np.nonzero(fallen)), fall_onsets(up)):
    on = int(onset) * frame
    n = lengths[g]; cyc = cycles[g]
    rows.append({"gait": int(g), "rollout": int(r), "postures": n, "cycle_s": cyc, "onset_s": on,
                 "cycle_index": int(on // cyc), "phase": (on % cyc) / cyc})
walk = cfg.walk_steps * cfg.control.timestep
print(run, "physics", physics, "walk", walk, "s; fallen", int(fallen.sum()), "failed", int(failed.sum()), "of", failed.size,
      "gaits with a fall", int((fallen.sum(-1) > 0).sum()))
ons = np.array([r["onset_s"] for r in rows])
if len(ons):
    print("onset quantiles", np.percentile(ons, [0, 25, 50, 75, 100]).round(3).tolist(),
          "first second", int((ons < 1.0).sum()), "of", len(ons))
    ci = np.array([r["cycle_index"] for r in rows])
    print("by cycle index", np.bincount(ci).tolist())
json.dump({"run": str(run), "physics": physics, "walk_s": walk, "rows": rows, "lengths": lengths,
           "fallen": int(fallen.sum()), "failed": int(failed.sum()), "rollouts": int(failed.size),
           "gait_fallen": fallen.sum(-1).tolist(),
           "gait_means": np.asarray(per.total).mean(-1).round(4).tolist()}, open(out, "w"), indent=1)
