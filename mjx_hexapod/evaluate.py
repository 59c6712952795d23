"""``evaluate``: the one-line convenience around :class:`mjx_hexapod.task.HexapodTask`."""

from __future__ import annotations

import jax
import numpy as np

from mjx_hexapod.config import DEFAULT, Config
from mjx_hexapod.fitness import Fitness
from mjx_hexapod.genome import Chromosome
from mjx_hexapod.task import HexapodTask, resolve_backend  # noqa: F401  (resolve_backend re-exported)


def evaluate(chromosomes: Chromosome, terrain: str = "flat", seed: int = 0, backend: str = "mjx",
             config: Config | None = None, key=None, samples: int | None = None) -> Fitness:
    """Fitness (Eq. 2) of every chromosome; any batch shape, e.g. ``[batch]`` or ``[runs, batch]``.

    Builds a :class:`HexapodTask` (model, terrain) for the call; for many
    calls build the task once and use ``task.evaluate``.

    Args:
      chromosomes: postures ``[..., P, 18]``, length ``[...]``.
      terrain: "flat" or "rough"; seed: the rough terrain's seed.
      backend: "mjx", "native" or "auto".
      key, samples: robust evaluation (see :meth:`HexapodTask.evaluate`).
    Returns:
      :class:`~mjx_hexapod.fitness.Fitness` with numpy fields shaped like ``length``.
    """
    task = HexapodTask(terrain, seed, DEFAULT if config is None else config, backend)
    return jax.tree.map(np.asarray, task.evaluate(chromosomes, key, samples))
