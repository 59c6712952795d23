"""The runs axis sharded over 4 forced CPU devices gives the same runs as one device; layering of the modules."""

import json
import os
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

from conftest import free_port, load_benchmark

ROOT = Path(__file__).resolve().parents[1]


def _env(env_extra=None) -> dict:
    return dict(os.environ, PYTHONPATH=str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", ""), **(env_extra or {}))


def toy_flags(devices: int) -> str:
    """The suite's XLA flags (backend optimisations off, conftest.py: the MGG toy compiles in 3 s instead of
    15 s a program on one core) with ``devices`` CPU devices."""
    return f"{os.environ.get('XLA_FLAGS', '')} --xla_force_host_platform_device_count={devices}"


def run_python(code: str, env_extra=None, timeout=600):
    return subprocess.run([sys.executable, "-c", textwrap.dedent(code)], capture_output=True, text=True,
                          env=_env(env_extra), cwd=ROOT, timeout=timeout)


# 8 runs of MGG on a known function of the genes (no simulator): angles near 0.3 rad are best
TOY_RUNS = """
import mjx_hexapod
import jax, jax.numpy as jnp, numpy as np
from mjx_hexapod import evolution, parallel, pipeline
from mjx_hexapod.config import override
from mjx_hexapod.fitness import Fitness
cfg = override(mjx_hexapod.DEFAULT, {"experiment.seeds": 2, "experiment.source_trials": 4, "mgg.families": 2})

def evaluate(c, key):
    m = c.mask[..., None]
    err = jnp.sum(jnp.where(m, (c.postures - 0.3) ** 2, 0.0), (-1, -2)) / jnp.sum(m, (-1, -2))
    z = jnp.zeros_like(err, jnp.int32)
    return Fitness(-err, -err, -err, -err, z, z, z, z)

keys = pipeline.source_keys(cfg)  # 8 runs
params = evolution.make_strategy(cfg).default_params
block = jax.jit(lambda s, p: evolution.run_block(s, evaluate, p, 6, cfg))
"""

SHARDED = TOY_RUNS + """
assert len(jax.devices()) == 4, jax.devices()
state = evolution.init_runs(keys, evaluate, cfg)
one, st1 = block(state, params)
mesh = parallel.runs_mesh(8)
assert mesh is not None and mesh.devices.size == 4
sharded = parallel.shard_runs(state, mesh)
assert len(sharded.mgg.fitness.sharding.device_set) == 4
four, st4 = block(sharded, parallel.replicate(params, mesh))
assert len(four.mgg.fitness.sharding.device_set) == 4  # the program ran on all four devices
np.testing.assert_array_equal(np.asarray(one.mgg.population.postures), np.asarray(four.mgg.population.postures))
np.testing.assert_array_equal(np.asarray(one.mgg.fitness), np.asarray(four.mgg.fitness))
np.testing.assert_array_equal(np.asarray(st1.best), np.asarray(st4.best))
assert parallel.runs_mesh(6).devices.size == 3 and parallel.runs_mesh(7) is None
print("SHARDED OK")
"""


def test_runs_sharded_over_four_devices_equal_one_device():
    p = run_python(SHARDED, {"XLA_FLAGS": toy_flags(4), "JAX_PLATFORMS": "cpu"})
    assert p.returncode == 0 and "SHARDED OK" in p.stdout, p.stderr[-3000:]


LAYERING = """
import sys
sys.modules["mujoco"] = None  # MuJoCo unavailable: importing it raises ImportError
import mjx_hexapod.mgg
from mjx_hexapod.mgg import MGG, gaussian_variation
import jax, jax.numpy as jnp
s = MGG(population_size=4, num_offspring=2, variation=gaussian_variation(0.1))
st = s.init(None, jnp.zeros((4, 3)), jnp.zeros(4), s.default_params)
loaded = sorted(m for m in sys.modules if m.startswith("mjx_hexapod"))
assert loaded == ["mjx_hexapod", "mjx_hexapod._gl", "mjx_hexapod._xla_guard", "mjx_hexapod.mgg"], loaded
assert not any(m.startswith("mujoco") and sys.modules[m] is not None for m in sys.modules)
print("LAYERING OK")
"""


def test_optimiser_imports_nothing_from_the_simulator():
    p = run_python(LAYERING)
    assert p.returncode == 0 and "LAYERING OK" in p.stdout, p.stderr[-3000:]


def test_package_import_needs_no_gl_and_touches_no_renderer():
    """A GPU server without EGL: MUJOCO_GL=egl with no libEGL made version 0.1's import fail inside mujoco.
    Importing the package and building a task must not load any OpenGL module."""
    code = """
    import sys
    import mjx_hexapod as mh
    from mjx_hexapod.task import HexapodTask
    t = HexapodTask("flat", 0, mh.DEFAULT, "native")
    gl = sorted(m for m in sys.modules if m.startswith(("OpenGL", "mujoco.egl", "mujoco.osmesa", "glfw")))
    assert not gl, gl
    print("NO GL OK")
    """
    p = run_python(code, {"MUJOCO_GL": "disable"})
    assert p.returncode == 0 and "NO GL OK" in p.stdout, p.stderr[-3000:]


CACHE = """
import os
from mjx_hexapod import pipeline
import jax, jax.numpy as jnp
assert pipeline.enable_compilation_cache() == os.environ["MJX_HEXAPOD_CACHE"]
print(float(jax.jit(lambda x: jnp.sin(x) * 2 + 1)(jnp.float32(0.5))))
"""


def test_a_stored_programs_key_depends_on_values_not_on_shared_objects():
    """A config read back from a checkpoint holds equal values in fresh objects (a string ``"mjx"`` not the
    one the code interned); the usual pickle writes a shared object once and a back-reference, so such a
    tree pickled to other bytes and a resumed run traced its evaluation again. The key must not see it."""
    import pickle

    import jax
    import numpy as np

    from mjx_hexapod.programs import StoredProgram

    name = "mjx"
    fresh = "".join(["m", "jx"])
    assert fresh == name and fresh is not name
    # a dict's keys are its tree's static data: the same string twice, or two equal strings
    tree = lambda a, b, n=3: jax.tree.flatten(({a: np.zeros(n)}, {b: np.zeros(n)}))
    shared, copied, other = tree(name, name), tree(name, fresh), tree(name, "native")
    assert pickle.dumps(shared[1]) != pickle.dumps(copied[1])  # what the key was taken from before
    prog = StoredProgram(lambda a, b: a, "test_key")
    key = lambda flat: prog.key(flat[1], flat[0])
    assert key(shared) == key(copied)
    assert key(shared) != key(other)  # a different value is a different program
    assert key(shared) != key(tree(name, name, 4))  # and so is a shape
    static = lambda s: StoredProgram(lambda a, b: a, "test_key", static=(name, s)).key(shared[1], shared[0])
    assert static(name) == static(fresh) and static(name) != static("native")


def test_the_compilation_cache_keeps_small_programs_too(tmp_path):
    """A run compiles hundreds of small programs (eager ops, keys) beside its big ones; a repeated run only
    skips compiling them if they are cached, however fast they compiled (measured: docs/performance.md)."""
    folder = tmp_path / "cache"
    p = run_python(CACHE, {"MJX_HEXAPOD_CACHE": str(folder)})
    assert p.returncode == 0, p.stderr[-3000:]
    assert folder.is_dir() and any(folder.iterdir()), "a program that compiles in milliseconds was not cached"


WARP_CACHE = """
import os
from mjx_hexapod import pipeline, rollout
folder = pipeline.enable_compilation_cache()
wp = rollout.mjx.warp.warp
wp.init()
print("WARP", os.path.relpath(wp.config.kernel_cache_dir, folder))
"""


def test_warp_kernels_kept_in_the_compilation_cache_folder(tmp_path):
    """MuJoCo Warp's kernel cache is the package cache folder's ``warp/`` (one folder to keep or copy),
    unless ``WARP_CACHE_PATH`` names another."""
    from mjx_hexapod import rollout

    if not rollout.warp_available():
        pytest.skip("warp-lang is not installed (pip install 'mjx_hexapod[warp]')")
    import warp

    p = run_python(WARP_CACHE, {"MJX_HEXAPOD_CACHE": str(tmp_path / "cache")})
    assert p.returncode == 0, p.stderr[-3000:]
    assert p.stdout.split("WARP ", 1)[1].split()[0] == os.path.join("warp", warp.config.version)
    own, other = tmp_path / "own", tmp_path / "other-cache"
    p = run_python(WARP_CACHE, {"MJX_HEXAPOD_CACHE": str(other), "WARP_CACHE_PATH": str(own)})
    assert p.returncode == 0, p.stderr[-3000:]
    assert (own / warp.config.version).is_dir() and not (other / "warp").exists()


STORED = """
import json, os, sys
from mjx_hexapod import pipeline
import jax, jax.numpy as jnp, numpy as np
import mjx_hexapod as mh
from mjx_hexapod import genome, programs
from mjx_hexapod.config import override
from mjx_hexapod.programs import StoredProgram
from mjx_hexapod.task import HexapodTask

pipeline.enable_compilation_cache()
cfg = override(mh.DEFAULT, {"control.episode_time": 0.3, "control.settle_time": 0.1, "fitness.samples": 1})
first_process = os.environ["STORED_PROCESS"] == "first"
traced = []

def evaluate(task, pop, key):
    traced.append(1)  # runs only while the program is traced
    return task.evaluate(pop, key).total

pop = genome.stack([mh.tripod_gait(cfg), mh.tripod_gait(cfg, swing_deg=30.0)])
key = jax.random.key(3)
mjx_only = lambda task, *a: task.backend == "mjx"
rough = lambda seed: HexapodTask("rough", seed, cfg, "mjx")
prog = StoredProgram(evaluate, "test_evaluate", static=cfg, when=mjx_only)
got = np.asarray(prog(rough(0), pop, key))
# another terrain seed is the same program (the blocks are arguments, not constants): no second export
other = np.asarray(prog(rough(5), pop, key))
n_traced = len(traced)
native = StoredProgram(evaluate, "test_evaluate", static=cfg, when=mjx_only)
native(HexapodTask("flat", 0, cfg, "native"), pop, key)
host_traces = []

def host(x):  # a host callback cannot be exported: marked once, then jitted without another try
    host_traces.append(1)
    return jax.pure_callback(lambda v: np.asarray(v) * 2, jax.ShapeDtypeStruct(x.shape, x.dtype), x)

callback = StoredProgram(host, "test_callback")
doubled = np.asarray(callback(jnp.arange(3.0))).tolist()
result = dict(got=got.tolist(), other=other.tolist(), traced=n_traced, stats=prog.stats, native=native.stats,
              callback=callback.stats, doubled=doubled, host_traces=len(host_traces),
              files=sorted(os.listdir(programs.folder())))
# prefetch: arguments given as shapes (the population and key not yet made), in another thread
specs = jax.tree.map(lambda a: jax.ShapeDtypeStruct(a.shape, a.dtype, weak_type=jax.typeof(a).weak_type), (pop, key))
xla = []  # XLA compilations and cache reads in this thread (the listener runs in the thread of the event)
import threading
main = threading.get_ident()
jax.monitoring.register_event_duration_secs_listener(
    lambda e, s, **kw: xla.append(e) if e.startswith(("/jax/core/compile/backend", "/jax/compilation_cache/cache_r"))
    and threading.get_ident() == main else None)
def prefetched_call(program, started=None):
    # program prefetched in another thread, then called: its result, stats, the call's XLA events and its
    # wait for the prefetch; with an Event `started` (set while the prefetch traces) called while it runs
    box = {}
    thread = threading.Thread(target=lambda: box.update(ok=program.prefetch(rough(0), *specs)))
    thread.start()
    started.wait() if started is not None else thread.join()
    del xla[:]
    before = programs.prefetch_waits()
    got = np.asarray(program(rough(0), pop, key)).tolist()
    after = programs.prefetch_waits()
    thread.join()
    return dict(ok=box["ok"], got=got, stats=dict(program.stats), xla_in_call=len(xla),
                waits=after["calls"] - before["calls"], waited_s=after["seconds"] - before["seconds"])

result["prefetch"] = prefetched_call(StoredProgram(evaluate, "test_evaluate", static=cfg, when=mjx_only))

if first_process:  # the reference: plain jax.jit
    result["ref"] = np.asarray(jax.jit(evaluate)(rough(0), pop, key)).tolist()
    # a program not stored yet (a first run's) is traced, stored and compiled by the prefetch; here its
    # call comes while the prefetch is still tracing (slowly), waits for it and is timed waiting
    tracing = threading.Event()

    def slow_to_trace(task, pop, key):
        tracing.set()
        import time; time.sleep(0.5)
        return evaluate(task, pop, key)

    result["unstored"] = prefetched_call(StoredProgram(slow_to_trace, "test_first_prefetched", static=cfg,
                                                       when=mjx_only), started=tracing)
    for f in set(os.listdir(programs.folder())) - set(result["files"]):  # the second process sees the first's store
        os.remove(programs.folder() / f)
    # a native task's (when says no): left to the call
    result["refused"] = StoredProgram(evaluate, "test_evaluate", static=cfg, when=mjx_only).prefetch(
        HexapodTask("flat", 0, cfg, "native"), *specs)
else:
    # MJX_HEXAPOD_EXPORT=0 (read at each call) turns the store off: plain jax.jit, nothing written
    os.environ["MJX_HEXAPOD_EXPORT"] = "0"
    off = StoredProgram(evaluate, "test_evaluate", static=cfg, when=mjx_only)
    result["off"] = dict(got=np.asarray(off(rough(0), pop, key)).tolist(), stats=off.stats,
                         folder=programs.folder())
    # with the store off the prefetch compiles jax.jit's own program, which the call then finds
    result["off_prefetched"] = prefetched_call(StoredProgram(evaluate, "test_evaluate", static=cfg, when=mjx_only))
    # a corrupt file is exported again, not run
    os.environ["MJX_HEXAPOD_EXPORT"] = "1"
    stored = [f for f in os.listdir(programs.folder()) if f.endswith(".pkl")]
    (programs.folder() / stored[0]).write_bytes(b"not a program")
    again = StoredProgram(evaluate, "test_evaluate", static=cfg, when=mjx_only)
    result["again"] = dict(got=np.asarray(again(rough(0), pop, key)).tolist(), stats=again.stats,
                           files=sorted(os.listdir(programs.folder())))
print("RESULT " + json.dumps(result))
"""


def test_stored_programs_are_kept_between_processes_and_give_the_jitted_results(tmp_path):
    """An MJX evaluation exported by one process is read by the next, which does not trace it again and
    gets the same numbers bit for bit as ``jax.jit``; another terrain seed reuses the program; a native
    task (host callbacks) goes through ``jax.jit``; ``MJX_HEXAPOD_EXPORT=0`` turns the store off; a
    corrupt file is exported again."""
    import json

    env = {"MJX_HEXAPOD_CACHE": str(tmp_path / "cache")}

    def result(which):
        p = run_python(STORED, {**env, "STORED_PROCESS": which})
        assert p.returncode == 0, p.stderr[-3000:]
        return json.loads(p.stdout.split("RESULT ", 1)[1])

    first, second = result("first"), result("second")
    assert first["stats"] == {"exported": 1, "loaded": 0, "jitted": 0, "prefetched": 0}, first["stats"]
    assert second["stats"] == {"exported": 0, "loaded": 1, "jitted": 0, "prefetched": 0} and second["traced"] == 0
    # a prefetch in another thread reads and compiles the stored program: the call then compiles and reads nothing
    for r in (first, second):
        pre = r["prefetch"]
        assert pre["ok"] and pre["stats"] == {"exported": 0, "loaded": 1, "jitted": 0, "prefetched": 1}, pre
        assert pre["xla_in_call"] == 0 and pre["got"] == first["got"], pre
    # a program never stored is traced, stored and compiled by the prefetch; a refused one is left to its call
    unstored = first["unstored"]
    assert unstored["ok"] and unstored["xla_in_call"] == 0 and unstored["got"] == first["got"], unstored
    assert unstored["stats"] == {"exported": 1, "loaded": 0, "jitted": 0, "prefetched": 1}, unstored
    # ... its call waited for the prefetch (at least the 0.5 s the trace sleeps) and was timed; the calls that
    # came after a finished prefetch waited for nothing
    assert unstored["waits"] == 1 and unstored["waited_s"] >= 0.4, unstored
    assert all(r[k]["waits"] == 0 == r[k]["waited_s"] for r, k in ((first, "prefetch"), (second, "prefetch"),
                                                                   (second, "off_prefetched"))), (first, second)
    assert first["refused"] is False
    programs = [f for f in first["files"] if f.endswith(".pkl")]
    assert first["traced"] == 1 and len(programs) == 1 and second["files"] == first["files"]
    assert len(first["files"]) == 2 and any(f.endswith(".unexportable") for f in first["files"])
    assert first["host_traces"] == 2 and second["host_traces"] == 1  # tried once, by the first process only
    for r in (first, second):
        assert r["callback"] == {"exported": 0, "loaded": 0, "jitted": 1, "prefetched": 0}
        assert r["doubled"] == [0.0, 2.0, 4.0]
        assert r["native"] == {"exported": 0, "loaded": 0, "jitted": 1, "prefetched": 0}
        assert r["other"] != r["got"]  # the other terrain was simulated, not the first one again
    assert first["got"] == first["ref"]
    assert second["got"] == first["got"] and second["other"] == first["other"]
    off = second["off"]
    assert off["stats"] == {"exported": 0, "loaded": 0, "jitted": 1, "prefetched": 0} and off["folder"] is None
    assert off["got"] == first["ref"]
    off_pre = second["off_prefetched"]
    assert off_pre["ok"] and off_pre["xla_in_call"] == 0 and off_pre["got"] == first["ref"], off_pre
    assert off_pre["stats"] == {"exported": 0, "loaded": 0, "jitted": 1, "prefetched": 1}, off_pre
    again = second["again"]
    assert again["stats"] == {"exported": 1, "loaded": 0, "jitted": 0, "prefetched": 0}
    assert again["got"] == first["got"]
    assert again["files"] == first["files"]  # the corrupt file was overwritten, nothing else added


PROCESSES = """
import os
from mjx_hexapod import parallel
me = int(os.environ["PROCESS_ID"])
parallel.initialize(os.environ["COORDINATOR"], 2, me)  # before any other JAX work
""" + TOY_RUNS + """
assert jax.process_count() == 2 and len(jax.devices()) == 4 and len(jax.local_devices()) == 2
assert parallel.is_primary() == (me == 0)
state = jax.device_put(evolution.init_runs(keys, evaluate, cfg), jax.local_devices()[0])
one, st1 = block(state, params)  # this process alone, on one of its devices
mesh = parallel.runs_mesh(8)
assert mesh.devices.size == 4 and parallel.spans_processes(mesh)
assert [d.process_index for d in mesh.devices.flat] == [0, 0, 1, 1]
assert parallel.runs_mesh(6).devices.size == 2 and parallel.spans_processes(parallel.runs_mesh(6))
try:
    parallel.runs_mesh(7)
    raise AssertionError("7 runs over 2 processes were accepted")
except ValueError as err:
    assert "2 processes" in str(err), err
sharded = parallel.shard_runs(state, mesh)
assert not sharded.mgg.fitness.is_fully_addressable  # half of the runs live in the other process
four, st4 = block(sharded, parallel.replicate(params, mesh))
whole, st_whole = parallel.to_host(four), parallel.to_host(st4)
np.testing.assert_array_equal(np.asarray(one.mgg.population.postures), whole.mgg.population.postures)
np.testing.assert_array_equal(np.asarray(one.mgg.fitness), whole.mgg.fitness)
np.testing.assert_array_equal(np.asarray(st1.best), st_whole.best)
# process 0's value everywhere; a stop asked for by one process is seen by both
got = parallel.from_primary({"a": np.full(3, 10.0 + me), "b": np.int32(me)})
assert got["a"].tolist() == [10.0] * 3 and int(got["b"]) == 0, got
assert parallel.any_process(me == 1) and not parallel.any_process(False)
# process K > 0 keeps its own folder beside the one named, and names that one again for --resume
mine = parallel.process_folder("/r/run")
assert str(mine) == ("/r/run" if me == 0 else "/r/run-process1") and str(parallel.named_folder(mine)) == "/r/run"
parallel.wait_for_all("test barrier")
parallel.wait_for_all("test barrier")  # a name used again is a new barrier (a study waits once a condition)
print("PROCESSES OK", me, flush=True)
"""


def _two_processes(code: str, extra_env=None, timeout=600):
    """``code`` in two processes joined by :func:`mjx_hexapod.parallel.initialize` (env PROCESS_ID and
    COORDINATOR); returns both CompletedProcess-like (rc, out, err) triples."""
    env = _env(dict(COORDINATOR=f"127.0.0.1:{free_port()}", JAX_PLATFORMS="cpu", **(extra_env or {})))
    procs = [subprocess.Popen([sys.executable, "-c", textwrap.dedent(code)], stdout=subprocess.PIPE,
                              stderr=subprocess.PIPE, text=True, cwd=ROOT, env=dict(env, PROCESS_ID=str(k)))
             for k in range(2)]
    try:
        outs = [p.communicate(timeout=timeout) for p in procs]
        return [(p.returncode, out, err) for p, (out, err) in zip(procs, outs)]
    finally:
        for p in procs:
            if p.poll() is None:
                p.kill()


def test_runs_over_two_processes_equal_one_process():
    """Two processes of two CPU devices each (gloo): the runs axis over all four devices gives the runs of
    one device bit for bit, gathered whole in each process; process 0's value reaches both; a stop
    asked for by one process is seen by both; 7 runs do not split over 2 processes."""
    results = _two_processes(PROCESSES, {"XLA_FLAGS": toy_flags(2)})
    for k, (rc, out, err) in enumerate(results):
        assert rc == 0 and f"PROCESSES OK {k}" in out, f"process {k}: {err[-3000:]}"


@pytest.mark.slow  # three MJX runs at the smoke preset under the suite's XLA flags: about 8-12 minutes on 2 cores
@pytest.mark.timeout(1500)
def test_a_resumed_run_reads_the_programs_the_first_run_stored(tmp_path):
    """End to end on MJX: a run's resumed evaluation (``results.json`` moved away, ``--resume``) finds every
    program in the store the first run filled and stores none of its own (before the key ignored pickle's
    memo it traced and stored the target's evaluation again), and reports what the first run reported."""
    import json

    cache = tmp_path / "cache"
    env = _env({"MJX_HEXAPOD_CACHE": str(cache), "MJX_HEXAPOD_EXPORT": "1"})
    out = tmp_path / "run"

    def run(*args):
        p = subprocess.run([sys.executable, str(ROOT / "experiments" / "transfer.py"), *args, "--no-progress"],
                           capture_output=True, text=True, env=env, cwd=ROOT, timeout=1200)
        assert p.returncode == 0, p.stderr[-3000:]

    run("--preset", "smoke", "--backend", "mjx", "--experiment.video", "false", "--out", str(out))
    stored = sorted(p.name for p in (cache / "exported").iterdir())
    assert stored and all(name.endswith(".pkl") for name in stored), stored
    first = json.loads((out / "results.json").read_text())
    (out / "results.json").rename(tmp_path / "first_results.json")
    run("--resume", str(out))
    assert sorted(p.name for p in (cache / "exported").iterdir()) == stored  # nothing traced and stored anew
    again = json.loads((out / "results.json").read_text())
    assert {k for k in first if first[k] != again.get(k)} <= {"timings", "chunks"}
    # a repeated run with the prefetch on (MJX_HEXAPOD_PREFETCH=1) reads all four programs in its threads,
    # stores nothing and reports the same
    env["MJX_HEXAPOD_PREFETCH"] = "1"
    run("--preset", "smoke", "--backend", "mjx", "--experiment.video", "false", "--out", str(tmp_path / "repeat"))
    repeat = json.loads((tmp_path / "repeat" / "results.json").read_text())
    assert sorted(repeat["timings"]["prefetched"]) == ["source chunk", "source evaluation", "target chunk",
                                                         "target evaluation"], repeat["timings"]
    assert sorted(p.name for p in (cache / "exported").iterdir()) == stored
    assert {k for k in first if first[k] != repeat.get(k)} <= {"timings", "chunks"}


PROGRAM_TIMES = """
import importlib.util, json, os, sys
from mjx_hexapod import pipeline
import jax, jax.numpy as jnp
pipeline.enable_compilation_cache()
spec = importlib.util.spec_from_file_location("compile_time", os.path.join("benchmarks", "compile_time.py"))
mod = importlib.util.module_from_spec(spec); spec.loader.exec_module(mod)
times, totals = mod.ProgramTimes(), mod.Totals()
jax.monitoring.register_event_duration_secs_listener(times)

def a_named_program(x):
    return jnp.cos(x) * 3 - 1

print(float(jax.jit(a_named_program)(jnp.float32(0.25))))
# the totals by thread: what another thread compiles counts in all threads' totals, not in the main thread's
import threading
def another_program(x):
    return jnp.sin(x) * 5 + 2

jax.monitoring.register_event_duration_secs_listener(totals)
main_only = totals.paid(main_only=True)
thread = threading.Thread(target=lambda: jax.jit(another_program)(jnp.float32(0.5)).block_until_ready())
thread.start(); thread.join()
split = dict(all=totals.paid(), main=totals.paid(main_only=True), before=main_only,
             xla_events=totals.events["XLA compile/read"])
print("RESULT " + json.dumps([[r for r in times.rows if "a_named_program" in r["program"]], split]))
"""


def test_compile_time_names_each_program_and_whether_it_was_read_from_the_cache(tmp_path):
    """``benchmarks/compile_time.py`` lists the longest XLA compiles by program: a first process compiles
    the named program, a second reads it from the persistent cache, and the read is put down to it; its
    totals tell the run's thread from others (a program compiled in a thread counts only in all threads')."""
    env = {"MJX_HEXAPOD_CACHE": str(tmp_path / "cache")}
    rows = []
    for _ in range(2):
        p = run_python(PROGRAM_TIMES, env)
        assert p.returncode == 0, p.stderr[-3000:]
        rows.append(json.loads(p.stdout.split("RESULT ", 1)[1]))
    ((first,), split), ((second,), _) = rows
    assert first["read_s"] is None and first["seconds"] > 0
    assert second["read_s"] is not None and 0 <= second["read_s"] <= second["seconds"]
    # compile_time.Totals: the other thread's compilation is in the totals, not in the run's (main) thread's
    assert split["xla_events"] >= 1 and split["all"] > 0 and split["main"] == split["before"] == 0, split


def test_cache_read_times_the_largest_entries_as_jax_stores_them(tmp_path, capsys):
    """``benchmarks/cache_read.py``: the largest entries of a cache folder, decompressed as JAX's cache does
    (its own ``compress_executable``), with the program's name, the sizes and the timings; bad input refused."""
    from jax._src import compilation_cache

    mod = load_benchmark("cache_read")
    cache = tmp_path / "cache"
    cache.mkdir()
    for name, size in (("jit_chunk_stored-aa-cache", 3_000_000), ("jit__randint-bb-cache", 1_000)):
        (cache / name).write_bytes(compilation_cache.compress_executable(bytes(range(256)) * (size // 256)))
    (cache / "exported").mkdir()  # a folder beside the entries (the kept traces) is no entry
    assert mod.main([str(cache), "--top", "1", "--json", str(tmp_path / "r.json")]) == 0
    out = json.loads((tmp_path / "r.json").read_text())
    assert out["entries"] == 2 and out["codec"] == mod.codec()
    (row,) = out["rows"]
    assert row["program"] == "jit_chunk_stored" and row["executable_mb"] == round(2_999_808 / 1e6, 3)
    assert row["stored_mb"] < row["executable_mb"] and row["decompress_s"] >= 0 and row["file_read_s"] >= 0
    assert "jit_chunk_stored" in capsys.readouterr().out
    with pytest.raises(SystemExit):
        mod.main([str(tmp_path / "r.json")])  # not a folder
    assert "not a folder" in capsys.readouterr().err


def test_thunk_probe_loads_back_what_it_compiled_and_reports_an_option_xla_does_not_take(tmp_path, capsys):
    """``benchmarks/thunk_probe.py``: each variant serialized, loaded back and run to the same numbers, with
    its compile and load times; a compile option this XLA does not know comes back as that variant's error
    (the GPU machine's jaxlib 0.11.2), not as a crash; bad input refused."""
    mod = load_benchmark("thunk_probe")
    out = mod.main(["--ops", "4", "--json", str(tmp_path / "p.json")])
    assert json.loads((tmp_path / "p.json").read_text()) == out and out["ops"] == 4
    for name in ("default", "default_again"):
        assert out[name]["same"] and len(out[name]["load_s"]) == 3 and out[name]["bytes"] > 0
    assert out["thunks"].get("same") or "error" in out["thunks"]  # jaxlib 0.10.2 here takes it
    assert "error" in mod.probe(ops=2, loads=1, option="xla_no_such_option_at_all")["thunks"]
    with pytest.raises(SystemExit):
        mod.main(["--ops", "0"])
    assert "--ops 0: allowed 1 or more" in capsys.readouterr().err


def test_the_prefetch_is_on_on_a_gpu_unless_asked_otherwise_and_a_bad_setting_is_refused(monkeypatch, tmp_path):
    """``MJX_HEXAPOD_PREFETCH``: 1 on, 0 off, unset on a GPU only (faster on one H100 in four looks, slower
    on this CPU: docs/performance.md); anything else is refused by name, before a run folder is made."""
    import jax

    import mjx_hexapod as mh
    from mjx_hexapod import pipeline
    from mjx_hexapod.pipeline import Experiment, prefetch_wanted

    monkeypatch.delenv("MJX_HEXAPOD_PREFETCH", raising=False)
    assert jax.default_backend() == "cpu" and not prefetch_wanted()
    monkeypatch.setattr(pipeline.jax, "default_backend", lambda: "gpu")
    assert prefetch_wanted()
    monkeypatch.setenv("MJX_HEXAPOD_PREFETCH", "0")
    assert not prefetch_wanted()
    monkeypatch.setenv("MJX_HEXAPOD_PREFETCH", "1")
    assert prefetch_wanted()
    monkeypatch.setattr(pipeline.jax, "default_backend", lambda: "cpu")
    assert prefetch_wanted()
    monkeypatch.delenv("MJX_HEXAPOD_PREFETCH")
    assert not prefetch_wanted()
    monkeypatch.setenv("MJX_HEXAPOD_PREFETCH", "yes")
    with pytest.raises(ValueError, match="MJX_HEXAPOD_PREFETCH='yes'.*allowed 1"):
        Experiment.create(tmp_path / "run", mh.DEFAULT, backend="native")
    assert not (tmp_path / "run").exists()
