"""The table of docs/design.md, "The check's looks on 8 starts a gait", from the JSON files here:
python docs/data/cpu-fidelity-copies/table.py"""
import json
from pathlib import Path

HERE = Path(__file__).parent
LOOKS = [("t0", "the run's own check (its key)", "t0/results.json", 1),
         ("t0", "`--seed 2024`", "t0_c1.json", 1),
         ("t0", "`--copies 8 --seed 2024`", "t0_c8.json", 8),
         ("t0", "`--copies 8 --seed 2025`", "t0_c8b.json", 8),
         ("t0", "the run's own check at the new default", "n0/results.json", 8),
         ("t1", "the run's own check (its key)", "t1/results.json", 1),
         ("t1", "`--seed 2024`", "t1_c1.json", 1),
         ("t1", "`--copies 8 --seed 2024`", "t1_c8.json", 8),
         ("t1", "`--copies 8 --seed 2025`", "t1_c8b.json", 8),
         ("t1", "the run's own check at the new default", "n1/results.json", 8)]
FINAL, LOOKED = ("target_transfer", "target_scratch"), ("other_backend", "converged")


def cells(path: Path) -> str:
    """The medians of the two final groups, the worst drop, the gait-looks with a failed rollout and the
    source's worst drop, of the other-backend and converged looks in the fidelity record at ``path``."""
    f = json.loads(path.read_text())["fidelity"]
    med = lambda g: " / ".join(f"{100 * f[g][k]['median_drop']:+.1f}%" for k in LOOKED)
    worst = max(f[g][k]["worst_drop"] for g in FINAL for k in LOOKED)
    fails = sum(f[g][k]["failed_gaits"] for g in FINAL for k in LOOKED)
    source = max(f["source"][k]["worst_drop"] for k in LOOKED)
    return f"{med('target_transfer')} | {med('target_scratch')} | {100 * worst:+.1f}% | {fails} | {100 * source:+.1f}%"


print("| run | look | starts a gait | transfer: median drop, other backend / converged | scratch: the same "
      "| worst drop, final target gaits | gaits with a failed rollout (of 6 gaits x 2 looks) | source: worst drop |")
print("|---|---|---:|---|---|---:|---:|---:|")
for run, name, path, copies in LOOKS:
    if not (HERE / path).exists():
        continue
    print(f"| {run} | {name} | {copies} | {cells(HERE / path)} |")

# The paper-sized study's final gaits (docs/data/gpu-study-h100/default: 20 seeds, MuJoCo Warp on one H100),
# looked at natively on this CPU at one start a gait (its own check; the kept post-hoc look) and at 8.
STUDY = HERE.parent / "gpu-study-h100" / "default"
PAPER = [("the run's own check (MJX on Warp; native the other backend)", STUDY / "results.json", 1),
         ("post-hoc, native, `--seed 2024` (`second_look_native.json`)", STUDY / "second_look_native.json", 1),
         ("post-hoc, native, `--copies 8 --seed 2024`", HERE / "paper" / "c8_2024.json", 8),
         ("post-hoc, native, `--copies 8 --seed 2025`", HERE / "paper" / "c8_2025.json", 8)]
print()
print("| `gpu-study-h100/default`, 20 seeds | starts a gait | transfer: median drop, other backend / converged "
      "| scratch: the same | worst drop, final target gaits | gaits with a failed rollout (of 40 gaits x 2 looks) "
      "| source: worst drop |")
print("|---|---:|---|---|---:|---:|---:|")
for name, path, copies in PAPER:
    print(f"| {name} | {copies} | {cells(path)} |")
