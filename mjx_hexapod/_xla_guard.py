"""CPU hang guards for jaxlib 0.10.x, applied before jax is imported.

1. With jaxlib 0.10.2 on CPU, several MJX programs (``lax.scan`` rollouts on
   boxes or height fields) compile and then hang forever inside
   ``block_until_ready`` (jax-ml/jax#39257, ``shared/MJX-NOTES.md``). An empty
   ``--xla_cpu_experimental_ynn_fusion_type=`` makes them finish. The flag
   only exists in the XLA of that jaxlib line, and XLA aborts on unknown
   flags, so it is added only when the installed jaxlib is 0.10.x and only if
   the user has not set it already. GPU programs ignore CPU flags.
2. Even with the flag, a vmapped MJX rollout of a few dozen rollouts (the
   window terrain, ``[runs, population]`` batches) sometimes hung on a
   2-core machine when XLA's CPU threads ran on both cores at once, and
   always ran with them on one core (``taskset -c 0``; or with the other
   core busy). Pinning all of XLA's threads slows every compilation 2-3x,
   so :func:`serialise_cpu_pool` does it only when an MJX task is made on a
   CPU (the slow path anyway): it moves every thread the process has to one
   core, then gives the calling thread its cores back, so threads started
   later (MuJoCo's native rollout pool) still use all of them.
   ``MJX_HEXAPOD_PIN_XLA=0`` turns it off. That was not enough: XLA sizes
   its CPU pools by the cores it sees when its CPU client starts. On this
   2-core CPU (2026-12-18) ``python experiments/transfer.py --preset quick``
   hung in its MJX look (the other-backend check of a native run) in 2 of 2
   tries: once with this item's pinning alone, once with the whole process
   also moved to one core for each MJX call. That look's program alone (an
   MJX rough-ground evaluation of 12 gaits at the quick config) hung in 2 of
   2 tries with the whole process on one core for the call, once of them with
   ``--xla_cpu_multi_thread_eigen=false`` as well. It finished (30-38 s)
   every time the client had started on one core: under ``taskset -c 0``,
   or with the process on one core only while the client started (5 tries).
   :func:`guard_cpu_client` does the latter, whatever first starts JAX's
   backends (after ``jax.distributed.initialize`` where there is one): JAX's
   CPU backend factory runs with every thread on one core, and every thread
   that existed before gets its cores back, so only the client's own threads
   stay there and the caller keeps all its cores. The native backend's
   callback runs on one of those client threads, and MuJoCo's rollout
   threads start from it, so the callback runs inside :func:`all_cores`: its
   thread takes the caller's cores for the call (a quick run's generations
   took over twice as long without it) and goes back to the one core after.
3. The native backend is a ``jax.pure_callback`` into ``mujoco.rollout``.
   JAX hands the callback its operands as CPU ``jax.Array``s
   (``pure_callback_impl`` ``device_put``s them), and turning them into numpy
   waits for that transfer. With CPU async dispatch on, the transfer is work
   for the same CPU client whose threads are busy running the program that
   called back, and on one core it never runs: the process hangs in
   ``PyArray_bf_getbuffer`` inside the callback (seen once in a native
   fidelity check under ``taskset -c 0``; ``tests/test_xla_guard.py``
   reproduces it in a few hundred calls of a vmapped callback, and with
   dispatch inline it never hangs; jax-ml/jax#24255, #25861).
   :func:`sync_cpu_dispatch` turns CPU async dispatch off
   (``jax_cpu_enable_async_dispatch=False``) when :mod:`mjx_hexapod.task` is
   imported, if no JAX backend has started yet; it does not touch GPU
   dispatch. ``MJX_HEXAPOD_CPU_ASYNC=1`` keeps async dispatch.
"""

from __future__ import annotations

import contextlib
import os
import sys
import warnings
from importlib import metadata

FLAG = "--xla_cpu_experimental_ynn_fusion_type="


def _jaxlib_version() -> str:
    try:
        return metadata.version("jaxlib")
    except metadata.PackageNotFoundError:
        return ""


def needs_guard(version: str | None = None) -> bool:
    """True when the installed jaxlib belongs to the line that hangs (0.10.x)."""
    version = _jaxlib_version() if version is None else version
    return version.startswith("0.10.")


def apply() -> bool:
    """Add the flag to ``XLA_FLAGS`` if needed; returns whether it is in force."""
    flags = os.environ.get("XLA_FLAGS", "")
    if "xla_cpu_experimental_ynn_fusion_type" in flags:
        return True
    if not needs_guard():
        return False
    if "jax" in sys.modules:
        warnings.warn(
            "mjx_hexapod was imported after jax: the CPU hang guard "
            f"({FLAG}) cannot take effect in this process. Import mjx_hexapod "
            "first or export XLA_FLAGS yourself.",
            RuntimeWarning,
            stacklevel=3,
        )
        return False
    os.environ["XLA_FLAGS"] = (flags + " " + FLAG).strip()
    return True


