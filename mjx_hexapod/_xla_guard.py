"""CPU hang guards for jaxlib 0.10.x, applied before jax is imported.

1. With jaxlib 0.10.2 on CPU, several MJX programs (``lax.scan`` rollouts on
   boxes or height fields) compile and then hang forever inside
   ``block_until_ready`` (jax-ml/jax#39257, ``shared/MJX-NOTES.md``). An empty
   ``--xla_cpu_experimental_ynn_fusion_type=`` makes them finish. The flag
   only exists in the XLA of that jaxlib line, and XLA aborts on unknown
   flags, so it is added only when the installed jaxlib is 0.10.x and only if
   the user has not set it already. GPU programs ignore CPU flags.
2. Even with the flag, a vmapped MJX rollout of a few dozen rollouts (the
   window terrain, ``[runs, population]`` batches) hung on a 2-core machine
   with XLA's CPU thread pool spread over both cores, and ran when the pool
   was started on one core (``taskset -c 0`` did the same). So, on a machine
   without an NVIDIA device and with jaxlib 0.10.x, :func:`pin_cpu_pool`
   starts JAX's CPU client with the process pinned to one core and then
   restores the affinity: XLA's own threads stay on that core, every thread
   started later (MuJoCo's native rollout pool) may use all cores.
   ``MJX_HEXAPOD_PIN_XLA=0`` turns it off.
"""

from __future__ import annotations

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


def pin_cpu_pool() -> bool:
    """Start JAX's CPU client on one core (see the module docstring); returns whether it did."""
    if os.environ.get("MJX_HEXAPOD_PIN_XLA", "1") == "0" or not needs_guard() or "jax" in sys.modules:
        return False
    if os.path.exists("/dev/nvidiactl") or not hasattr(os, "sched_setaffinity"):
        return False
    if os.environ.get("JAX_PLATFORMS", "cpu").split(",")[0] not in ("", "cpu"):
        return False
    cores = os.sched_getaffinity(0)
    if len(cores) < 2:
        return False
    os.sched_setaffinity(0, {min(cores)})
    try:
        import jax
        import jax.numpy as jnp

        jax.block_until_ready(jnp.zeros(2) + 1)  # the CPU client and its thread pool start here
    finally:
        os.sched_setaffinity(0, cores)
    return True


ACTIVE = apply()
PINNED = pin_cpu_pool()
