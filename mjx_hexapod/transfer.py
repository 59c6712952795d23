"""Knowledge transfer (paper III.B): source features to the target task's initial population.

``transfer(features[S, F], key, config)`` builds ``transfer.n_transfer``
chromosomes from the walking knowledge of ``S`` source gaits, by inverse
kinematics of foot targets (clipped to Table I where a target lies outside
the workspace). What is transferred (``transfer.knowledge``):

* ``"paths"`` (default): each leg's foot path, i.e. the foot positions the
  source's postures command (the path's corners, Fig. 12), in the source's
  posture order, which also carries the phases between legs. Posture ``k``
  of the transferred gait puts every foot where the source's posture ``k``
  put it: the stroke is kept whole (the harmonic rebuild of the first
  version kept only 70% of a 3-posture stroke).
* ``"vectors"``: only each leg's motion vector and phase class (Fig. 13,
  Table III, the paper's words): foot ``m`` at posture ``k`` is
  ``mean_m + Re(c_m e^{2 pi i k / n})``, the path's first harmonic (an
  ellipse along the motion vector), with every leg's phase moved to the
  mean phase of its Table III group.
* ``"harmonic"``: the first harmonic with each leg's own phase (the rebuild
  of this package's first version; it keeps about 70% of a 3-posture
  stroke, 83% of a 4-posture one).

Sources are used in turn; every repeat after the first copy of a source
gets Gaussian jitter (``transfer.foot_noise``, metres) on its foot targets,
so repeats are not clones.

``initial_population`` fills the rest of the population with random
individuals drawn from the same key as the scratch run's population, so the
two conditions differ only in the transferred individuals.

Default share: ``n_transfer = 10`` of 20, the paper's own number (10
chromosomes, one from each of the 10 source trials); the other half stays
random so the target search keeps its diversity.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

from mjx_hexapod import features as feat
from mjx_hexapod.config import DEFAULT, Config
from mjx_hexapod.genome import Chromosome, concatenate
from mjx_hexapod.kinematics import inverse_kinematics
from mjx_hexapod.operators import canonical, init_population


def group_phases(c, tolerance_deg: float):
    """Each leg's first harmonic ``c[6, 3]`` turned so its phase is its Table III group's mean phase.

    Traceable: groups are found as in :func:`features.phase_groups` (greedy
    in leg order, a leg joins the first group whose first leg is within the
    tolerance).
    """
    ph = feat.leg_phases(c)  # [6]
    tol = tolerance_deg / 360.0
    circ = lambda a, b: jnp.abs((a - b + 0.5) % 1.0 - 0.5)
    ref = jnp.full((6,), -1, jnp.int32)  # group reference leg of every leg
    for leg in range(6):
        joins = jnp.array([(ref[j] == j) & (circ(ph[leg], ph[j]) <= tol) for j in range(leg)] + [True])
        first = jnp.argmax(joins)  # an earlier group leader within tolerance, else the leg itself
        ref = ref.at[leg].set(jnp.where(first < leg, first, leg))
    same = ref[:, None] == ref[None, :]
    # circular mean phase of each leg's group
    z = jnp.exp(2j * jnp.pi * ph)
    mean_z = jnp.sum(jnp.where(same, z[None, :], 0), -1)
    target = jnp.angle(mean_z) / (2 * jnp.pi)
    shift = target - ph  # phases move later by `shift` cycles: multiply by e^{-2 pi i shift}
    return c * jnp.exp(-2j * jnp.pi * shift)[:, None]


def foot_targets(features, config: Config = DEFAULT):
    """Foot targets ``[P, 6, 3]`` (body frame) of the transferred gait and its length ``n``."""
    g = config.mgg
    n, mean, c, verts = feat.unpack(features)
    n = jnp.clip(n, g.min_postures, g.max_postures)
    if config.transfer.knowledge == "paths":
        return verts, n
    if config.transfer.knowledge == "vectors":
        c = group_phases(c, config.transfer.phase_tolerance_deg)
    k = jnp.arange(g.padded_postures)
    phase = jnp.exp(2j * jnp.pi * k / n)  # [P]
    return mean[None] + jnp.real(c[None] * phase[:, None, None]), n


def chromosome_from_features(features, key=None, config: Config = DEFAULT, noise: float = 0.0) -> tuple[Chromosome, jax.Array]:
    """One chromosome from one feature vector ``[F]``; returns ``(chromosome, reachable fraction)``."""
    g = config.mgg
    feet, n = foot_targets(features, config)
    if key is not None:
        feet = feet + noise * jax.random.normal(key, feet.shape)
    angles, ok = inverse_kinematics(feet, config)
    mask = jnp.arange(g.padded_postures) < n
    reach = jnp.sum(jnp.where(mask[:, None], ok, False)) / (6 * n)
    chrom = canonical(Chromosome(angles.reshape(g.padded_postures, -1).astype(jnp.float32), n.astype(jnp.int32)), config)
    return chrom, reach


def transfer(features, key, config: Config = DEFAULT) -> Chromosome:
    """Transferred individuals ``Chromosome[n_transfer]`` from source features ``[S, F]``.

    Pure and jittable; ``vmap`` it over seeds.
    """
    n_t = config.transfer.n_transfer
    s = features.shape[0]
    idx = jnp.arange(n_t)
    src = features[idx % s]
    noise = jnp.where(idx < s, 0.0, config.transfer.foot_noise)
    keys = jax.random.split(key, n_t)
    chrom, _ = jax.vmap(lambda f, k, z: chromosome_from_features(f, k, config, z))(src, keys, noise)
    return chrom


def initial_population(features, key, config: Config = DEFAULT) -> Chromosome:
    """The target task's initial population ``[P]``: transferred first, then random.

    The random individuals are those of ``init_population(key)`` after the
    first ``n_transfer``, i.e. the scratch condition's population from the
    same key with its first ``n_transfer`` members replaced.
    """
    n_t = config.transfer.n_transfer
    random = init_population(key, config)
    if n_t == 0:
        return random
    k_t = jax.random.fold_in(key, 7)
    return concatenate([transfer(features, k_t, config), random[n_t:]])
