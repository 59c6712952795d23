"""mjx_hexapod: MGG-evolved hexapod gaits in MuJoCo MJX, with knowledge transfer to rough terrain.

Reproduces "Motion Generation of Multi-Legged Robot by using Knowledge
Transfer in Rough Terrain" at accelerator speed. Import this package before
jax: it applies the CPU hang guard for jaxlib 0.10 (``_xla_guard``).
"""

from mjx_hexapod import _xla_guard  # noqa: F401  (must run before jax is imported)
from mjx_hexapod.viz import _ensure_gl as _gl  # noqa: E402

_gl()  # headless rendering: MuJoCo picks its GL backend when it is first imported

from mjx_hexapod.config import Config, ConfigError, DEFAULT  # noqa: E402
from mjx_hexapod.evaluate import evaluate, make_evaluator  # noqa: E402
from mjx_hexapod.fitness import Fitness  # noqa: E402
from mjx_hexapod.gaits import tripod_gait  # noqa: E402
from mjx_hexapod.genome import Chromosome  # noqa: E402
from mjx_hexapod.kinematics import forward_kinematics, inverse_kinematics  # noqa: E402
from mjx_hexapod.robot import make_model  # noqa: E402
from mjx_hexapod.rollout import Trajectory  # noqa: E402

__version__ = "0.1.0"

__all__ = [
    "Chromosome",
    "Config",
    "ConfigError",
    "DEFAULT",
    "Fitness",
    "Trajectory",
    "evaluate",
    "forward_kinematics",
    "inverse_kinematics",
    "make_evaluator",
    "make_model",
    "tripod_gait",
]
