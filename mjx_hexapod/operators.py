"""Genetic operators on one chromosome (paper Fig. 4 and 5), lifted with ``vmap``.

Every operator takes a key, returns a chromosome of the same padded shape,
keeps lengths inside ``[min_postures, max_postures]`` (at a limit the
mutation is not performed, as the paper says), keeps angles inside Table I
and writes zeros into the padding rows, which nothing reads.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

from mjx_hexapod import constants, kinematics
from mjx_hexapod.config import DEFAULT, Config
from mjx_hexapod.genome import Chromosome, clip_postures


def _canonical(postures, length, config: Config) -> Chromosome:
    mask = jnp.arange(postures.shape[0]) < length
    postures = jnp.where(mask[:, None], clip_postures(postures, config), 0.0)
    return Chromosome(postures, jnp.asarray(length, jnp.int32))


def canonical(c: Chromosome, config: Config = DEFAULT) -> Chromosome:
    """Zero the padding rows and clip the angles (the form every operator returns)."""
    return _canonical(c.postures, c.length, config)


def crossover(key, first: Chromosome, second: Chromosome, config: Config = DEFAULT) -> Chromosome:
    """One-point crossover (Fig. 4): ``first[:c] + second[c:]``, child length = ``second.length``.

    The crossing point ``c`` is a posture boundary drawn uniformly from
    ``1 .. min(n1, n2) - 1`` (inside the shorter parent, so both parents
    contribute). With two parents of one posture the child is ``second``.
    """
    shorter = jnp.minimum(first.length, second.length)
    c = jax.random.randint(key, (), 1, jnp.maximum(shorter, 2))
    c = jnp.where(shorter >= 2, c, 0)
    rows = jnp.arange(first.postures.shape[0])
    postures = jnp.where((rows < c)[:, None], first.postures, second.postures)
    return _canonical(postures, second.length, config)


def insertion(key, c: Chromosome, config: Config = DEFAULT) -> Chromosome:
    """Insertion mutation (Fig. 5): a new posture between two neighbours of the cycle.

    A position ``i`` in ``0..n`` is drawn; the new posture is blended from its
    cyclic neighbours ``p[i-1]`` and ``p[i mod n]`` as ``w p[i-1] + (1-w) p[i]``
    with one Gaussian weight ``w ~ N(0.5, insertion_sigma^2)`` per angle
    (the paper's "overlapping of both side postures with a Gaussian weight"),
    then clipped to Table I. Not performed when ``n == max_postures``.
    """
    g = config.mgg
    n = c.length
    k_pos, k_w = jax.random.split(key)
    i = jax.random.randint(k_pos, (), 0, n + 1)
    left = c.postures[(i - 1) % n]
    right = c.postures[i % n]
    w = 0.5 + g.insertion_sigma * jax.random.normal(k_w, (constants.N_JOINTS,))
    new = w * left + (1.0 - w) * right
    rows = jnp.arange(c.postures.shape[0])
    shifted = jnp.concatenate([c.postures[:1], c.postures[:-1]], 0)
    postures = jnp.where((rows < i)[:, None], c.postures, jnp.where((rows == i)[:, None], new, shifted))
    ok = n < g.max_postures
    return _canonical(jnp.where(ok, postures, c.postures), jnp.where(ok, n + 1, n), config)


def deletion(key, c: Chromosome, config: Config = DEFAULT) -> Chromosome:
    """Deletion mutation (Fig. 5): remove the posture at a random position ``0..n-1``.

    Not performed when ``n == min_postures``.
    """
    n = c.length
    i = jax.random.randint(key, (), 0, n)
    rows = jnp.arange(c.postures.shape[0])
    shifted = jnp.concatenate([c.postures[1:], c.postures[-1:]], 0)
    postures = jnp.where((rows < i)[:, None], c.postures, shifted)
    ok = n > config.mgg.min_postures
    return _canonical(jnp.where(ok, postures, c.postures), jnp.where(ok, n - 1, n), config)


def replacement(key, c: Chromosome, config: Config = DEFAULT) -> Chromosome:
    """Replacement mutation (Table II "replace", Fig. 5 "Exchange").

    ``mgg.replacement="exchange"`` (default): two distinct postures of the
    cycle exchange places. Fig. 5 draws this third mutation as an exchange,
    and the text says the mutations "are performed by chromosome order", so
    the default reading changes the order of postures, not their angles.
    ``"resample"``: one posture is replaced by a new uniformly random posture
    inside Table I, the other reading of Table II's "replace".
    """
    n = c.length
    k_i, k_j, k_u = jax.random.split(key, 3)
    i = jax.random.randint(k_i, (), 0, n)
    rows = jnp.arange(c.postures.shape[0])
    if config.mgg.replacement == "exchange":
        j = (i + jax.random.randint(k_j, (), 1, jnp.maximum(n, 2))) % n  # j != i when n >= 2
        pi, pj = c.postures[i], c.postures[j]
        postures = jnp.where((rows == i)[:, None], pj, jnp.where((rows == j)[:, None], pi, c.postures))
    else:
        lo, hi = kinematics.joint_limits(config)
        new = jnp.asarray(lo, jnp.float32) + jax.random.uniform(k_u, (constants.N_JOINTS,)) * jnp.asarray(hi - lo, jnp.float32)
        postures = jnp.where((rows == i)[:, None], new, c.postures)
    return _canonical(postures, n, config)


def make_offspring(key, first: Chromosome, second: Chromosome, config: Config = DEFAULT) -> Chromosome:
    """One child: crossover (at ``crossover_rate``), then each mutation at its Table II rate."""
    g = config.mgg
    k_swap, k_cx, k_pcx, k_ins, k_pins, k_del, k_pdel, k_rep, k_prep = jax.random.split(key, 9)
    swap = jax.random.bernoulli(k_swap)
    a = jax.tree.map(lambda x, y: jnp.where(swap, y, x), first, second)
    b = jax.tree.map(lambda x, y: jnp.where(swap, x, y), first, second)

    def maybe(k_p, rate, out, base):
        do = jax.random.bernoulli(k_p, rate)
        return jax.tree.map(lambda x, y: jnp.where(do, x, y), out, base)

    child = maybe(k_pcx, g.crossover_rate, crossover(k_cx, a, b, config), canonical(b, config))
    child = maybe(k_pins, g.insertion_rate, insertion(k_ins, child, config), child)
    child = maybe(k_pdel, g.deletion_rate, deletion(k_del, child, config), child)
    child = maybe(k_prep, g.replacement_rate, replacement(k_rep, child, config), child)
    return child
