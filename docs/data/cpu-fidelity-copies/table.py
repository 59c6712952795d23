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

# The paper-sized studies' final gaits, looked at natively on this CPU at one start a gait (the run's own
# check; the kept post-hoc look) and at 8: docs/data/gpu-study-h100/default (20 seeds, today's defaults, MuJoCo
# Warp on one H100; paper/) and docs/data/gpu-study-full/iter4_torque1.0 (20 seeds, the defaults of 2026-12-22:
# 8 line-search iterations, the JAX implementation; paper-iter4/)
STUDIES = [(HERE.parent / "gpu-study-h100" / "default", "paper", "MJX on Warp"),
           (HERE.parent / "gpu-study-full" / "iter4_torque1.0", "paper-iter4", "MJX, JAX implementation")]
for study, folder, impl in STUDIES:
    looks = [(f"the run's own check ({impl}; native the other backend)", study / "results.json", 1),
             ("post-hoc, native, `--seed 2024` (`second_look_native.json`)", study / "second_look_native.json", 1),
             ("post-hoc, native, `--copies 8 --seed 2024`", HERE / folder / "c8_2024.json", 8),
             ("post-hoc, native, `--copies 8 --seed 2025`", HERE / folder / "c8_2025.json", 8)]
    print()
    print(f"| `{study.parent.name}/{study.name}`, 20 seeds | starts a gait | transfer: median drop, other backend / "
          "converged | scratch: the same | worst drop, final target gaits | gaits with a failed rollout (of 40 gaits "
          "x 2 looks) | source: worst drop |")
    print("|---|---:|---|---|---:|---:|---:|")
    for name, path, copies in looks:
        print(f"| {name} | {copies} | {cells(path)} |")

# The fresh paper-sized runs at the 8-start default (5 seeds, MuJoCo Warp, 2026-12-25: one H200, fiftieth session;
# one H100, fifty-first): each run's own check (MJX on Warp; native the other backend) and two post-hoc looks
# natively on this CPU (MJX by the JAX implementation the other backend there), docs/data/warp/*-whole-runs/defaults/
for card in ("h200", "h100"):
    fresh = HERE.parent / "warp" / f"{card}-whole-runs" / "defaults"
    print()
    print(f"| `warp/{card}-whole-runs/defaults`, 5 seeds | starts a gait | transfer: median drop, other backend / "
          "converged | scratch: the same | worst drop, final target gaits | gaits with a failed rollout (of 10 gaits "
          "x 2 looks) | source: worst drop |")
    print("|---|---:|---|---|---:|---:|---:|")
    for name, path in [("the run's own check (MJX on Warp; native the other backend)", fresh / "run" / "results.json"),
                       ("post-hoc, native, `--copies 8 --seed 2024`", fresh / "c8_2024.json"),
                       ("post-hoc, native, `--copies 8 --seed 2025`", fresh / "c8_2025.json")]:
        print(f"| {name} | 8 | {cells(path)} |")
