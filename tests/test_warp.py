"""``control.mjx_impl="warp"``: MuJoCo Warp through MJX, against native MuJoCo (the reference)."""

import contextlib
import json

import jax
import numpy as np
import pytest

from conftest import load_benchmark

import mjx_hexapod as mh
from mjx_hexapod import gaits, rollout, task as task_mod
from mjx_hexapod.config import ConfigError, override

pytestmark = pytest.mark.timeout(600)
needs_warp = pytest.mark.skipif(not rollout.warp_available(),
                                reason="warp-lang is not installed (pip install 'mjx_hexapod[warp]')")


def test_the_implementation_is_validated_and_a_missing_warp_named(monkeypatch):
    with pytest.raises(ConfigError, match=r"control\.mjx_impl.*'jax' or 'warp'"):
        override(mh.DEFAULT, {"control.mjx_impl": "cuda"})
    monkeypatch.setattr(rollout, "warp_available", lambda: False)
    with pytest.raises(ConfigError, match=r"control\.mjx_impl='warp' needs the warp-lang package"):
        task_mod.HexapodTask("flat", 0, override(mh.DEFAULT, {"control.mjx_impl": "warp"}), backend="mjx")


class _Gpu:
    platform = "gpu"


def test_auto_picks_warp_on_a_gpu_with_warp_lang_and_jax_otherwise(monkeypatch):
    auto = override(mh.DEFAULT, {"control.mjx_impl": "auto"})
    # this CPU: the JAX implementation, with or without warp-lang, and a note saying why
    assert task_mod.resolve_mjx_impl(auto).control.mjx_impl == "jax"
    assert "no GPU" in task_mod.mjx_impl_note(auto, task_mod.resolve_mjx_impl(auto))
    # a config naming an implementation is left as it is, and gets no note
    warp = override(mh.DEFAULT, {"control.mjx_impl": "warp"})
    assert task_mod.resolve_mjx_impl(warp) is warp and task_mod.mjx_impl_note(warp, warp) is None
    monkeypatch.setattr(task_mod.jax, "devices", lambda *a: [_Gpu()])
    for installed, impl, said in ((True, "warp", "MuJoCo Warp"), (False, "jax", "warp-lang is not installed")):
        monkeypatch.setattr(rollout, "warp_available", lambda: installed)
        resolved = task_mod.resolve_mjx_impl(auto)
        assert resolved.control.mjx_impl == impl and resolved.replace(control=auto.control) == auto
        assert said in task_mod.mjx_impl_note(auto, resolved)


def test_a_run_and_a_study_store_the_implementation_auto_chose(tmp_path):
    """config.json holds "jax" or "warp", never "auto": a resumed run keeps what it started with, and a
    resume that passes --control.mjx_impl auto again is compared as what auto chooses here."""
    from mjx_hexapod import cli, pipeline
    from mjx_hexapod.store import RunStore

    assert cli.preset_config("study").control.mjx_impl == "auto"
    cfg = override(cli.preset_config("smoke"), {"control.mjx_impl": "auto"})
    lines = []
    pipeline.Experiment.create(tmp_path / "run", cfg, "native", progress=False, log=lines.append)
    assert RunStore.open(tmp_path / "run").config.control.mjx_impl == "jax"
    assert any(line.startswith("control.mjx_impl auto: the JAX implementation") for line in lines)
    args = cli.build_parser("").parse_args(["--resume", str(tmp_path / "run"), "--control.mjx_impl", "auto"])
    cli.check_resume_options(args, RunStore.open(tmp_path / "run").config)  # no refusal
    stored_warp = override(RunStore.open(tmp_path / "run").config, {"control.mjx_impl": "warp"})
    with pytest.raises(cli.RunFolderError, match=r"control\.mjx_impl: run 'warp' vs given 'auto' \(here 'jax'\)"):
        cli.check_resume_options(args, stored_warp)
    args = cli.build_parser("").parse_args(["--resume", str(tmp_path / "run"), "--control.mjx_impl", "warp"])
    with pytest.raises(cli.RunFolderError, match=r"control\.mjx_impl: run 'jax' vs given 'warp'"):
        cli.check_resume_options(args, RunStore.open(tmp_path / "run").config)


