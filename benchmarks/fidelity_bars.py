"""The fidelity issue's bars, read from run or study folders (no simulation).

    python benchmarks/fidelity_bars.py docs/data/gpu-study-full
    python benchmarks/fidelity_bars.py runs/quick-cpu --look second_look_validated.json

For every run (each condition of a study folder): the bars of "Done when" (median drop at most 5% and
worst at most 15% on the other backend and with the converged solver, no best gait failing there, at most
10% of the unseen-terrain rollouts failing) on the best gaits' re-evaluations, per group (source, target
with and without transfer), and whether each is met. ``--look`` reads a post-hoc look
(``benchmarks/fidelity.py --json``) kept beside ``results.json`` instead of the run's own check. The bar
"transfer keeps at least 90% on flat ground" needs simulation: ``benchmarks/transfer_keep.py``.
"""

import argparse
import json
import sys
from pathlib import Path

from mjx_hexapod.analysis import FIDELITY_GROUPS, fidelity_bars
from mjx_hexapod.study import finished_runs, load_results


def bars_markdown(label: str, rows: list, source: str) -> list:
    """A table of :func:`fidelity_bars`' ``rows`` for one run."""
    lines = [f"## {label} ({source})", "", "| bar | " + " | ".join(FIDELITY_GROUPS) + " | met |",
             "|---|" + "---|" * (len(FIDELITY_GROUPS) + 1)]
    for bar, values, met in rows:
        lines.append(f"| {bar} | " + " | ".join(values.get(g, "-") for g in FIDELITY_GROUPS) + " | "
                     + {True: "yes", False: "no", None: "-"}[met] + " |")
    return lines + [""]


def main():
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("folders", nargs="+", type=Path, help="run folders or study folders")
    p.add_argument("--look", default=None, help="a post-hoc look's file name (second_look*.json) instead of "
                   "the run's own fidelity check")
    p.add_argument("--json", type=Path, default=None, help="also write {run: [[bar, values, met], ...]} here")
    a = p.parse_args()
    out = {}
    try:
        runs = load_results(a.folders)
    except (FileNotFoundError, ValueError) as err:  # not a run or study folder; two runs of one label
        sys.exit(f"error: {err}")
    for f in a.folders:
        if not finished_runs(f):
            print(f"## {f}: no finished run (its study.json names no condition folder with a results.json)\n")
    for label, res in runs.items():
        if a.look:
            look = res.get("_posthoc_looks", {}).get(a.look)
            if look is None:
                print(f"## {label}: no {a.look}\n")
                continue
            fid, source = look["fidelity"], a.look
        else:
            fid, source = res.get("fidelity"), "the run's own check"
        if not fid:
            print(f"## {label}: no fidelity check\n")
            continue
        rows = fidelity_bars(fid)
        print("\n".join(bars_markdown(label, rows, source)), flush=True)
        out[label] = [list(r) for r in rows]
    if a.json:
        a.json.write_text(json.dumps(out, indent=1))


if __name__ == "__main__":
    main()
