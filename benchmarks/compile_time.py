"""What one run pays for compilation, by JAX's own timers: tracing, lowering to MLIR, XLA compilation and
reading the persistent cache, summed over the whole process of `experiments/transfer.py`.

    python benchmarks/compile_time.py --json OUT.json -- --preset smoke --backend mjx \
        --experiment.video false --no-progress --out DIR

Everything after ``--`` goes to `experiments/transfer.py`. Run it twice with the same cache folder
(``MJX_HEXAPOD_CACHE``) to see what a repeated run pays (target 5 of the speed issue); set
``MJX_HEXAPOD_EXPORT=0`` to see it without the kept traces (``mjx_hexapod/programs.py``). The timers
are JAX's monitoring events: a trace nested in another (a jitted function called while tracing) is
timed inside its caller too, so the trace total can exceed the time spent; XLA's event covers the
persistent cache's reads (also shown alone), so "paid" = tracing + lowering + XLA compile/read.
The programs that took longest to compile or read are listed by name (``--top``, JSON ``programs``):
a cache read is put down to the XLA event it happened in (JAX times the read inside it).

With the prefetch threads on (``MJX_HEXAPOD_PREFETCH=1``, ``Experiment.prefetch``) much of that is paid
beside the run rather than in its way, so the totals are also split by thread: "on the run's thread"
(events of the main thread) and "in other threads", and "waited" = what the run's thread paid itself
plus the time its calls stood waiting for a prefetch of their program to finish
(``mjx_hexapod.programs.prefetch_waits``): the compilation the run waited for (JSON ``waited_s``).

On MuJoCo Warp (``control.mjx_impl="warp"``) Warp's own module compilation is not in JAX's timers: its
module loads are timed apart (JSON ``warp_modules``), with the wall time of the preload that loads the
step's modules at once (``rollout.preload_warp``; ``MJX_HEXAPOD_WARP_PRELOAD=0``: none, each module
compiled when first used).
"""

import argparse
import json
import os
import sys
import threading
import time
from collections import defaultdict

import mjx_hexapod  # noqa: F401  (CPU hang guard before jax)
import jax

EVENTS = {
    "/jax/core/compile/jaxpr_trace_duration": "tracing",
    "/jax/core/compile/jaxpr_to_mlir_module_duration": "lowering",
    "/jax/core/compile/backend_compile_duration": "XLA compile/read",
    "/jax/compilation_cache/cache_retrieval_time_sec": "of which reads",
}


class ProgramTimes:
    """Per-program XLA times from JAX's monitoring events: each ``backend_compile_duration`` event (it
    names the program, ``fun_name``) with the cache read timed inside it, if there was one (the read's
    event, which names nothing, comes before its compile event ends)."""

    def __init__(self):
        self.rows, self._local = [], threading.local()  # a read and its compile happen on one thread

    def __call__(self, event, seconds, **kw):
        if event == "/jax/compilation_cache/cache_retrieval_time_sec":
            self._local.read = seconds
        elif event == "/jax/core/compile/backend_compile_duration":
            read = getattr(self._local, "read", None)
            self.rows.append({"program": str(kw.get("fun_name", "?")), "seconds": round(seconds, 4),
                              "read_s": None if read is None else round(read, 4)})
            self._local.read = None

    def largest(self, n):
        """The ``n`` programs that took longest, longest first."""
        return sorted(self.rows, key=lambda r: -r["seconds"])[:n]


class Totals:
    """Seconds, event counts and the largest event of each of :data:`EVENTS`, over all threads and over the
    run's own thread (the main one) alone: what the prefetch threads compile beside the run is in the first
    and not the second (the listener is called in the thread of the event)."""

    def __init__(self):
        self.seconds, self.events, self.largest = defaultdict(float), defaultdict(int), defaultdict(float)
        self.on_main = defaultdict(float)

    def __call__(self, event, seconds, **kw):
        if event in EVENTS:
            name = EVENTS[event]
            self.seconds[name] += seconds
            self.events[name] += 1
            self.largest[name] = max(self.largest[name], seconds)
            if threading.current_thread() is threading.main_thread():
                self.on_main[name] += seconds

    def paid(self, main_only: bool = False) -> float:
        """Tracing + lowering + XLA compilation (with the cache reads inside it)."""
        got = self.on_main if main_only else self.seconds
        return sum(got[n] for n in ("tracing", "lowering", "XLA compile/read"))


