"""CPU hang guard for jaxlib 0.10.x, applied before jax is imported.

With jaxlib 0.10.2 on CPU, several MJX programs (``lax.scan`` rollouts on
boxes or height fields) compile and then hang forever inside
``block_until_ready`` (jax-ml/jax#39257, ``shared/MJX-NOTES.md``). An empty
``--xla_cpu_experimental_ynn_fusion_type=`` makes them finish. The flag only
exists in the XLA of that jaxlib line, and XLA aborts on unknown flags, so it
is added only when the installed jaxlib is 0.10.x and only if the user has not
set it already. GPU programs ignore CPU flags.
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


ACTIVE = apply()