def _torso_paths(terrain, config, impls):
    return load_benchmark("warp_agreement").torso_paths(terrain, config, impls)


@needs_warp
def test_warp_walks_the_tripod_as_native_mujoco_does_on_both_terrains():
    # One second of the tripod's walk: on the blocks MuJoCo Warp follows native MuJoCo to 0.7 mm (this
    # CPU), the JAX implementation to 1.2 mm; on flat ground to 6 mm (benchmarks/warp_agreement.py). Before the proxies' world
    # poses went into Warp's data it walked on the blocks as on flat ground, 9 cm off by the second.
    config = override(mh.DEFAULT, {"control.episode_time": 1.0})
    rough = _torso_paths("rough", config, ("native", "warp"))
    flat = _torso_paths("flat", config, ("native", "warp"))
    assert np.abs(rough["warp"] - rough["native"]).max() < 0.005
    assert np.abs(flat["warp"] - flat["native"]).max() < 0.015
    # the blocks are felt: the walk on them is not the walk on flat ground
    assert np.abs(rough["warp"][:, :2] - flat["warp"][:, :2]).max() > 0.03


def test_the_worlds_of_a_call_count_the_enclosing_vmaps():
    # Warp keeps the contacts of all worlds of a call in one buffer, sized from this count: the pipeline's
    # vmap over runs multiplies the rollouts of one evaluation
    seen = []

    def inner(q):
        seen.append(rollout._worlds(q))
        return q.sum()

    q = jax.numpy.ones((2, 3, 5, 7))
    jax.jit(inner)(q[0, 0])
    jax.vmap(inner)(q[0])
    jax.vmap(jax.vmap(inner))(q)
    jax.vmap(inner, in_axes=1)(q[0].transpose(1, 0, 2))
    # a vmap that maps something else (the report's terrains: the model) multiplies the worlds too
    jax.vmap(lambda t: inner(q[0, 0]) + t)(jax.numpy.ones(4))
    jax.jit(jax.vmap(jax.vmap(lambda t, qq: inner(qq) + t, in_axes=(0, None)), in_axes=(None, 0)))(
        jax.numpy.ones(4), q[0])
    assert seen == [5, 15, 30, 15, 20, 60]


@needs_warp
def test_prefetch_threads_on_warp_as_on_jax_unless_turned_off(monkeypatch, tmp_path):
    # on a GPU the threads run unless MJX_HEXAPOD_PREFETCH=0, on Warp as on the JAX implementation since Warp's
    # programs are traced first in one order (their tracing serialised by rollout.WARP_TRACE_LOCK; on one
    # H100 five threaded repeats each 2.5-3.8 s faster: docs/performance.md, "Second looks on one H100")
    from mjx_hexapod import pipeline
    from mjx_hexapod.pipeline import Experiment

    monkeypatch.delenv("MJX_HEXAPOD_PREFETCH", raising=False)
    monkeypatch.setattr(pipeline.jax, "default_backend", lambda: "gpu")
    config = override(mh.DEFAULT, {"control.mjx_impl": "warp"})
    exp = Experiment.create(tmp_path / "run", config, backend="mjx")
    monkeypatch.setattr(exp, "_prefetch_calls", lambda name: [("chunk", lambda: True)])
    monkeypatch.setenv("MJX_HEXAPOD_PREFETCH", "0")
    assert not pipeline.prefetch_wanted() and exp.prefetch() == []
    monkeypatch.delenv("MJX_HEXAPOD_PREFETCH")
    threads = exp.prefetch()
    for thread in threads:
        thread.join()
    assert threads and sorted(exp.prefetched) == sorted(f"{name} chunk" for name in exp.tasks)