class WarpLoads:
    """MuJoCo Warp's module loads (``warp.Module.load`` where it did work: a module's kernels compiled by
    NVRTC or Clang, or read from Warp's kernel cache, then loaded; Warp calls it at every kernel launch,
    which mostly finds the module loaded): how many, how many compiled, seconds summed over the loads, and
    of those the ones inside ``rollout.preload_warp`` (which loads the step's modules several at once) and
    the rest (each when its first kernel ran, on whichever thread ran it: XLA's, for a Warp call)."""

    def __init__(self):
        self.rows, self._local, self.preloading = [], threading.local(), False

    def install(self) -> bool:
        try:
            from warp._src import context
        except ImportError:
            return False
        from mjx_hexapod import rollout

        load, compile_, preload = context.Module.load, context.Module._compile, rollout.preload_warp
        me = self

        def timed_load(module, *args, **kwargs):
            had = {id(e) for e in module.execs.values()}
            me._local.compiled, t0 = False, time.perf_counter()
            exec_ = load(module, *args, **kwargs)
            if me._local.compiled or id(exec_) not in had:
                me.rows.append({"module": module.name, "seconds": time.perf_counter() - t0,
                                "compiled": me._local.compiled, "preload": me.preloading})
            return exec_

        def noted_compile(module, *args, **kwargs):
            done = compile_(module, *args, **kwargs)
            me._local.compiled = me._local.compiled or bool(done)
            return done

        def noted_preload(*args, **kwargs):
            me.preloading = True
            try:
                return preload(*args, **kwargs)
            finally:
                me.preloading = False

        context.Module.load, context.Module._compile = timed_load, noted_compile
        rollout.preload_warp = noted_preload  # put_model calls it by its module's name
        return True

    def summary(self) -> dict:
        from mjx_hexapod import rollout

        r = self.rows
        total = lambda rows: round(sum(x["seconds"] for x in rows), 3)
        return {"modules": len(r), "compiled": sum(x["compiled"] for x in r), "seconds": total(r),
                "preload_s": total([x for x in r if x["preload"]]),
                "when_first_used_s": total([x for x in r if not x["preload"]]),
                "preload_wall_s": max(rollout.WARP_PRELOADED.values(), default=None),
                "largest": sorted(({"module": x["module"], "seconds": round(x["seconds"], 3),
                                    "compiled": x["compiled"]} for x in r), key=lambda x: -x["seconds"])[:5]}


def main(argv=None):
    argv = sys.argv[1:] if argv is None else argv
    if "--" not in argv:
        sys.exit("usage: compile_time.py [--json OUT] -- ARGS FOR experiments/transfer.py")
    cut = argv.index("--")
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--json", help="write the totals here")
    p.add_argument("--top", type=int, default=8, help="list this many of the longest XLA compiles or reads")
    a = p.parse_args(argv[:cut])
    if a.top < 0:
        sys.exit(f"--top must be 0 or more, not {a.top}")
    programs, totals = ProgramTimes(), Totals()
    for listener in (totals, programs):
        jax.monitoring.register_event_duration_secs_listener(listener)
    warp_loads = WarpLoads()
    warp_seen = warp_loads.install()
    from mjx_hexapod.cli import main as run

    t0 = time.time()
    rc = run(argv[cut + 1:], description="experiments/transfer.py")
    wall = time.time() - t0
    rows = {n: {"seconds": round(totals.seconds[n], 3), "events": totals.events[n],
                "largest_s": round(totals.largest[n], 3)} for n in EVENTS.values()}
    export = os.environ.get("MJX_HEXAPOD_EXPORT", "1")
    print(f"\nrun wall {wall:.1f} s (exit {rc}); MJX_HEXAPOD_EXPORT={export}, "
          f"cache {jax.config.jax_compilation_cache_dir}")
    for n, r in rows.items():
        print(f"  {n:16s} {r['seconds']:8.2f} s over {r['events']:5d} events (largest {r['largest_s']:.2f} s)")
    paid = totals.paid()
    print(f"  paid for compilation: {paid:.1f} s")
    from mjx_hexapod.programs import prefetch_waits

    main_paid = totals.paid(main_only=True)
    waits = prefetch_waits()
    waited = main_paid + waits["seconds"]
    print(f"    on the run's thread {main_paid:.1f} s, in other threads {paid - main_paid:.1f} s; the run's calls "
          f"waited {waits['seconds']:.1f} s for {waits['calls']} prefetches: waited for compilation {waited:.1f} s")
    warp = warp_loads.summary() if warp_seen and warp_loads.rows else None
    if warp:
        pre = warp["preload_wall_s"]
        print(f"  MuJoCo Warp: {warp['modules']} module loads ({warp['compiled']} compiled), {warp['seconds']:.1f} s "
              f"summed: {warp['preload_s']:.1f} s in the preload (its wall {'-' if pre is None else f'{pre:.1f}'} s), "
              f"{warp['when_first_used_s']:.1f} s when first used")
    top = programs.largest(a.top)
    if top:
        print(f"  longest XLA compiles or reads ({len(programs.rows)} programs):")
        for r in top:
            how = "compiled" if r["read_s"] is None else f"read from the cache in {r['read_s']:.2f} s"
            print(f"    {r['seconds']:7.2f} s  {r['program']}  ({how})")
    if a.json:
        with open(a.json, "w") as f:
            json.dump({"command": "python benchmarks/compile_time.py " + " ".join(argv), "wall_s": round(wall, 3),
                       "exit": rc, "export": export,
                       "device": str(jax.devices()[0]), "timers": rows, "paid_s": round(paid, 3),
                       "run_thread": {n: round(totals.on_main[n], 3) for n in EVENTS.values()},
                       "run_thread_paid_s": round(main_paid, 3), "prefetch_wait_s": round(waits["seconds"], 3),
                       "prefetch_waits": waits["calls"], "waited_s": round(waited, 3),
                       "programs": top, "warp_modules": warp}, f, indent=1)
    return rc


if __name__ == "__main__":
    sys.exit(main())
