"""mjx_hexapod: MGG-evolved hexapod gaits in MuJoCo MJX, with knowledge transfer to rough terrain.

Reproduces "Motion Generation of Multi-Legged Robot by using Knowledge
Transfer in Rough Terrain" at accelerator speed. Import this package before
jax: it applies the CPU hang guard for jaxlib 0.10 (``_xla_guard``).

Importing the package loads nothing else: the names below are imported when
first used, so ``import mjx_hexapod.mgg`` (the optimiser) works on a machine
without MuJoCo, and nothing touches OpenGL unless a video is rendered.
"""

from mjx_hexapod import _gl  # noqa: F401  (before mujoco: an unusable MUJOCO_GL must not break the import)
from mjx_hexapod import _xla_guard  # noqa: F401  (must run before jax is imported)

__version__ = "0.2.0"

_LAZY = {
    "Chromosome": ("mjx_hexapod.genome", "Chromosome"),
    "Config": ("mjx_hexapod.config", "Config"),
    "ConfigError": ("mjx_hexapod.config", "ConfigError"),
    "DEFAULT": ("mjx_hexapod.config", "DEFAULT"),
    "Fitness": ("mjx_hexapod.fitness", "Fitness"),
    "HexapodTask": ("mjx_hexapod.task", "HexapodTask"),
    "MGG": ("mjx_hexapod.mgg", "MGG"),
    "Trajectory": ("mjx_hexapod.rollout", "Trajectory"),
    "evaluate": ("mjx_hexapod.task", "evaluate"),
    "forward_kinematics": ("mjx_hexapod.kinematics", "forward_kinematics"),
    "inverse_kinematics": ("mjx_hexapod.kinematics", "inverse_kinematics"),
    "make_model": ("mjx_hexapod.robot", "make_model"),
    "tripod_gait": ("mjx_hexapod.gaits", "tripod_gait"),
}

__all__ = sorted(_LAZY)


def __getattr__(name):
    if name in _LAZY:
        import importlib

        module, attr = _LAZY[name]
        value = getattr(importlib.import_module(module), attr)
        globals()[name] = value
        return value
    raise AttributeError(f"module 'mjx_hexapod' has no attribute {name!r}")


def __dir__():
    return sorted(list(globals()) + list(_LAZY))
