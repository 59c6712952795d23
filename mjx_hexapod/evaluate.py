"""``evaluate``: a batch of chromosomes to a fitness record, on either backend.

``make_evaluator`` returns the batched, pure evaluation function the genetic
algorithm calls inside its ``lax.scan``: for MJX it is plain JAX; for the
native simulator it is a ``jax.pure_callback`` into ``mujoco.rollout``, so
the same compiled GA program drives either backend.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

from mjx_hexapod import robot, rollout, terrain as terrain_mod
from mjx_hexapod.config import DEFAULT, Config, ConfigError
from mjx_hexapod.fitness import Fitness, fitness
from mjx_hexapod.genome import Chromosome


def resolve_backend(backend: str) -> str:
    """``"auto"`` is MJX where JAX sees a GPU, the native simulator otherwise."""
    if backend == "auto":
        return "mjx" if any(d.platform == "gpu" for d in jax.devices()) else "native"
    if backend not in rollout.BACKENDS:
        raise ConfigError(f"backend={backend!r} is not allowed: 'auto', 'mjx' or 'native'")
    return backend


def _area(terrain: str, config: Config) -> float:
    return terrain_mod.area_half_width(config) if terrain == "rough" else float("inf")


def _check_terrain(terrain: str) -> None:
    if terrain not in robot.TERRAINS:
        raise ConfigError(f"terrain={terrain!r} is not allowed: one of {robot.TERRAINS}")


def evaluate(chromosomes: Chromosome, terrain: str = "flat", seed: int = 0, backend: str = "mjx",
             config: Config | None = None) -> Fitness:
    """Fitness (Eq. 2) of every chromosome; any batch shape, e.g. ``[batch]`` or ``[runs, batch]``.

    Args:
      chromosomes: postures ``[..., P, 18]``, length ``[...]``.
      terrain: "flat" or "rough"; seed: the rough terrain's seed.
      backend: "mjx", "native" or "auto".
    Returns:
      :class:`~mjx_hexapod.fitness.Fitness` with fields shaped like ``length``.
    """
    config = DEFAULT if config is None else config
    _check_terrain(terrain)
    backend = resolve_backend(backend)
    traj = rollout.rollout(chromosomes, terrain, seed, backend, config)
    return jax.tree.map(np.asarray, fitness(traj, config, _area(terrain, config)))


def make_evaluator(terrain: str, seed: int, backend: str, config: Config):
    """A function ``Chromosome[N] -> Fitness[N]`` usable inside ``jit`` / ``lax.scan``.

    N is fixed by the first call's shape. MJX: traced JAX. Native: a
    ``pure_callback`` to the C simulator (CPU machines).
    """
    _check_terrain(terrain)
    backend = resolve_backend(backend)
    area = _area(terrain, config)
    if backend == "mjx":
        model = robot.make_model(terrain, seed, config)
        mx = rollout.put_model(terrain, int(seed) if terrain == "rough" else 0, config)
        qpos0 = jnp.asarray(robot.initial_qpos(model, config), jnp.float32)
        fn = rollout.mjx_rollout_fn(config)

        def evaluate_mjx(chromosomes: Chromosome) -> Fitness:
            return fitness(fn(mx, chromosomes, qpos0), config, area)

        return evaluate_mjx

    def host(postures, length):
        traj = rollout.rollout_native(Chromosome(np.asarray(postures), np.asarray(length)), terrain, seed, config)
        return traj

    def evaluate_native(chromosomes: Chromosome) -> Fitness:
        n = chromosomes.length.shape[0]
        f = rollout.n_frames(config)
        shapes = rollout.Trajectory(
            body_pos=jax.ShapeDtypeStruct((n, f, 3), jnp.float32),
            body_quat=jax.ShapeDtypeStruct((n, f, 4), jnp.float32),
            feet=jax.ShapeDtypeStruct((n, f, 6, 3), jnp.float32),
            max_qvel=jax.ShapeDtypeStruct((n,), jnp.float32),
            nan=jax.ShapeDtypeStruct((n,), jnp.bool_),
        )
        traj = jax.pure_callback(host, shapes, chromosomes.postures, chromosomes.length)
        return fitness(traj, config, area)

    return evaluate_native
