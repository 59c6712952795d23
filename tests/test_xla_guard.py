"""The CPU dispatch guard of the native backend (``_xla_guard.sync_cpu_dispatch``).

A vmapped ``jax.pure_callback`` whose host function turns its operands into numpy (as the native
backend's does) hangs on one core with CPU async dispatch on: the operands are CPU ``jax.Array``s whose
transfer waits for the client that is busy running the caller. Measured on this project's 2-core CI
machine (jaxlib 0.10.2): hung in 4 of 4 tries within 500 calls under ``taskset -c 0``, finished in
6 s in 4 of 4 with dispatch inline.
"""

import os
import subprocess
import sys
import textwrap

import pytest

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))

# the host function is shaped like task._rollout_native's: broadcast the vmapped operands, then numpy
CALLBACK_LOOP = textwrap.dedent("""
    import sys
    import mjx_hexapod
    import mjx_hexapod.task as task
    import jax, jax.numpy as jnp, numpy as np
    print("inline", task.CPU_DISPATCH_INLINE, jax.config.read("jax_cpu_enable_async_dispatch"), flush=True)

    def host(a, b):
        lead = np.broadcast_shapes(a.shape[:-1], b.shape[:-1])
        a = np.broadcast_to(a, lead + a.shape[-1:])
        b = np.broadcast_to(b, lead + b.shape[-1:])
        return (np.asarray(a) * 2 + np.asarray(b)).astype(np.float32)

    def f(a, b):
        return jax.pure_callback(host, jax.ShapeDtypeStruct(a.shape, jnp.float32), a, b, vmap_method="expand_dims")

    g = jax.jit(jax.vmap(lambda a, b: jnp.sum(f(a * 1.5, b) ** 2), in_axes=(0, None)))
    n = int(sys.argv[1])
    for i in range(n):
        out = float(np.asarray(g(jnp.ones((8, 4096)) * i, jnp.ones((4096,)))).sum())
    print("done", n, out, flush=True)
""")


def _one_core() -> str:
    """A line that pins the child process to one core."""
    if not hasattr(os, "sched_getaffinity"):
        pytest.skip("needs os.sched_setaffinity (Linux)")
    return f"import os; os.sched_setaffinity(0, {{{min(os.sched_getaffinity(0))}}})\n"


def _run(code, *args, env=None, timeout=120):
    env = dict(os.environ, **(env or {}))
    env["PYTHONPATH"] = ROOT + os.pathsep + env.get("PYTHONPATH", "")
    return subprocess.run([sys.executable, "-c", code, *map(str, args)], cwd=ROOT, env=env, capture_output=True,
                          text=True, timeout=timeout)


def test_importing_the_task_turns_cpu_async_dispatch_off_and_the_callback_loop_finishes_on_one_core():
    out = _run(_one_core() + CALLBACK_LOOP, 800, timeout=150)
    assert out.returncode == 0, out.stderr[-2000:]
    assert "inline True False" in out.stdout, out.stdout
    assert "done 800" in out.stdout, out.stdout


def test_the_guard_warns_when_jax_started_first_and_can_be_turned_off():
    late = _run("import jax, warnings; jax.numpy.zeros(1)\n"
                "with warnings.catch_warnings(record=True) as w:\n"
                "    warnings.simplefilter('always')\n"
                "    import mjx_hexapod.task as t\n"
                "print(t.CPU_DISPATCH_INLINE, jax.config.read('jax_cpu_enable_async_dispatch'),"
                " any('CPU async dispatch stays on' in str(x.message) for x in w))")
    assert late.returncode == 0, late.stderr[-2000:]
    assert late.stdout.split() == ["False", "True", "True"], late.stdout
    kept = _run("import mjx_hexapod.task as t, jax; print(t.CPU_DISPATCH_INLINE,"
                " jax.config.read('jax_cpu_enable_async_dispatch'))", env={"MJX_HEXAPOD_CPU_ASYNC": "1"})
    assert kept.returncode == 0, kept.stderr[-2000:]
    assert kept.stdout.split() == ["False", "True"], kept.stdout


@pytest.mark.slow
def test_with_async_dispatch_the_same_loop_hangs_on_one_core():
    """The control: what the guard prevents (hangs within a few hundred calls on jaxlib 0.10.2)."""
    try:
        out = _run(_one_core() + CALLBACK_LOOP, 3000, env={"MJX_HEXAPOD_CPU_ASYNC": "1"},
                   timeout=60)
    except subprocess.TimeoutExpired:
        return
    pytest.fail(f"the loop finished with async dispatch on (no hang to guard against here): {out.stdout}")


