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
