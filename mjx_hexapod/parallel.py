"""The runs axis spread over every local device (``jax.sharding``): one program, results equal to one device.

Runs are independent (each owns its key, :mod:`mjx_hexapod.evolution`), so
a :class:`~mjx_hexapod.evolution.RunsState` can be split along its leading
runs axis with a ``NamedSharding`` over a 1-D mesh named ``"runs"``; the
compiled chunk then runs as SPMD over the devices (XLA partitions the
``vmap`` over runs) and the task's model arrays are replicated. ``R`` runs
go to the largest number of devices that divides ``R``.

Several hosts: start the same command on every host after
``jax.distributed.initialize(coordinator_address, num_processes, process_id)``
(see ``docs/performance.md``); ``jax.devices()`` then lists every host's
devices and the same mesh spans them.
"""

from __future__ import annotations

import jax
import numpy as np
from jax.sharding import Mesh, NamedSharding, PartitionSpec


def runs_mesh(n_runs: int, devices=None) -> Mesh | None:
    """A 1-D mesh ``("runs",)`` over the most devices that divide ``n_runs``; None for one device."""
    devices = jax.devices() if devices is None else list(devices)
    k = max(d for d in range(1, len(devices) + 1) if n_runs % d == 0)
    if k == 1:
        return None
    return Mesh(np.asarray(devices[:k]), ("runs",))


def shard_runs(tree, mesh: Mesh | None):
    """Place every leaf of ``tree`` split along its leading (runs) axis over ``mesh`` (no-op without one)."""
    if mesh is None:
        return tree
    spec = NamedSharding(mesh, PartitionSpec("runs"))
    return jax.tree.map(lambda x: jax.device_put(x, spec), tree)


def replicate(tree, mesh: Mesh | None):
    """Place every leaf of ``tree`` whole on every device of ``mesh`` (no-op without one)."""
    if mesh is None:
        return tree
    spec = NamedSharding(mesh, PartitionSpec())
    return jax.tree.map(lambda x: jax.device_put(x, spec), tree)