@needs_warp
def test_warp_programs_are_traced_first_in_one_order_whatever_the_run_has_done(monkeypatch, tmp_path):
    # Experiment.trace_warp_programs: MJX's Warp binding numbers traced calls in tracing order and the numbers
    # are in the programs (their cache keys), so every task's evaluation and chunk are traced first, in the
    # tasks' order, finished or not (a run resumed at the target traces the source's too); the JAX
    # implementation's programs carry no numbers and are left to the run
    from mjx_hexapod.pipeline import Experiment

    asked = []

    def calls(name, method="prefetch", every=False):
        asked.append((name, method, every))
        return [(what, lambda: True) for what in ("evaluation", "chunk")]

    config = override(mh.DEFAULT, {"control.mjx_impl": "warp"})
    exp = Experiment.create(tmp_path / "run", config, backend="mjx")
    monkeypatch.setattr(exp, "_prefetch_calls", calls)
    assert exp.trace_warp_programs() == ["source evaluation", "source chunk", "target evaluation", "target chunk"]
    assert asked == [("source", "trace", True), ("target", "trace", True)]
    native = Experiment.create(tmp_path / "native", config, backend="native")
    jax_impl = Experiment.create(tmp_path / "jax", override(mh.DEFAULT, {"control.mjx_impl": "jax"}), backend="mjx")
    for other in (native, jax_impl):
        monkeypatch.setattr(other, "_prefetch_calls", calls)
        assert other.trace_warp_programs() == []
    assert len(asked) == 2


@pytest.mark.slow  # two Warp runs at the smoke preset on 2 cores: about 5 minutes
@pytest.mark.timeout(1500)
@needs_warp
def test_warp_prefetch_threads_find_the_programs_a_run_without_them_left_in_the_cache(tmp_path):
    # before the programs were traced first in one order, the threads traced them in the order they took
    # rollout.WARP_TRACE_LOCK, the Warp calls got other numbers, and a repeat with the threads compiled a chunk
    # and two evaluations again (35.1, 32.5 and 17.5 s on this CPU) where a repeat without them read them all
    import os
    import subprocess
    import sys

    from conftest import ROOT as root

    env = dict(os.environ, MJX_HEXAPOD_CACHE=str(tmp_path / "cache"))
    args = ["--preset", "smoke", "--generations", "1", "--target-generations", "1", "--block", "1", "--backend",
            "mjx", "--control.mjx_impl", "warp", "--experiment.video", "false", "--experiment.fidelity", "false",
            "--experiment.generalisation_terrains", "0", "--no-progress"]

    def run(name, prefetch):
        p = subprocess.run([sys.executable, f"{root}/benchmarks/compile_time.py", "--json",
                            str(tmp_path / f"{name}.json"), "--", *args, "--out", str(tmp_path / name)],
                           capture_output=True, text=True,
                           env=dict(env, MJX_HEXAPOD_PREFETCH=prefetch), cwd=root, timeout=1200)
        assert p.returncode == 0, p.stderr[-3000:]
        return json.loads((tmp_path / f"{name}.json").read_text())["programs"]

    run("first", "0")
    programs = run("repeat", "1")
    chunks = [p for p in programs if p["program"] == "jit(chunk)"]
    assert len(chunks) == 2 and all(p["read_s"] is not None for p in chunks), chunks
    timings = json.loads((tmp_path / "repeat" / "results.json").read_text())["timings"]
    assert timings["warp_traced"] == ["source evaluation", "source chunk", "target evaluation", "target chunk"]
    assert sorted(timings["prefetched"]) == ["source chunk", "source evaluation", "target chunk", "target evaluation"]
    first = json.loads((tmp_path / "first" / "results.json").read_text())
    again = json.loads((tmp_path / "repeat" / "results.json").read_text())
    assert {k for k in first if first[k] != again.get(k)} <= {"timings", "chunks"}


