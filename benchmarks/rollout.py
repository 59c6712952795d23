"""Rollout throughput of both backends: physics steps per second, flat and rough terrain, batch sweeps.

    python benchmarks/rollout.py --batches 16 64 --native-batches 16 64                    # a CPU
    python benchmarks/rollout.py --batches 1024 4096 16384 32768 --native-batches 1024      # a GPU
    python benchmarks/rollout.py --batches 4096 --collision window all --profile            # window vs every block

Each row: a warm-up call (compile, reported as ``first call s``), then the
median of ``--repeats`` timed calls with ``block_until_ready``. Failed
rollouts are counted and left out of the throughput (a diverged native
rollout stops working and would inflate it). ``--set section.field=value``
changes the physics (e.g. ``--set control.solver_iterations=1``) to compare
settings in one command. ``--profile`` times the parts of one MJX physics
step (kinematics, collision, constraint solve, rest) on a batch. Prints a
Markdown table and, with ``--json``, writes the rows; each row has a digest
of its fitness array (``fitness_sha``) and its mean, so settings that must not
change the numbers (``XLA_FLAGS``, printed) can be compared bit for bit where
a process's numbers repeat (on this CPU; not on an H100, where the same
settings gave other digests from one process to the next:
docs/performance.md, target 2). On MuJoCo Warp (``--set
control.mjx_impl='"warp"'``) a row also says how many CUDA graphs Warp
captured in the first call and in the timed ones, under the graph mode
``MJX_HEXAPOD_WARP_GRAPH`` names (``mjx_hexapod.rollout.WARP_GRAPH_MODES``).
"""

import argparse
import hashlib
import json
import os
import sys
import time

import mjx_hexapod  # noqa: F401  (CPU hang guard before jax)
import jax
import jax.numpy as jnp
import numpy as np

from mjx_hexapod import operators, rollout
from mjx_hexapod.config import DEFAULT, override
from mjx_hexapod.genome import Chromosome
from mjx_hexapod.task import HexapodTask, resolve_mjx_impl


class WarpCaptures:
    """How many CUDA graphs MJX's Warp binding captured (each ``warp.ScopedCapture`` entered, in the graph modes
    that capture, ``rollout.WARP_GRAPH_MODES``; a replayed graph is not counted), by patching that class.
    A step that captures again at every call instead of replaying its graph shows as captures in the timed
    calls; on a CPU nothing is captured."""

    def __init__(self):
        self.count, self.installed = 0, False

    def install(self) -> bool:
        if not self.installed and rollout.warp_available():
            import warp

            outer, base = self, warp.ScopedCapture

            class Counting(base):
                def __enter__(self):
                    outer.count += 1
                    return super().__enter__()

            warp.ScopedCapture = Counting  # MJX's binding looks it up at each capture (warp._src.jax.ffi)
            self.installed = True
        return self.installed


WARP_CAPTURES = WarpCaptures()


def warp_graph_name(mx) -> str:
    """The CUDA graph mode a Warp model runs its step with, by its name in ``rollout.WARP_GRAPH_MODES``."""
    import warp

    return warp.JaxCallableGraphMode(int(mx.opt._impl.graph_mode)).name.lower()


