"""Genetic operators on one chromosome (paper Fig. 4 and 5), and the hexapod's MGG variation.

Every operator takes a key, returns a chromosome of the same padded shape,
keeps lengths inside ``[min_postures, max_postures]`` (at a limit the
mutation is not performed, as the paper says), keeps angles inside Table I
and writes zeros into the padding rows, which nothing reads.

:class:`HexapodVariation` is the ``variation(key, a, b, params) -> child``
that :class:`mjx_hexapod.mgg.MGG` calls: crossover, then each mutation at
its rate. The rates and Gaussian widths are a traced :class:`VariationParams`
pytree (a sweep over them does not recompile); the posture limits, padding,
Table I and the replacement kind are static (they fix shapes or branches).
"""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp

from mjx_hexapod import constants, kinematics
from mjx_hexapod.config import DEFAULT, Config
from mjx_hexapod.genome import Chromosome, clip_postures, random_population


@jax.tree_util.register_dataclass
@dataclasses.dataclass(frozen=True)
class VariationParams:
    """Traced rates (Table II) and widths of the hexapod variation; scalars."""

    crossover_rate: jax.Array
    insertion_rate: jax.Array
    deletion_rate: jax.Array
    replacement_rate: jax.Array
    insertion_sigma: jax.Array
    angle_rate: jax.Array
    angle_sigma: jax.Array


def variation_params(config: Config = DEFAULT) -> VariationParams:
    """The config's ``mgg`` rates as traced params."""
    g = config.mgg
    f = jnp.float32
    return VariationParams(f(g.crossover_rate), f(g.insertion_rate), f(g.deletion_rate), f(g.replacement_rate),
                           f(g.insertion_sigma), f(g.angle_rate), f(jnp.deg2rad(g.angle_sigma_deg)))


def _canonical(postures, length, config: Config) -> Chromosome:
    mask = jnp.arange(postures.shape[0]) < length
    postures = jnp.where(mask[:, None], clip_postures(postures, config), 0.0)
    return Chromosome(postures, jnp.asarray(length, jnp.int32))


def canonical(c: Chromosome, config: Config = DEFAULT) -> Chromosome:
    """Zero the padding rows and clip the angles (the form every operator returns)."""
    return _canonical(c.postures, c.length, config)


def init_population(key, config: Config = DEFAULT, n: int | None = None) -> Chromosome:
    """Random initial population ``[n]`` (default ``mgg.population``): n postures uniform in
    min..max, angles uniform in Table I, canonical form."""
    pop = random_population(key, config.mgg.population if n is None else n, config)
    return jax.vmap(lambda c: canonical(c, config))(pop)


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


def insertion(key, c: Chromosome, config: Config = DEFAULT, sigma=None) -> Chromosome:
    """Insertion mutation (Fig. 5): a new posture between two neighbours of the cycle.

    A position ``i`` in ``0..n`` is drawn; the new posture is blended from its
    cyclic neighbours ``p[i-1]`` and ``p[i mod n]`` as ``w p[i-1] + (1-w) p[i]``
    with one Gaussian weight ``w ~ N(0.5, sigma^2)`` per angle (the paper's
    "overlapping of both side postures with a Gaussian weight"; ``sigma``
    defaults to ``mgg.insertion_sigma``), then clipped to Table I. Not
    performed when ``n == max_postures``.
    """
    g = config.mgg
    sigma = g.insertion_sigma if sigma is None else sigma
    n = c.length
    k_pos, k_w = jax.random.split(key)
    i = jax.random.randint(k_pos, (), 0, n + 1)
    left = c.postures[(i - 1) % n]
    right = c.postures[i % n]
    w = 0.5 + sigma * jax.random.normal(k_w, (constants.N_JOINTS,))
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


def angle_mutation(key, c: Chromosome, config: Config = DEFAULT, sigma=None) -> Chromosome:
    """Gaussian change of one posture's angles: posture ``i`` in ``0..n-1`` gets ``N(0, sigma^2)`` added
    to each of its 18 angles (radians; ``sigma`` defaults to ``mgg.angle_sigma_deg``), clipped to Table I.

    Not one of the paper's operators: with the default ``exchange`` replacement no other
    operator changes an angle value except insertion's blend (issue 10's ablation).
    """
    sigma = jnp.deg2rad(config.mgg.angle_sigma_deg) if sigma is None else sigma
    k_i, k_n = jax.random.split(key)
    i = jax.random.randint(k_i, (), 0, c.length)
    rows = jnp.arange(c.postures.shape[0])
    noise = sigma * jax.random.normal(k_n, (constants.N_JOINTS,))
    postures = jnp.where((rows == i)[:, None], c.postures + noise, c.postures)
    return _canonical(postures, c.length, config)


class HexapodVariation:
    """The hexapod's ``variation(key, a, b, params) -> child`` for :class:`mjx_hexapod.mgg.MGG`.

    One child: the parents' order is drawn at random, crossover at
    ``crossover_rate``, then insertion, deletion, replacement (each at its
    Table II rate) and the optional angle mutation (``angle_rate``, 0 by
    default). ``default_params`` are the config's ``mgg`` rates.
    """

    def __init__(self, config: Config = DEFAULT):
        self.config = config

    @property
    def default_params(self) -> VariationParams:
        return variation_params(self.config)

    def __call__(self, key, first: Chromosome, second: Chromosome, params: VariationParams | None = None) -> Chromosome:
        config = self.config
        params = self.default_params if params is None else params
        k_swap, k_cx, k_pcx, k_ins, k_pins, k_del, k_pdel, k_rep, k_prep = jax.random.split(key, 9)
        swap = jax.random.bernoulli(k_swap)
        a = jax.tree.map(lambda x, y: jnp.where(swap, y, x), first, second)
        b = jax.tree.map(lambda x, y: jnp.where(swap, x, y), first, second)

        def maybe(k_p, rate, out, base):
            do = jax.random.bernoulli(k_p, rate)
            return jax.tree.map(lambda x, y: jnp.where(do, x, y), out, base)

        child = maybe(k_pcx, params.crossover_rate, crossover(k_cx, a, b, config), canonical(b, config))
        child = maybe(k_pins, params.insertion_rate, insertion(k_ins, child, config, params.insertion_sigma), child)
        child = maybe(k_pdel, params.deletion_rate, deletion(k_del, child, config), child)
        child = maybe(k_prep, params.replacement_rate, replacement(k_rep, child, config), child)
        # Drawn from a key of its own so that angle_rate = 0 leaves the paper's stream untouched.
        k_ang, k_pang = jax.random.split(jax.random.fold_in(key, 10))
        child = maybe(k_pang, params.angle_rate, angle_mutation(k_ang, child, config, params.angle_sigma), child)
        return child


def make_offspring(key, first: Chromosome, second: Chromosome, config: Config = DEFAULT,
                   params: VariationParams | None = None) -> Chromosome:
    """One child of two parents with the config's rates (see :class:`HexapodVariation`)."""
    return HexapodVariation(config)(key, first, second, params)
