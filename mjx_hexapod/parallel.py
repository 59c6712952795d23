"""The runs axis spread over every local device (``jax.sharding``): one program, results equal to one device.

Runs are independent (each owns its key, :mod:`mjx_hexapod.evolution`), so
a :class:`~mjx_hexapod.evolution.RunsState` can be split along its leading
runs axis with a ``NamedSharding`` over a 1-D mesh named ``"runs"``; the
compiled chunk then runs as SPMD over the devices (XLA partitions the
``vmap`` over runs) and the task's model arrays are replicated. ``R`` runs
go to the largest number of devices that divides ``R``.

Several processes (hosts): :func:`initialize` (the scripts' ``--coordinator-address``,
``--num-processes`` and ``--process-id``) joins JAX's distributed runtime; ``jax.devices()`` then lists
every process's devices and :func:`runs_mesh` spans them, the same number from each process. Every
process runs the same program on its own shard of the runs; :func:`to_host` gathers a state that spans
processes (``process_allgather``), :func:`from_primary` hands every process process 0's value of what is
computed outside the sharded program (initial states, transfer features), and :func:`any_process` makes
them agree on a stop. ``docs/performance.md`` ("Several GPUs") gives the command lines.
"""

from __future__ import annotations

from pathlib import Path

import jax
import numpy as np
from jax.sharding import Mesh, NamedSharding, PartitionSpec

BARRIER_TIMEOUT_S = 24 * 3600  # how long a process waits for the others (process 0's report) at a barrier
JOIN_TIMEOUT_S = 300  # how long a starting process waits for all the others to join (then JAX aborts it)


def initialize(coordinator_address: str, num_processes: int, process_id: int) -> None:
    """Join JAX's distributed runtime as process ``process_id`` of ``num_processes`` (before any other JAX
    work). On a CPU the processes' collectives go through gloo. The processes that only evolve wait for
    process 0's report at an explicit barrier (:func:`wait_for_all`, up to :data:`BARRIER_TIMEOUT_S`);
    the runtime's shutdown keeps JAX's default wait, so a process whose partner failed exits."""
    if num_processes < 1 or not 0 <= process_id < num_processes:
        raise ValueError(f"--process-id={process_id} with --num-processes={num_processes}: the process id "
                         f"must be in 0..{num_processes - 1}")
    import inspect

    jax.config.update("jax_cpu_collectives_implementation", "gloo")
    kw = {"coordinator_address": coordinator_address, "num_processes": num_processes, "process_id": process_id,
          "initialization_timeout": JOIN_TIMEOUT_S}
    known = inspect.signature(jax.distributed.initialize).parameters
    jax.distributed.initialize(**{k: v for k, v in kw.items() if k in known})


def is_primary() -> bool:
    """Whether this process is process 0, the one that writes the report (always, with one process)."""
    return jax.process_index() == 0


def process_folder(folder) -> Path:
    """This process's run folder for the folder named on the command line: that folder for process 0,
    with ``-processK`` added for process K > 0 (its config and metrics rows)."""
    k = jax.process_index()
    return Path(folder) if k == 0 else Path(f"{Path(folder)}-process{k}")


def named_folder(folder) -> Path:
    """The folder named on the command line for this process's run folder (:func:`process_folder` undone)."""
    folder, k = Path(folder), jax.process_index()
    tail = f"-process{k}"
    return folder.with_name(folder.name[: -len(tail)]) if k and folder.name.endswith(tail) else folder


def runs_mesh(n_runs: int, devices=None) -> Mesh | None:
    """A 1-D mesh ``("runs",)`` over the most devices that divide ``n_runs``; None for one device.

    Devices of several processes: the same number from each process (runs split evenly over the
    processes, each process's runs over its devices); :class:`ValueError` if ``n_runs`` does not divide
    by the number of processes."""
    devices = jax.devices() if devices is None else list(devices)
    procs = sorted({d.process_index for d in devices})
    if len(procs) == 1:
        k = max(d for d in range(1, len(devices) + 1) if n_runs % d == 0)
        return None if k == 1 else Mesh(np.asarray(devices[:k]), ("runs",))
    local = {p: [d for d in devices if d.process_index == p] for p in procs}
    fits = [m for m in range(1, min(len(v) for v in local.values()) + 1) if n_runs % (len(procs) * m) == 0]
    if not fits:
        raise ValueError(f"{n_runs} runs cannot be split evenly over {len(procs)} processes")
    return Mesh(np.asarray([d for p in procs for d in local[p][:max(fits)]]), ("runs",))


