"""Minimal Generation Gap (paper Algorithm 1, Fig. 6) as pure JAX functions.

One generation of one run, with ``K = mgg.families`` disjoint parent pairs
(``K = 1`` is the paper's algorithm exactly):

1. ``ask``: draw ``2K`` distinct individuals at random (without replacement)
   and pair them; each pair makes ``mgg.offspring`` children by crossover and
   mutation (:mod:`mjx_hexapod.operators`).
2. the caller evaluates the children (parents are never re-evaluated);
3. ``tell``: each family is its children plus both parents; the best of the
   family and one more drawn by fitness-weighted roulette from the rest
   replace the two parents.

Roulette weights are ``f - min(f_rest) + roulette_eps`` over the rest of the
family, so negative fitness (and the worst value of failed rollouts) works.

Every run carries its own key; generation ``t`` uses
``fold_in(key, t)``, so a block under ``lax.scan``, the same generations
stepped one by one, and a run resumed from a checkpoint draw the same numbers.
Many independent runs advance together: every function here is for one run
and :func:`run_block` ``vmap``s it over a leading runs axis, evaluating all
runs' children in one batched call.
"""

from __future__ import annotations

import dataclasses
from typing import Callable

import jax
import jax.numpy as jnp

from mjx_hexapod.config import DEFAULT, Config
from mjx_hexapod.fitness import Fitness
from mjx_hexapod.genome import Chromosome, random_population
from mjx_hexapod.operators import canonical, make_offspring

Evaluator = Callable[[Chromosome], Fitness]


@jax.tree_util.register_dataclass
@dataclasses.dataclass(frozen=True)
class MGGState:
    """One run's population. ``population[P]``, ``fitness[P]``; scalars otherwise.

    ``evaluations`` counts rollouts, the initial population's included.
    ``failed`` counts offspring whose rollout diverged or fell.
    """

    population: Chromosome
    fitness: jax.Array
    key: jax.Array
    generation: jax.Array
    evaluations: jax.Array
    failed: jax.Array


@jax.tree_util.register_dataclass
@dataclasses.dataclass(frozen=True)
class GenerationStats:
    """Per-generation summary of one run (the paper's Fig. 10 and 11)."""

    best: jax.Array
    mean: jax.Array
    posture_counts: jax.Array  # [max_postures - min_postures + 1]
    evaluations: jax.Array
    failed: jax.Array


def posture_counts(population: Chromosome, config: Config = DEFAULT) -> jax.Array:
    g = config.mgg
    sizes = jnp.arange(g.min_postures, g.max_postures + 1)
    return jnp.sum(population.length[..., None, :] == sizes[:, None], -1).astype(jnp.int32)


def stats(state: MGGState, config: Config = DEFAULT) -> GenerationStats:
    return GenerationStats(
        best=jnp.max(state.fitness, -1),
        mean=jnp.mean(state.fitness, -1),
        posture_counts=posture_counts(state.population, config),
        evaluations=state.evaluations,
        failed=state.failed,
    )


def init_population(key, config: Config = DEFAULT) -> Chromosome:
    """Random initial population (n uniform in 3..6, angles uniform in Table I), canonical form."""
    pop = random_population(key, config.mgg.population, config)
    return jax.vmap(lambda c: canonical(c, config))(pop)


def init(key, population: Chromosome, fitness: jax.Array) -> MGGState:
    """A run's state from an evaluated initial population (generation 0)."""
    n = population.length.shape[-1]
    return MGGState(
        population=population,
        fitness=jnp.asarray(fitness, jnp.float32),
        key=key,
        generation=jnp.zeros((), jnp.int32),
        evaluations=jnp.asarray(n, jnp.int32),
        failed=jnp.zeros((), jnp.int32),
    )


