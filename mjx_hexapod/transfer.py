"""Knowledge transfer (paper III.B): source features to the target task's initial population.

``transfer(features[S, F], key, config)`` builds ``transfer.n_transfer``
chromosomes that reproduce each source gait's foot motion and inter-leg
phases: for a source with ``n`` postures, posture ``k`` puts foot ``m`` at
``mean_m + Re(c_m e^{2 pi i k / n})`` (the path's mean plus its first
harmonic, at the phase of posture ``k``), and inverse kinematics turns those
foot targets into joint angles (clipped to Table I where a target lies
outside the workspace). Sources are used in turn; every repeat after the
first copy of a source gets Gaussian jitter (``transfer.foot_noise``, metres)
on its foot targets, so repeats are not clones.

``initial_population`` fills the rest of the population of 20 with random
individuals drawn from the same key as the scratch run's population, so the
two conditions differ only in the transferred individuals.

Default share: ``n_transfer = 10`` of 20, the paper's own number (10
chromosomes, one from each of the 10 source trials); the other half stays
random so the target search keeps its diversity (the paper's concern about
transferred knowledge trapping the search in a local optimum).
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

from mjx_hexapod import features as feat
from mjx_hexapod.config import DEFAULT, Config
from mjx_hexapod.genome import Chromosome, concatenate
from mjx_hexapod.kinematics import inverse_kinematics
from mjx_hexapod.mgg import init_population
from mjx_hexapod.operators import canonical


def chromosome_from_features(features, key=None, config: Config = DEFAULT, noise: float = 0.0) -> tuple[Chromosome, jax.Array]:
    """One chromosome from one feature vector ``[F]``; returns ``(chromosome, reachable fraction)``."""
    g = config.mgg
    n, mean, c = feat.unpack(features)
    n = jnp.clip(n, g.min_postures, g.max_postures)
    k = jnp.arange(g.padded_postures)
    phase = jnp.exp(2j * jnp.pi * k / n)  # [P]
    feet = mean[None] + jnp.real(c[None] * phase[:, None, None])  # [P, 6, 3]
    if key is not None:
        feet = feet + noise * jax.random.normal(key, feet.shape)
    angles, ok = inverse_kinematics(feet, config)
    mask = k < n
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

    The random individuals are those of ``mgg.init_population(key)`` after
    the first ``n_transfer``, i.e. the scratch condition's population from
    the same key with its first ``n_transfer`` members replaced.
    """
    n_t = config.transfer.n_transfer
    random = init_population(key, config)
    if n_t == 0:
        return random
    k_t = jax.random.fold_in(key, 7)
    return concatenate([transfer(features, k_t, config), random[n_t:]])
