"""Keep ``import mujoco`` alive where the chosen OpenGL library is missing (applied at package import).

MuJoCo picks its GL backend when it is first imported, from ``MUJOCO_GL``;
with ``MUJOCO_GL=egl`` (or ``osmesa``) and no such library on the machine,
PyOpenGL fails inside ``import mujoco`` (``'NoneType' object has no
attribute 'eglQueryString'``) and nothing runs, not even the GA. The package
never sets ``MUJOCO_GL`` itself (videos render in a child process,
:mod:`mjx_hexapod.render`); if the user set it to a backend whose library
cannot be loaded, this process runs with ``MUJOCO_GL=disable`` instead and
remembers the request in ``MJX_HEXAPOD_GL`` for the renderer to try (and to
name in its reason for skipping the video).
"""

from __future__ import annotations

import ctypes
import os

LIBRARIES = {"egl": ("libEGL.so.1", "libEGL.so"), "osmesa": ("libOSMesa.so.8", "libOSMesa.so.6", "libOSMesa.so")}


def loadable(backend: str) -> bool:
    """Whether the shared library of a headless GL ``backend`` can be opened here."""
    for name in LIBRARIES.get(backend, ()):
        try:
            ctypes.CDLL(name)
            return True
        except OSError:
            continue
    return backend not in LIBRARIES


def protect() -> str | None:
    """Swap an unusable ``MUJOCO_GL`` for ``disable`` before MuJoCo is imported; returns the swapped value."""
    want = os.environ.get("MUJOCO_GL", "").lower().strip()
    if want in LIBRARIES and not loadable(want):
        os.environ["MJX_HEXAPOD_GL"] = want
        os.environ["MUJOCO_GL"] = "disable"
        return want
    return None


SWAPPED = protect()
