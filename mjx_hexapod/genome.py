"""The chromosome of paper Fig. 3 and how it is played as joint targets.

A chromosome is one walking cycle: ``n`` postures (3..6, the posture-count
gene) of 18 joint angles each, padded to ``padded_postures`` rows and masked
by ``arange(padded) < length``. Padding rows are never read: every index
into ``postures`` is taken modulo ``length``.
"""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp

from mjx_hexapod import constants, kinematics
from mjx_hexapod.config import DEFAULT, Config


@jax.tree_util.register_dataclass
@dataclasses.dataclass(frozen=True)
class Chromosome:
    """A batch of gaits: ``postures[..., P, 18]`` radians (leg-major), ``length[...]`` int32."""

    postures: jax.Array
    length: jax.Array

    @property
    def mask(self) -> jax.Array:
        """``[..., P]`` True for the postures in the cycle."""
        return jnp.arange(self.postures.shape[-2]) < self.length[..., None]

    @property
    def batch_shape(self) -> tuple:
        return tuple(self.length.shape)

    def __getitem__(self, idx) -> "Chromosome":
        return Chromosome(self.postures[idx], self.length[idx])

    def reshape(self, *shape) -> "Chromosome":
        p = self.postures.shape[-2:]
        return Chromosome(self.postures.reshape(*shape, *p), self.length.reshape(*shape))


def stack(chromosomes) -> Chromosome:
    """Stack a list of chromosomes along a new leading axis."""
    return jax.tree.map(lambda *xs: jnp.stack(xs), *chromosomes)


def concatenate(chromosomes, axis: int = 0) -> Chromosome:
    return jax.tree.map(lambda *xs: jnp.concatenate(xs, axis), *chromosomes)


def clip_postures(postures, config: Config = DEFAULT):
    """Clip angles to Table I (targets outside the ranges are never passed through)."""
    lo, hi = kinematics.joint_limits(config)
    return jnp.clip(postures, jnp.asarray(lo, postures.dtype), jnp.asarray(hi, postures.dtype))


def make_chromosome(postures, config: Config = DEFAULT) -> Chromosome:
    """Build a chromosome from a list of n postures (``[n, 18]`` or ``[n, 6, 3]``), padding to P."""
    p = jnp.asarray(postures, jnp.float32).reshape(-1, constants.N_JOINTS)
    n = p.shape[0]
    pad = config.mgg.padded_postures
    if not 1 <= n <= pad:
        raise ValueError(f"a chromosome has 1..{pad} postures (mgg.padded_postures), got {n}")
    p = jnp.concatenate([p, jnp.broadcast_to(p[-1:], (pad - n, constants.N_JOINTS))], 0)
    return Chromosome(clip_postures(p, config), jnp.asarray(n, jnp.int32))


def random_chromosome(key, config: Config = DEFAULT) -> Chromosome:
    """A random individual: n uniform in min..max postures, angles uniform in Table I."""
    g = config.mgg
    k_len, k_ang = jax.random.split(key)
    lo, hi = kinematics.joint_limits(config)
    u = jax.random.uniform(k_ang, (g.padded_postures, constants.N_JOINTS))
    postures = jnp.asarray(lo, jnp.float32) + u * jnp.asarray(hi - lo, jnp.float32)
    length = jax.random.randint(k_len, (), g.min_postures, g.max_postures + 1).astype(jnp.int32)
    return Chromosome(postures, length)


def random_population(key, n: int, config: Config = DEFAULT) -> Chromosome:
    return jax.vmap(lambda k: random_chromosome(k, config))(jax.random.split(key, n))


def posture_steps(length, config: Config = DEFAULT):
    """Physics steps per posture of a chromosome of ``length`` postures (int, traced if ``length`` is).

    ``control.timing="posture"``: ``posture_duration / timestep`` whatever the
    length (the paper's reading: a 3-posture cycle is half as long as a
    6-posture one). ``"cycle"``: ``cycle_period / (length * timestep)``, so
    every cycle lasts the same time.
    """
    k = config.control
    if k.timing == "posture":
        return jnp.asarray(config.steps_per_posture, jnp.int32)
    per = jnp.round(k.cycle_period / (k.timestep * jnp.asarray(length, jnp.float32)))
    return jnp.maximum(per, 1).astype(jnp.int32)


def joint_targets(chromosome: Chromosome, step, config: Config = DEFAULT):
    """Joint targets ``[18]`` of one chromosome at physics step ``step`` (int).

    The robot stands in the Table I initial posture for ``settle_time``; then
    segment ``k`` (:func:`posture_steps` long) moves the target from posture
    ``k-1`` to posture ``k`` (indices modulo n; segment 0 starts from the
    initial posture), linearly (``interpolation="linear"``) or by holding
    posture ``k`` (``"hold"``). The cycle repeats until the episode ends. With ``control.start_ramp`` > 0
    the walk's targets blend in from the initial posture: at walking step ``i`` the target is
    ``init + w (target - init)`` with ``w = min(1, (i + 1) dt / start_ramp)``.
    """
    init = jnp.asarray(kinematics.initial_posture(config), jnp.float32)
    sp = posture_steps(chromosome.length, config)
    walk = step - config.settle_steps
    walked = jnp.maximum(walk, 0)  # walking steps before this one (0 while settling)
    seg = walked // sp
    frac = (walked % sp + 1) / sp
    n = chromosome.length
    cur = chromosome.postures[seg % n]
    prev = jnp.where(seg == 0, init, chromosome.postures[(seg - 1) % n])
    if config.control.interpolation == "linear":
        target = prev + frac * (cur - prev)
    else:
        target = cur
    ramp = config.control.start_ramp / config.control.timestep  # walking steps of the blend-in (static)
    if ramp > 0:
        target = init + jnp.clip((walked + 1) / ramp, 0.0, 1.0) * (target - init)
    target = jnp.where(walk < 0, init, target)
    return clip_postures(target, config)


def control_schedule(chromosomes: Chromosome, config: Config = DEFAULT):
    """Targets for every physics step of an episode, ``[..., total_steps, 18]``."""
    steps = jnp.arange(config.total_steps)
    one = jax.vmap(lambda c: jax.vmap(lambda s: joint_targets(c, s, config))(steps))
    flat = chromosomes.reshape(-1)
    out = one(flat)
    return out.reshape(chromosomes.batch_shape + out.shape[1:])