def _set_cores(tid: int, cores: set) -> None:
    """Thread ``tid`` onto ``cores``; a thread that ended meanwhile is skipped."""
    try:
        os.sched_setaffinity(tid, cores)
    except OSError:
        pass


def pin_threads(cores: set) -> None:
    """Move every thread this process has now to ``cores`` (Linux); threads started later inherit their
    starter's cores. A thread that ended meanwhile is skipped."""
    for tid in os.listdir("/proc/self/task"):
        _set_cores(int(tid), cores)


_SERIALISED = False
_ALL_CORES = None  # the cores of the thread that started the CPU client on one core (guard_cpu_client)


def serialise_cpu_pool() -> bool:
    """Move the process's threads (XLA's CPU pool among them) to one core; see the module docstring.

    Only with jaxlib 0.10.x on Linux, once per process; returns whether it is in force.
    """
    global _SERIALISED
    if _SERIALISED:
        return True
    if os.environ.get("MJX_HEXAPOD_PIN_XLA", "1") == "0" or not needs_guard() or not hasattr(os, "sched_setaffinity"):
        return False
    cores = os.sched_getaffinity(0)
    if len(cores) < 2 or not os.path.isdir("/proc/self/task"):
        return False
    pin_threads({min(cores)})
    os.sched_setaffinity(0, cores)  # this (the calling) thread and the threads it starts later
    _SERIALISED = True
    return True


def _affinities() -> dict:
    """``{thread id: its cores}`` of every thread of this process now."""
    out = {}
    for tid in os.listdir("/proc/self/task"):
        try:
            out[int(tid)] = os.sched_getaffinity(int(tid))
        except OSError:  # a thread that ended meanwhile
            pass
    return out


def guard_cpu_client() -> bool:
    """Make JAX's CPU client start with the process on one core (item 2 of the module docstring).

    Wraps the ``"cpu"`` backend factory of ``jax._src.xla_bridge`` (JAX's own registry; the wrapper calls
    the original): when it runs, every thread goes to the lowest of the caller's cores, the client starts
    there (XLA sizes its thread pools for one core), and every thread that existed before gets its cores
    back. Only with jaxlib 0.10.x on Linux, before the backends have started; a process with one core
    is left as it is. ``MJX_HEXAPOD_PIN_XLA=0`` turns it off. Returns whether the factory is wrapped."""
    if os.environ.get("MJX_HEXAPOD_PIN_XLA", "1") == "0" or not needs_guard() or not hasattr(os, "sched_setaffinity") \
            or not os.path.isdir("/proc/self/task"):
        return False
    import dataclasses

    from jax._src import xla_bridge

    reg = getattr(xla_bridge, "_backend_factories", {}).get("cpu")
    if reg is None or not dataclasses.is_dataclass(reg):
        return False
    if getattr(reg.factory, "one_core", False):
        return True
    if xla_bridge.backends_are_initialized():
        return False
    original = reg.factory

    def factory(*args, **kwargs):
        global _ALL_CORES
        cores = os.sched_getaffinity(0)
        if len(cores) < 2:
            return original(*args, **kwargs)
        _ALL_CORES = cores
        before = _affinities()
        pin_threads({min(cores)})
        try:
            return original(*args, **kwargs)
        finally:
            for tid, mine in before.items():
                _set_cores(tid, mine)

    factory.one_core = True
    xla_bridge._backend_factories["cpu"] = dataclasses.replace(reg, factory=factory)
    return True


@contextlib.contextmanager
def all_cores():
    """The calling thread on every core of the thread that started the CPU client for the block, and back
    on its own cores after it (a native rollout called back from one of the client's threads, which
    :func:`guard_cpu_client` made on one core); nothing where the client did not start so."""
    if _ALL_CORES is None:
        yield
        return
    mine = os.sched_getaffinity(0)
    os.sched_setaffinity(0, _ALL_CORES)
    try:
        yield
    finally:
        os.sched_setaffinity(0, mine)


def sync_cpu_dispatch() -> bool:
    """Run CPU computations inline (``jax_cpu_enable_async_dispatch=False``); see the module docstring.

    Must run before JAX starts its CPU client (the first array or device query); later it cannot take
    effect and warns. Returns whether CPU dispatch is inline.
    """
    if os.environ.get("MJX_HEXAPOD_CPU_ASYNC", "0") == "1":
        return False
    import jax
    from jax._src import xla_bridge

    if not jax.config.read("jax_cpu_enable_async_dispatch"):
        return True
    if xla_bridge.backends_are_initialized():
        warnings.warn(
            "mjx_hexapod.task was imported after JAX started its backends: CPU async dispatch stays on, "
            "and a native-backend rollout (a pure_callback) can hang on one core. Import mjx_hexapod.task "
            "before the first JAX computation, or set jax_cpu_enable_async_dispatch=False yourself.",
            RuntimeWarning,
            stacklevel=3,
        )
        return False
    jax.config.update("jax_cpu_enable_async_dispatch", False)
    return True


ACTIVE = apply()