def population(batch, config):
    pop = operators.init_population(jax.random.key(batch), config, n=min(batch, 4096))
    reps = -(-batch // pop.length.shape[0])
    return jax.tree.map(lambda x: jnp.concatenate([x] * reps)[:batch], pop)


def bench(backend, terrain_name, batch, config, repeats):
    task = HexapodTask(terrain_name, 0, config, backend)
    chrom = population(batch, config)
    off = jnp.zeros((batch, 3), jnp.float32)
    fn = jax.jit(lambda t, c, o: t.rollout(c, o)) if backend == "mjx" else (lambda t, c, o: t.rollout(c, o))
    run = lambda: jax.block_until_ready(fn(task, chrom, off))
    warp = backend == "mjx" and config.control.mjx_impl == "warp" and WARP_CAPTURES.install()
    c0 = WARP_CAPTURES.count
    t0 = time.perf_counter()
    traj = run()
    first = time.perf_counter() - t0
    c1 = WARP_CAPTURES.count
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        traj = run()
        times.append(time.perf_counter() - t0)
    # Warp's CUDA graphs, under the graph mode the model was made with (rollout.warp_graph_mode)
    graphs = {"warp_graph_mode": warp_graph_name(task.mx), "warp_captures_first_call": c1 - c0,
              "warp_captures_timed_calls": WARP_CAPTURES.count - c1} if warp else {}
    from mjx_hexapod.fitness import fitness

    f = fitness(jax.tree.map(np.asarray, traj), config, task.area_half_width, task.launch_height)
    bad = int(np.sum(np.asarray(f.failures)))
    med = float(np.median(times))
    total = np.asarray(f.total, np.float32)
    # what the rollouts computed, to compare settings that must not change it (XLA flags) bit for bit
    digest = hashlib.sha256(np.ascontiguousarray(total).tobytes()).hexdigest()[:16]
    return {"fitness_sha": digest, "fitness_mean": float(total.astype(np.float64).mean()), "backend": backend,
            "terrain": terrain_name, "collision": config.terrain.mjx_collision, "batch": batch,
            "steps": config.total_steps, "first_call_s": round(first, 2), "median_s": round(med, 4),
            "steps_per_s": (batch - bad) * config.total_steps / med, "failed": bad,
            "solver_iterations": config.control.solver_iterations, "ls_iterations": config.control.ls_iterations,
            "timestep": config.control.timestep, **graphs}


def profile(terrain_name, batch, config, repeats=5):
    """Time the parts of one MJX step on ``batch`` states after a short settle: returns ms per part."""
    task = HexapodTask(terrain_name, 0, config, "mjx")
    mx, ground = task.mx, task.ground
    qpos = jnp.broadcast_to(task.qpos0, (batch, task.qpos0.shape[0]))
    from mujoco import mjx

    d = jax.vmap(lambda q: mjx.make_data(mx).replace(qpos=q))(qpos)
    if ground.table is not None:
        d = jax.vmap(lambda x: mjx.kinematics(mx, x))(d)
    # the JAX implementation's parts (the profile reads its modules): placing the proxies changes the model only
    place = (lambda x: rollout._place_proxies(mx, ground, x, config)[0]) if ground.table is not None else (lambda x: mx)
    step = jax.jit(jax.vmap(lambda x: mjx.step(place(x), x)))
    with rollout.matmul_precision(config):  # the parts are traced (and jitted) below, at their first call
        return _profile_parts(d, step, place, repeats)


def _profile_parts(d, step, place, repeats):
    from mujoco.mjx._src import collision_driver, constraint, forward, smooth, solver

    for _ in range(50):
        d = step(d)
    parts = {
        "place proxies": jax.jit(jax.vmap(lambda x: place(x).geom_pos)),
        "kinematics+com": jax.jit(jax.vmap(lambda x: smooth.com_pos(place(x), smooth.kinematics(place(x), x)))),
        "collision": jax.jit(jax.vmap(lambda x: collision_driver.collision(place(x), smooth.kinematics(place(x), x)))),
        "forward (no solve)": jax.jit(jax.vmap(lambda x: forward.fwd_acceleration(place(x), forward.fwd_velocity(
            place(x), forward.fwd_position(place(x), x))))),
        "constraint + solve": jax.jit(jax.vmap(lambda x: solver.solve(place(x), constraint.make_constraint(
            place(x), forward.fwd_acceleration(place(x), forward.fwd_velocity(place(x), forward.fwd_position(place(x), x))))))),
        "whole step": step,
    }
    out = {}
    for name, fn in parts.items():
        jax.block_until_ready(fn(d))
        times = []
        for _ in range(repeats):
            t0 = time.perf_counter()
            jax.block_until_ready(fn(d))
            times.append(time.perf_counter() - t0)
        out[name] = 1e3 * float(np.median(times))
    return out


def parse_sets(items):
    out = {}
    for item in items or []:
        k, _, v = item.partition("=")
        out[k] = json.loads(v)
    return out


def main():
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--batches", type=int, nargs="*", default=[16, 64], help="MJX batch sizes")
    p.add_argument("--native-batches", type=int, nargs="*", default=[16, 64], help="native batch sizes")
    p.add_argument("--terrains", nargs="*", default=["flat", "rough"])
    p.add_argument("--collision", nargs="*", default=["window"], help="rough terrain on MJX: window and/or all")
    p.add_argument("--episode-time", type=float, default=1.0, help="seconds of walking per rollout")
    p.add_argument("--set", nargs="*", default=[], metavar="FIELD=VALUE", help="config overrides (JSON values)")
    p.add_argument("--repeats", type=int, default=3)
    p.add_argument("--profile", action="store_true", help="also time the parts of one MJX step")
    p.add_argument("--json", default=None, help="also write the rows to this file")
    a = p.parse_args()
    base = override(DEFAULT, {"control.episode_time": a.episode_time, "control.settle_time": 0.2, **parse_sets(a.set)})
    base = resolve_mjx_impl(base)  # control.mjx_impl "auto": the implementation it picks here, as a run does
    if a.profile and base.control.mjx_impl != "jax":
        p.error(f"--profile times the parts of the JAX implementation's step; control.mjx_impl="
                f"{base.control.mjx_impl!r} runs its step as one call (allowed with --profile: 'jax')")
    rows = []
    print(f"device: {jax.devices()[0]}; settings: {parse_sets(a.set) or 'defaults'}; "
          f"XLA_FLAGS: {os.environ.get('XLA_FLAGS', '')!r}", flush=True)
    print("| backend | terrain | collision | batch | steps/s | median s | first call s | failed | fitness sha |",
          flush=True)
    print("|---|---|---|---:|---:|---:|---:|---:|---|", flush=True)
    for terrain_name in a.terrains:
        kinds = a.collision if terrain_name == "rough" else ["-"]
        for kind in kinds:
            cfg = base if kind == "-" else override(base, {"terrain.mjx_collision": kind})
            for backend, batches in (("native", a.native_batches if kind in ("-", kinds[0]) else []),
                                     ("mjx", a.batches)):
                for b in batches:
                    r = bench(backend, terrain_name, b, cfg, a.repeats)
                    rows.append(r)
                    print(f"| {backend} | {terrain_name} | {kind if backend == 'mjx' else 'full'} | {b} | "
                          f"{r['steps_per_s']:,.0f} | {r['median_s']} | {r['first_call_s']} | {r['failed']} | "
                          f"{r['fitness_sha']} |", flush=True)
                    if "warp_graph_mode" in r:
                        print(f"  Warp graph mode {r['warp_graph_mode']}: graphs captured in the first call "
                              f"{r['warp_captures_first_call']}, in the {a.repeats} timed calls "
                              f"{r['warp_captures_timed_calls']}", flush=True)
                    if a.json:
                        with open(a.json, "w") as fh:
                            json.dump(rows, fh, indent=1)
            if a.profile and a.batches:
                prof = profile(terrain_name, a.batches[0], cfg)
                rows.append({"profile": terrain_name, "collision": kind, "batch": a.batches[0], "ms": prof})
                print(f"profile {terrain_name}/{kind} batch {a.batches[0]}: " +
                      ", ".join(f"{k} {v:.2f} ms" for k, v in prof.items()), flush=True)
    if a.json:
        with open(a.json, "w") as fh:
            json.dump(rows, fh, indent=1)
    return 0


if __name__ == "__main__":
    sys.exit(main())
