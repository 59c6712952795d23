"""How far the final best fitness of two of these 13 runs lies apart (on a GPU no two repeat bit for bit):
the mean absolute difference over their 5 source, 5 transfer and 5 scratch runs, per pair, its median and
maximum over the pairs of runs without the prefetch threads, with and without, and with.

    python docs/data/warp/h100-second-looks/compile/spread.py"""
import itertools
import json
import statistics
from pathlib import Path

import numpy as np

runs = {}
for f in sorted(Path(__file__).parent.glob("call*_warp_compile_*_results.json")):
    best = json.loads(f.read_text())["best"]
    runs[f.name] = np.concatenate([np.asarray(best[g])[:, -1] for g in ("source", "target_transfer", "target_scratch")])
off = [k for k in runs if "prefetch" not in k]
on = [k for k in runs if "prefetch" in k]
for label, pairs in (("threads off - off", list(itertools.combinations(off, 2))),
                     ("threads on - off", [(a, b) for a in on for b in off]),
                     ("threads on - on", list(itertools.combinations(on, 2)))):
    d = [float(np.abs(runs[a] - runs[b]).mean()) for a, b in pairs]
    print(f"{label}: {len(pairs)} pairs, median {statistics.median(d):.4f}, max {max(d):.4f}")
