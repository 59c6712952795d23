"""What the fidelity check at C starts a gait should see of the final target gaits' falls, from their fall
rates on 256 fresh starts (a `benchmarks/fall_rate.py --starts 64 --json` file, E = 4):

    python docs/data/cpu-fidelity-copies/clean_check.py docs/data/gpu-study-h100/default/fall_rate64.json [--copies 8]

Each gait's fall rate p (its falls over its fresh-start rollouts) stands for its chance to fall in any one
rollout of the check's other-backend and converged looks (C x E rollouts each). Prints the gait-looks
expected to see a fall (with a 5-95% range by simulation), the chance that no gait falls in either look,
and the fall rate a rollout would need for a clean check with a chance of 0.9.
"""
import argparse
import json

import numpy as np

p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
p.add_argument("fall_rate_json")
p.add_argument("--copies", type=int, default=8, help="starts a gait in each look (experiment.fidelity_copies)")
p.add_argument("--looks", type=int, default=2, help="looks that count (other backend, converged)")
a = p.parse_args()
record = json.load(open(a.fall_rate_json))[0]
rates, samples = [], record["samples"]
for group in ("target_transfer", "target_scratch"):
    fresh = record["groups"][group]["fresh starts"]
    per_gait = fresh["rollouts"] // fresh["gaits"]
    rates += [f / per_gait for f in fresh["gait_failed"]]
rates = np.asarray(rates)
rollouts = a.copies * samples
p_look = 1 - (1 - rates) ** rollouts
draws = (np.random.default_rng(0).random((20000, len(rates), a.looks)) < p_look[:, None]).sum((1, 2))
lo, hi = np.percentile(draws, [5, 95])
print(f"{len(rates)} gaits, fall rate {100 * rates.mean():.2f}% of rollouts (per gait 0-{100 * rates.max():.1f}%), "
      f"{a.looks} looks of {rollouts} rollouts a gait:")
print(f"  gait-looks with a fall: {a.looks * p_look.sum():.1f} expected of {a.looks * len(rates)} "
      f"(5-95%: {lo:.0f}-{hi:.0f}); no fall at all with a chance of {np.prod((1 - rates) ** (rollouts * a.looks)):.1e}")
print(f"  a clean check with a chance of 0.9 needs a fall rate of {100 * -np.log(0.9) / (len(rates) * rollouts * a.looks):.4f}% "
      "of rollouts or less")