def test_under_xdist_every_thread_of_a_worker_runs_on_the_worker_s_core():
    """``pytest -n 2`` (README): ``conftest._one_core_per_worker`` pins each worker to a core of its own before
    XLA starts a thread, so every thread of the process, XLA's pools included, is on that one core."""
    from conftest import PINNED_CORE

    if PINNED_CORE is None:
        pytest.skip("not run under pytest-xdist with a core for each worker")
    import jax.numpy as jnp

    float(jnp.sum(jnp.arange(1000.0)))  # XLA's CPU client and its threads exist by now
    cores = set()
    for tid in os.listdir("/proc/self/task"):
        try:
            cores |= os.sched_getaffinity(int(tid))
        except OSError:  # a thread that ended meanwhile
            pass
    assert cores == {PINNED_CORE}, f"threads on cores {sorted(cores)}"


CLIENT_THREADS = textwrap.dedent("""
    import json, os
    os.sched_setaffinity(0, set(range(os.cpu_count())))  # the worker is pinned to one core; this child takes all
    import mjx_hexapod.task as task
    import jax.numpy as jnp
    before = set(os.listdir("/proc/self/task"))
    float(jnp.sum(jnp.arange(10.0)))  # the CPU client starts here
    new = {}
    for tid in set(os.listdir("/proc/self/task")) - before:
        try:
            new[tid] = [open(f"/proc/self/task/{tid}/comm").read().strip(), sorted(os.sched_getaffinity(int(tid)))]
        except OSError:
            pass
    print(json.dumps({"guarded": task.CPU_CLIENT_GUARDED, "caller": sorted(os.sched_getaffinity(0)),
                      "threads": list(new.values())}), flush=True)
""")


def test_the_cpu_client_starts_on_one_core_and_the_caller_keeps_its_cores():
    """``_xla_guard.guard_cpu_client`` (jaxlib 0.10.x): whatever starts JAX's CPU client, the client's
    threads are made on one core (XLA sizes its pools for one: one Eigen thread) and stay there, while
    the calling thread keeps every core for MuJoCo's native rollouts. Without it an MJX evaluation of the
    quick preset's other-backend look hung in 2 of 2 tries on a 2-core CPU (the slow test below)."""
    import json

    from mjx_hexapod import _xla_guard

    if not _xla_guard.needs_guard() or (os.cpu_count() or 1) < 2 or not hasattr(os, "sched_setaffinity"):
        pytest.skip("jaxlib 0.10.x on Linux with two cores or more only")
    p = _run(CLIENT_THREADS, env={}, timeout=120)
    assert p.returncode == 0, p.stderr[-2000:]
    out = json.loads(p.stdout.strip().splitlines()[-1])
    assert out["guarded"] and out["caller"] == list(range(os.cpu_count())), out
    assert out["threads"] and all(cores == [0] for _, cores in out["threads"]), out
    assert sum(name.startswith("tf_XLAEigen") for name, _ in out["threads"]) == 1, out


def test_a_native_callback_takes_every_core_for_its_rollouts(monkeypatch):
    """``_xla_guard.all_cores``: the native backend's callback runs on one of the CPU client's threads, made on
    one core; for the rollout its thread takes the cores of the thread that started the client (MuJoCo's
    rollout threads start from it) and gets its one core back after, also when the rollout raises; where the
    client did not start on one core, nothing changes."""
    from mjx_hexapod import _xla_guard

    calls = []
    monkeypatch.setattr(os, "sched_getaffinity", lambda pid: {0})
    monkeypatch.setattr(os, "sched_setaffinity", lambda pid, cores: calls.append((pid, cores)))
    monkeypatch.setattr(_xla_guard, "_ALL_CORES", None)
    with _xla_guard.all_cores():
        calls.append("rollout")
    assert calls == ["rollout"]
    calls.clear()
    monkeypatch.setattr(_xla_guard, "_ALL_CORES", {0, 1, 2})
    with pytest.raises(RuntimeError):
        with _xla_guard.all_cores():
            calls.append("rollout")
            raise RuntimeError("inside")
    assert calls == [(0, {0, 1, 2}), "rollout", (0, {0})]


HANG_SHAPE = textwrap.dedent("""
    import os, sys
    os.sched_setaffinity(0, set(range(os.cpu_count())))
    import mjx_hexapod
    import jax, numpy as np
    from mjx_hexapod import cli
    from mjx_hexapod.task import HexapodTask
    task = HexapodTask("rough", 0, cli.preset_config("quick"), "mjx")
    f = task.evaluate(task.random(jax.random.key(0), 12), jax.random.key(1))
    print("done", np.asarray(f.total)[:3], flush=True)
""")


@pytest.mark.slow
def test_the_quick_runs_mjx_look_finishes_on_two_cores():
    """The program that hung (an MJX rough-ground evaluation of 12 gaits at the quick preset's config, the
    other-backend look of a 3-seed native run) in a process with every core: finishes (about 35 s here)."""
    if (os.cpu_count() or 1) < 2:
        pytest.skip("needs two cores")
    out = _run(HANG_SHAPE, env={}, timeout=400).stdout
    assert "done" in out, out