@needs_warp
def test_threads_tracing_warp_rollouts_take_turns(monkeypatch):
    # Warp's binding numbers each traced call from an unlocked counter (FfiCallable.__call__): two threads
    # tracing rollouts at once must not be inside it together. Each traced Warp call is slowed down here so
    # that, unlocked, the two threads' calls would overlap.
    import threading
    import time

    from warp._src.jax import ffi as warp_ffi

    inside, overlaps, lock = [0], [0], threading.Lock()
    call = warp_ffi.FfiCallable.__call__

    def slow_call(self, *args, **kwargs):
        with lock:
            inside[0] += 1
            overlaps[0] += inside[0] > 1
        time.sleep(0.05)
        try:
            return call(self, *args, **kwargs)
        finally:
            with lock:
                inside[0] -= 1

    monkeypatch.setattr(warp_ffi.FfiCallable, "__call__", slow_call)
    errors = []

    def trace(task, chromosome):
        try:
            jax.eval_shape(task.rollout, chromosome, np.zeros((1, 3), np.float32))
        except Exception as err:  # noqa: BLE001  (reported below)
            errors.append(err)

    def trace_together(episode_time):
        # a config of its own each time: new programs, so Warp's binding is called again (no jit cache hit)
        config = override(mh.DEFAULT, {"control.episode_time": episode_time, "control.settle_time": 0.0,
                                       "control.mjx_impl": "warp"})
        chromosome = jax.tree.map(lambda x: np.asarray(x)[None], gaits.tripod_gait(config))
        threads = [threading.Thread(target=trace, args=(task_mod.HexapodTask(t, 0, config, backend="mjx"),
                                                        chromosome)) for t in ("flat", "rough")]
        for thread in threads:
            thread.start()
        for thread in threads:
            thread.join()
        assert not errors

    trace_together(0.1)
    assert overlaps[0] == 0
    # and the lock is what keeps them apart: without it the same two traces overlap
    monkeypatch.setattr(rollout, "WARP_TRACE_LOCK", contextlib.nullcontext())
    trace_together(0.15)
    assert overlaps[0] > 0


@needs_warp
def test_warp_step_modules_loaded_at_once_before_the_first_rollout():
    # put_model loads rollout.WARP_STEP_MODULES (compiled in parallel, rollout.preload_warp); a rollout on the
    # blocks then loads none of them again (the hashes did not change since) and no other module of MuJoCo
    # Warp's own: all it compiles besides are the kernels MuJoCo Warp makes per model ("__locals__")
    from warp._src import context as warp_context

    config = override(mh.DEFAULT, {"control.episode_time": 0.1, "control.settle_time": 0.0,
                                   "control.mjx_impl": "warp"})
    task = task_mod.HexapodTask("rough", 0, config, backend="mjx")
    device = rollout.mjx.warp.warp.device_from_jax(jax.local_devices()[0])
    assert str(device) in rollout.WARP_PRELOADED

    def loaded():
        """Each module of MJX's or MuJoCo Warp's own code: the ids of its loaded programs on ``device``."""
        return {name: {key: id(e) for key, e in m.execs.items() if key[0] == device.context}
                for name, m in warp_context.user_modules.items()
                if name.startswith("mujoco.mjx") and "__locals__" not in name}

    before = loaded()
    assert all(before[name] for name in rollout.WARP_STEP_MODULES)
    chromosome = jax.tree.map(lambda x: np.asarray(x)[None], gaits.tripod_gait(config))
    assert np.isfinite(np.asarray(task.rollout(chromosome, np.zeros((1, 3), np.float32)).body_pos)).all()
    after = loaded()
    assert {name for name, programs in after.items() if programs} <= set(rollout.WARP_STEP_MODULES)
    assert all(after[name] == before[name] for name in rollout.WARP_STEP_MODULES)