def spans_processes(mesh: Mesh | None) -> bool:
    """Whether ``mesh`` holds devices of more than one process."""
    return mesh is not None and len({d.process_index for d in mesh.devices.flat}) > 1


def to_host(tree):
    """A numpy copy of every leaf; a leaf spread over several processes' devices is gathered whole (a
    collective: every process must call it at the same point)."""
    from jax.experimental import multihost_utils

    def one(x):
        if isinstance(x, jax.Array) and not x.is_fully_addressable:
            return np.asarray(multihost_utils.process_allgather(x, tiled=True))
        return np.asarray(x)

    return jax.tree.map(one, tree)


def from_primary(tree):
    """Process 0's value of every leaf of ``tree``, in every process (numpy leaves; ``tree`` itself with
    one process). For what each process computes alone outside the sharded program, so all go on from
    one value even where their devices would differ in the last bits."""
    if jax.process_count() == 1:
        return tree
    from jax.experimental import multihost_utils

    return jax.tree.map(np.asarray, multihost_utils.broadcast_one_to_all(jax.tree.map(np.asarray, tree)))


def any_process(flag: bool) -> bool:
    """Whether ``flag`` holds in any process (every process must call it at the same point)."""
    if jax.process_count() == 1:
        return bool(flag)
    from jax.experimental import multihost_utils

    return bool(np.asarray(multihost_utils.process_allgather(np.int32(bool(flag)))).max())


_BARRIERS: dict[str, int] = {}


def wait_for_all(name: str) -> None:
    """Block until every process has called ``wait_for_all(name)`` as often as this one (no-op with one
    process): the n-th call of a name is its own barrier, so a study's conditions each wait once."""
    if jax.process_count() == 1:
        return
    _BARRIERS[name] = _BARRIERS.get(name, 0) + 1
    name = f"{name} #{_BARRIERS[name]}"
    from jax._src import distributed

    client = getattr(distributed.global_state, "client", None)
    if client is None or not hasattr(client, "wait_at_barrier"):
        from jax.experimental import multihost_utils

        multihost_utils.sync_global_devices(name)
        return
    client.wait_at_barrier(name, timeout_in_ms=BARRIER_TIMEOUT_S * 1000)


def shard_runs_map(fn, mesh: Mesh, out_runs_axes=(0,)):
    """``fn(runs_tree, *replicated)`` as a ``shard_map`` over ``mesh``: each device calls ``fn`` on its
    own runs (the first argument's leaves split along their leading axis), the other arguments whole,
    and the outputs joined along the runs axis, which is ``out_runs_axes[i]`` in the ``i``-th output
    (a ``lax.scan``'s stacked outputs carry it second). For a program whose parts XLA cannot partition
    (MuJoCo Warp's custom call), so that no device gathers the others' runs."""
    from jax.sharding import PartitionSpec as P

    def spec(axis):
        return P(*([None] * axis + ["runs"]))

    def mapped(runs_tree, *rest):
        return jax.shard_map(fn, mesh=mesh, in_specs=(spec(0),) + (P(),) * len(rest),
                             out_specs=tuple(spec(a) for a in out_runs_axes), check_vma=False)(runs_tree, *rest)

    return mapped


def shard_runs(tree, mesh: Mesh | None):
    """Place every leaf of ``tree`` split along its leading (runs) axis over ``mesh`` (no-op without one)."""
    if mesh is None:
        return tree
    spec = NamedSharding(mesh, PartitionSpec("runs"))
    return jax.tree.map(lambda x: jax.device_put(_whole(x, mesh), spec), tree)


def replicate(tree, mesh: Mesh | None):
    """Place every leaf of ``tree`` whole on every device of ``mesh`` (no-op without one)."""
    if mesh is None:
        return tree
    spec = NamedSharding(mesh, PartitionSpec())
    return jax.tree.map(lambda x: jax.device_put(_whole(x, mesh), spec), tree)


def _whole(x, mesh: Mesh):
    """``x`` as numpy where ``mesh`` spans processes (every process holds the whole value and places its
    shards from it); ``x`` itself otherwise."""
    return np.asarray(x) if spans_processes(mesh) and isinstance(x, jax.Array) else x