def ask(state: MGGState, config: Config = DEFAULT) -> tuple[jax.Array, Chromosome]:
    """Parents ``[K, 2]`` (indices) and their offspring ``Chromosome[K, C]`` for this generation."""
    g = config.mgg
    key = jax.random.fold_in(state.key, state.generation)
    k_perm, k_child = jax.random.split(key)
    perm = jax.random.permutation(k_perm, g.population)
    pairs = perm[: 2 * g.families].reshape(g.families, 2)
    keys = jax.random.split(k_child, g.families * g.offspring).reshape(g.families, g.offspring)

    def family(pair, fkeys):
        first, second = state.population[pair[0]], state.population[pair[1]]
        return jax.vmap(lambda k: make_offspring(k, first, second, config))(fkeys)

    return pairs, jax.vmap(family)(pairs, keys)


def tell(state: MGGState, pairs: jax.Array, offspring: Chromosome, fitness: Fitness, config: Config = DEFAULT) -> MGGState:
    """Survivor selection: family best + roulette from the rest replace the parents."""
    g = config.mgg
    key = jax.random.fold_in(jax.random.fold_in(state.key, state.generation), 1)
    keys = jax.random.split(key, g.families)
    child_fit = jnp.asarray(fitness.total, jnp.float32)  # [K, C]

    def select(pair, kids: Chromosome, kid_fit, k):
        parents = state.population[pair]  # Chromosome[2]
        members = jax.tree.map(lambda a, b: jnp.concatenate([a, b], 0), kids, parents)
        fit = jnp.concatenate([kid_fit, state.fitness[pair]], 0)  # [C + 2]
        best = jnp.argmax(fit)
        rest = jnp.arange(fit.shape[0]) != best
        low = jnp.min(jnp.where(rest, fit, jnp.inf))
        weights = jnp.where(rest, fit - low + g.roulette_eps, 0.0)
        roulette = jax.random.categorical(k, jnp.where(rest, jnp.log(weights), -jnp.inf))
        chosen = jnp.stack([best, roulette])
        return members[chosen], fit[chosen]

    survivors, surv_fit = jax.vmap(select)(pairs, offspring, child_fit, keys)
    idx = pairs.reshape(-1)
    population = jax.tree.map(lambda p, s: p.at[idx].set(s.reshape((-1,) + s.shape[2:])), state.population, survivors)
    n_failed = jnp.sum(fitness.failed).astype(jnp.int32)
    return dataclasses.replace(
        state,
        population=population,
        fitness=state.fitness.at[idx].set(surv_fit.reshape(-1)),
        generation=state.generation + 1,
        evaluations=state.evaluations + g.families * g.offspring,
        failed=state.failed + n_failed,
    )


def generation(states: MGGState, evaluator: Evaluator, config: Config = DEFAULT) -> MGGState:
    """Advance a batch of runs (leading axis R) by one generation; children evaluated in one call."""
    pairs, offspring = jax.vmap(lambda s: ask(s, config))(states)
    shape = offspring.batch_shape  # [R, K, C]
    fit = evaluator(offspring.reshape(-1))
    fit = jax.tree.map(lambda x: x.reshape(shape), fit)
    return jax.vmap(lambda s, p, o, f: tell(s, p, o, f, config))(states, pairs, offspring, fit)


def run_block(states: MGGState, evaluator: Evaluator, n_generations: int, config: Config = DEFAULT):
    """``n_generations`` generations of every run as one ``lax.scan``.

    Returns ``(states, GenerationStats[n_generations, R])``: the stats after
    each generation.
    """

    def body(s, _):
        s = generation(s, evaluator, config)
        return s, jax.vmap(lambda x: stats(x, config))(s)

    return jax.lax.scan(body, states, None, length=n_generations)


def init_runs(keys, evaluator: Evaluator, config: Config = DEFAULT, population: Chromosome | None = None) -> MGGState:
    """Initial states of R runs from keys ``[R]``: random populations (or ``population[R, P]``), evaluated."""
    r = keys.shape[0]
    k_pop, k_run = jax.vmap(lambda k: tuple(jax.random.split(k)))(keys)
    if population is None:
        population = jax.vmap(lambda k: init_population(k, config))(k_pop)
    fit = evaluator(population.reshape(-1))
    total = fit.total.reshape(r, -1)
    states = jax.vmap(init)(k_run, population, total)
    return dataclasses.replace(states, failed=jnp.sum(fit.failed.reshape(r, -1), -1).astype(jnp.int32))
