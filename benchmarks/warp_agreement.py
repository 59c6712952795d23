"""How closely each MJX implementation follows native MuJoCo: the tripod's torso path over a short walk.

    python benchmarks/warp_agreement.py --terrain flat --iterations 4 --ls-iterations 4
    python benchmarks/warp_agreement.py --terrain rough --iterations 8 --ls-iterations 4 --json out.json
    python benchmarks/warp_agreement.py --terrain rough --collision all      # every block a geom, no window

Prints, for ``jax`` and ``warp`` (``control.mjx_impl``), the largest distance between the implementation's
torso position and native MuJoCo's over the recorded frames, at the same solver iterations
(docs/performance.md, "MuJoCo Warp"). Needs the ``warp`` extra.
"""

import mjx_hexapod  # noqa: F401  (first: the CPU hang guard)

import argparse
import json

import jax
import numpy as np

from mjx_hexapod import config as C, gaits, rollout, task as T


def torso_paths(terrain: str, config, impls=("native", "jax", "warp")) -> dict:
    """The tripod's torso path ``[R, 3]`` from the keyframe on each of ``impls`` ("native", or an MJX
    implementation: ``control.mjx_impl``)."""
    chromosome = jax.tree.map(lambda x: np.asarray(x)[None], gaits.tripod_gait(config))
    offsets = np.zeros((1, 3), np.float32)
    paths = {}
    for impl in impls:
        c = config if impl == "native" else C.override(config, {"control.mjx_impl": impl})
        task = T.HexapodTask(terrain, 0, c, backend="native" if impl == "native" else "mjx")
        paths[impl] = np.asarray(task.rollout(chromosome, offsets).body_pos)[0]
    return paths


def agreement(terrain: str, iterations: int, ls_iterations: int, seconds: float, collision: str = "window") -> dict:
    cfg = C.override(C.DEFAULT, {"control.episode_time": seconds, "control.solver_iterations": iterations,
                                 "control.ls_iterations": ls_iterations, "terrain.mjx_collision": collision})
    paths = torso_paths(terrain, cfg)
    return {impl: float(np.abs(paths[impl] - paths["native"]).max()) for impl in ("jax", "warp")}


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--terrain", choices=("flat", "rough"), default="flat")
    p.add_argument("--iterations", type=int, default=4, help="Newton iterations (control.solver_iterations)")
    p.add_argument("--ls-iterations", type=int, default=4, help="line-search iterations")
    p.add_argument("--seconds", type=float, default=1.0, help="walking time (control.episode_time)")
    p.add_argument("--collision", choices=("window", "all"), default="window",
                   help="rough ground on MJX: the window's proxy blocks or every block (terrain.mjx_collision)")
    p.add_argument("--json", help="write the distances here")
    a = p.parse_args(argv)
    if not rollout.warp_available():
        p.error("warp-lang is not installed (pip install -e '.[warp]')")
    out = agreement(a.terrain, a.iterations, a.ls_iterations, a.seconds, a.collision)
    for impl, d in out.items():
        print(f"{a.terrain} ({a.collision}) {a.iterations}/{a.ls_iterations} {impl}: largest torso distance to "
              f"native {d:.2e} m")
    if a.json:
        with open(a.json, "w") as f:
            json.dump({"terrain": a.terrain, "iterations": a.iterations, "ls_iterations": a.ls_iterations,
                       "seconds": a.seconds, "collision": a.collision, "max_distance_m": out}, f, indent=1)


if __name__ == "__main__":
    main()
