"""Does ``control.ls_iterations`` change the rollouts? A run's best target gaits at several line-search caps.

    python benchmarks/line_search.py docs/data/gpu-study-full/iter4_torque1.0 --ls 8 4 --backend mjx
    python benchmarks/line_search.py docs/data/gpu-study-full/iter4_torque1.0 --ls 8 6 5 4 3

The run's best target gaits of both groups (``results.json`` ``best_gaits``) are simulated on the run's
rough terrain from ``--starts`` perturbed starts each (one fixed key), at the run's config with only
``control.ls_iterations`` changed, on one backend. Prints, for each cap, the mean fitness and failed
rollouts, and against the first cap how many rollouts are the same bit for bit (torso path), the largest
torso difference and the largest change of a gait's mean. Under ``vmap`` MJX's line search (a scan whose
``lax.cond`` becomes a select) computes every one of its iterations, used or not; native MuJoCo's stops
early. So where MJX gives the same rollouts at a lower cap, the iterations above it are work thrown away
(``docs/performance.md``, target 2). The first call of each cap includes its compilation on MJX.
"""

import argparse
import json
import sys
import time
from pathlib import Path

import mjx_hexapod  # noqa: F401  (CPU hang guard before jax)
import jax
import numpy as np

from mjx_hexapod.analysis import gaits_from_records
from mjx_hexapod.config import override
from mjx_hexapod.store import RunStore
from mjx_hexapod.task import HexapodTask


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("run", type=Path, help="a finished run folder (results.json with best_gaits)")
    p.add_argument("--ls", type=int, nargs="+", default=[8, 4], help="line-search caps; the first is the reference")
    p.add_argument("--backend", choices=("native", "mjx"), default="native")
    p.add_argument("--starts", type=int, default=8, help="perturbed starts a gait (8)")
    p.add_argument("--key", type=int, default=11)
    p.add_argument("--json", default=None)
    a = p.parse_args()
    store = RunStore.open(a.run)
    res = json.loads((a.run / "results.json").read_text())
    gaits = gaits_from_records(*(res["best_gaits"][g] for g in ("target_transfer", "target_scratch")))
    out, rows = {}, []
    for ls in a.ls:
        cfg = override(store.config, {"control.ls_iterations": ls})
        task = HexapodTask("rough", cfg.experiment.terrain_seed, cfg, a.backend)
        t0 = time.perf_counter()
        traj, f = task.trajectories(gaits, jax.random.key(a.key), samples=a.starts, perturb=True)
        out[ls] = (np.asarray(traj.body_pos), np.asarray(f.total), np.asarray(f.failures))
        row = {"ls_iterations": ls, "seconds": round(time.perf_counter() - t0, 1),
               "mean_fitness": float(out[ls][1].mean()), "failed": int(out[ls][2].sum()),
               "rollouts": int(out[ls][2].size)}
        ref = a.ls[0]
        if ls != ref:
            same = np.all(out[ls][0] == out[ref][0], axis=(-1, -2))
            row.update(same_rollouts=int(same.sum()), max_torso_diff_m=float(np.abs(out[ls][0] - out[ref][0]).max()),
                       max_gait_mean_change=float(np.abs(out[ls][1].mean(-1) - out[ref][1].mean(-1)).max()))
        rows.append(row)
        print(row, flush=True)
    if a.json:
        Path(a.json).write_text(json.dumps({"run": str(a.run), "backend": a.backend, "starts": a.starts,
                                            "key": a.key, "rows": rows}, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