@needs_warp
def test_the_warp_preload_is_put_models_unless_turned_off(monkeypatch):
    calls = []
    monkeypatch.setattr(rollout, "preload_warp", lambda: calls.append("preload"))
    model = task_mod.HexapodTask("flat", 0, mh.DEFAULT, backend="native").model
    for setting, expected in ((None, 1), ("0", 1), ("1", 2)):
        if setting is None:
            monkeypatch.delenv("MJX_HEXAPOD_WARP_PRELOAD", raising=False)
        else:
            monkeypatch.setenv("MJX_HEXAPOD_WARP_PRELOAD", setting)
        rollout.put_model(model, "warp")
        assert len(calls) == expected, setting
    rollout.put_model(model, "jax")  # the JAX implementation has no Warp modules to load
    assert len(calls) == 2
    monkeypatch.undo()
    # bad input named, before anything is loaded (as for a device this process has not preloaded yet)
    monkeypatch.setattr(rollout, "WARP_PRELOADED", {})
    with pytest.raises(ConfigError, match="workers must be 1 or more, not 0"):
        rollout.preload_warp(workers=0)
    assert rollout.WARP_PRELOADED == {}


@needs_warp
def test_warp_graph_mode_is_chosen_by_its_environment_variable(monkeypatch):
    """``MJX_HEXAPOD_WARP_GRAPH`` picks the CUDA graph mode of MJX's Warp binding (a speed knob): each allowed
    name reaches the model, unset leaves MJX's choice (on a CPU: JAX's), the JAX implementation ignores it,
    and a bad name is refused with the variable and the allowed names."""
    import warp as wp

    monkeypatch.setattr(rollout, "preload_warp", lambda: None)
    model = task_mod.HexapodTask("flat", 0, mh.DEFAULT, backend="native").model
    for name in rollout.WARP_GRAPH_MODES:
        monkeypatch.setenv("MJX_HEXAPOD_WARP_GRAPH", name)
        assert rollout.put_model(model, "warp").opt._impl.graph_mode == getattr(wp.JaxCallableGraphMode, name.upper())
    rollout.put_model(model, "jax")  # no graph mode there
    monkeypatch.delenv("MJX_HEXAPOD_WARP_GRAPH")
    assert rollout.warp_graph_mode() is None
    assert rollout.put_model(model, "warp").opt._impl.graph_mode == wp.JaxCallableGraphMode.JAX  # MJX on a CPU
    monkeypatch.setenv("MJX_HEXAPOD_WARP_GRAPH", "staged")
    with pytest.raises(ConfigError, match="MJX_HEXAPOD_WARP_GRAPH='staged': allowed warp, warp_staged, "
                                          "warp_staged_ex, jax, none"):
        rollout.put_model(model, "warp")


@needs_warp
def test_rollout_benchmark_counts_the_cuda_graphs_warp_captures(monkeypatch):
    """``benchmarks/rollout.py``'s WarpCaptures counts each ``warp.ScopedCapture`` entered (how MJX's binding
    captures a step's CUDA graph; none on a CPU, so a stand-in base class here), and the patch is undone."""
    import warp

    class StandIn:
        def __enter__(self):
            return self

        def __exit__(self, *exc):
            return False

    monkeypatch.setattr(warp, "ScopedCapture", StandIn)
    counter = load_benchmark("rollout").WarpCaptures()
    assert counter.install() and counter.install()  # once only
    for _ in range(3):
        with warp.ScopedCapture():
            pass
    assert counter.count == 3 and issubclass(warp.ScopedCapture, StandIn) and warp.ScopedCapture is not StandIn


@needs_warp
def test_compile_time_counts_warp_module_loads_that_did_work(monkeypatch):
    # benchmarks/compile_time.py's WarpLoads: Warp calls Module.load at every launch; only a load that made a
    # module's program (compiled it or read it from the cache) is a row, tagged by whether the preload made it
    import warp as wp
    from warp._src import context as warp_context

    for owner, name in ((warp_context.Module, "load"), (warp_context.Module, "_compile"), (rollout, "preload_warp")):
        monkeypatch.setattr(owner, name, getattr(owner, name))  # put back after the test

    def new_kernel(scale):
        def add(a: wp.array(dtype=float)):
            a[wp.tid()] += float(scale)
        return wp.kernel(add, module="unique")

    first, second = new_kernel(2.0), new_kernel(3.0)
    monkeypatch.setattr(rollout, "preload_warp", lambda: wp.launch(second, dim=4, inputs=[a], device="cpu"))
    loads = load_benchmark("compile_time").WarpLoads()
    assert loads.install()
    a = wp.zeros(4, dtype=float, device="cpu")
    for _ in range(3):
        wp.launch(first, dim=4, inputs=[a], device="cpu")
    assert [r["preload"] for r in loads.rows] == [False]
    rollout.preload_warp()  # the wrapper compile_time put in its place
    assert [r["preload"] for r in loads.rows] == [False, True]
    assert np.allclose(a.numpy(), 3 * 2.0 + 3.0)
    summary = loads.summary()
    assert summary["modules"] == 2 and summary["seconds"] == pytest.approx(summary["preload_s"] + summary["when_first_used_s"], abs=2e-3)


@needs_warp
def test_warp_on_every_block_follows_native_mujoco():
    # no window: every block a geom of the world (terrain.mjx_collision all), as native MuJoCo's model has
    # them; 6.9e-4 m over one second on this CPU
    config = override(mh.DEFAULT, {"control.episode_time": 1.0, "terrain.mjx_collision": "all"})
    paths = _torso_paths("rough", config, ("native", "warp"))
    assert np.abs(paths["warp"] - paths["native"]).max() < 0.005


@needs_warp
def test_warp_runs_split_over_devices_without_gathering():
    # Warp's step is a custom call XLA cannot partition: under a plain sharded jit each of the devices gathers
    # every run and simulates them all. parallel.shard_runs_map (the pipeline's chunk of a sharded Warp run)
    # gives each device its own runs, with the same torso paths bit for bit (2 forced CPU devices)
    from test_parallel import run_python, toy_flags

    code = """
    import mjx_hexapod as mh
    import jax, numpy as np
    from jax.sharding import Mesh, NamedSharding, PartitionSpec as P
    from mjx_hexapod import gaits, parallel, task as task_mod
    from mjx_hexapod.config import override
    cfg = override(mh.DEFAULT, {"control.episode_time": 0.1, "control.settle_time": 0.0, "control.mjx_impl": "warp"})
    t = task_mod.HexapodTask("rough", 0, cfg, backend="mjx")
    c = jax.tree.map(lambda x: np.repeat(np.asarray(x)[None], 4, 0), gaits.tripod_gait(cfg))
    off = np.linspace(-0.02, 0.02, 12, dtype=np.float32).reshape(4, 3)
    mesh = Mesh(np.asarray(jax.devices()[:2]), ("runs",))
    args = jax.device_put((c, off), NamedSharding(mesh, P("runs")))
    plain = jax.jit(lambda co: (t.rollout(*co).body_pos,))
    split = jax.jit(parallel.shard_runs_map(lambda co: (t.rollout(*co).body_pos,), mesh))
    gathers = [f.lower(args).compile().as_text().count("all-gather") for f in (plain, split)]
    a, b = np.asarray(plain(args)[0]), np.asarray(split(args)[0])
    import json
    print("RESULT" + json.dumps([gathers, float(np.abs(a - b).max()), float(np.abs(a[0] - a[1]).max())]))
    """
    out = run_python(code, {"XLA_FLAGS": toy_flags(2)})
    assert out.returncode == 0, out.stderr[-3000:]
    gathers, diff, apart = json.loads(out.stdout.split("RESULT")[-1])
    assert gathers[0] > 0 and gathers[1] == 0  # the plain jit gathers, the shard_map does not
    assert diff == 0.0 and apart > 0  # same paths; distinct starts give distinct paths (nothing mixed up)
