"""MGG on the hexapod task: many independent runs advancing together, as pure functions over states.

This is where the optimiser (:mod:`mjx_hexapod.mgg`, which knows nothing of
robots) meets the task (:class:`mjx_hexapod.task.HexapodTask`, which owns
the simulator). One :class:`RunsState` holds ``R`` runs of one task; every
function here is pure and jittable, and :func:`run_block` advances all runs
by ``n`` generations inside one ``lax.scan``, evaluating every run's
children (times ``fitness.samples``) in one batched call per generation.

Keys: run ``r`` owns ``key[r]``; generation ``t`` draws its parents and
children from ``fold_in(key, t)``, its survivor roulette from
``fold_in(fold_in(key, t), 1)`` and its evaluation starts from
``fold_in(fold_in(key, t), 2)``. So a block under ``lax.scan``, the same
generations stepped one by one, a run resumed from a checkpoint, and a run
computed beside any number of other runs (or on another device) draw the
same numbers.
"""

from __future__ import annotations

import dataclasses
from typing import Callable

import jax
import jax.numpy as jnp

from mjx_hexapod.config import DEFAULT, Config
from mjx_hexapod.fitness import CAUSES, Fitness
from mjx_hexapod.genome import Chromosome
from mjx_hexapod.mgg import MGG, MGGParams, MGGState
from mjx_hexapod.operators import HexapodVariation, init_population

Evaluate = Callable[[Chromosome, jax.Array], Fitness]


@jax.tree_util.register_dataclass
@dataclasses.dataclass(frozen=True)
class RunsState:
    """``R`` runs of one task: the strategy states (leaves ``[R, ...]``), keys ``[R]`` as raw key data
    (``uint32[R, 2]``, so checkpoints hold plain arrays) and failed samples so far per cause ``[R, 4]``."""

    mgg: MGGState
    key: jax.Array
    failures: jax.Array

    @property
    def generation(self) -> jax.Array:
        return self.mgg.generation

    @property
    def population(self) -> Chromosome:
        return self.mgg.population

    @property
    def fitness(self) -> jax.Array:
        return self.mgg.fitness


@jax.tree_util.register_dataclass
@dataclasses.dataclass(frozen=True)
class GenerationStats:
    """Per-generation summary of every run, leaves ``[R, ...]`` (the paper's Fig. 10 and 11).

    best / mean: the population's best and mean fitness; posture_counts
    ``[R, max - min + 1]``; evaluations: chromosomes evaluated so far;
    failures ``[R, 4]``: this generation's failed samples by cause
    (``fitness.CAUSES``); samples: rollouts this generation.
    """

    best: jax.Array
    mean: jax.Array
    posture_counts: jax.Array
    evaluations: jax.Array
    failures: jax.Array
    samples: jax.Array


def make_strategy(config: Config = DEFAULT) -> MGG:
    """The paper's MGG (Table II sizes) with the hexapod's variable-length variation."""
    g = config.mgg
    return MGG(population_size=g.population, num_offspring=g.offspring, num_families=g.families,
               variation=HexapodVariation(config), roulette=g.roulette, roulette_floor=g.roulette_floor,
               roulette_eps=g.roulette_eps, reevaluate_parents=g.reevaluate, accumulate=g.accumulate)


def posture_counts(population: Chromosome, config: Config = DEFAULT) -> jax.Array:
    g = config.mgg
    sizes = jnp.arange(g.min_postures, g.max_postures + 1)
    return jnp.sum(population.length[..., None, :] == sizes[:, None], -1).astype(jnp.int32)


def _cause_counts(fit: Fitness) -> jax.Array:
    """``[..., 4]`` failed samples by cause, summed over the last axis of ``fit``."""
    return jnp.stack([jnp.sum(getattr(fit, c), -1) for c in CAUSES], -1).astype(jnp.int32)


def stats(state: RunsState, failures, samples: int, config: Config = DEFAULT) -> GenerationStats:
    """Summary of ``state``; ``failures [R, 4]`` and ``samples`` (rollouts per run) of the last evaluation."""
    n = state.mgg.fitness.shape[0]
    return GenerationStats(best=jnp.max(state.fitness, -1), mean=jnp.mean(state.fitness, -1),
                           posture_counts=posture_counts(state.population, config),
                           evaluations=state.mgg.evaluations, failures=failures,
                           samples=jnp.full((n,), samples, jnp.int32))


def run_keys(keys) -> jax.Array:
    """Raw key data ``uint32[R, 2]`` of typed keys ``[R]``."""
    return jax.random.key_data(keys)


def _typed(key_data) -> jax.Array:
    return jax.random.wrap_key_data(key_data)


def initial_keys(keys, config: Config = DEFAULT, population: Chromosome | None = None):
    """``(run keys [R], populations [R, P], evaluation keys [R])`` of ``R`` runs from typed keys ``[R]``.

    Populations are random (:func:`operators.init_population`) unless given.
    """
    k_pop, k_run = jax.vmap(lambda k: tuple(jax.random.split(k)))(keys)
    if population is None:
        population = jax.vmap(lambda k: init_population(k, config))(k_pop)
    k_eval = jax.vmap(lambda k: jax.random.fold_in(k, 2))(k_run)
    return k_run, population, k_eval


def init_from_fitness(k_run, population: Chromosome, fit: Fitness, config: Config = DEFAULT,
                      strategy: MGG | None = None) -> RunsState:
    """Runs from their evaluated initial populations (``fit`` leaves ``[R, P]``)."""
    strategy = make_strategy(config) if strategy is None else strategy
    states = jax.vmap(lambda p, f: strategy.init(None, p, f))(population, fit.total)
    return RunsState(mgg=states, key=run_keys(k_run), failures=_cause_counts(fit))


def init_runs(keys, evaluate: Evaluate, config: Config = DEFAULT, population: Chromosome | None = None,
              strategy: MGG | None = None) -> RunsState:
    """``R`` runs from typed keys ``[R]``: random populations (or ``population[R, P]``), evaluated.

    ``evaluate(chromosomes[N], key) -> Fitness[N]`` evaluates one run's
    individuals (vmapped over runs here), e.g. ``task.evaluate``.
    """
    k_run, population, k_eval = initial_keys(keys, config, population)
    fit = jax.vmap(evaluate)(population, k_eval)
    return init_from_fitness(k_run, population, fit, config, strategy)


def generation(state: RunsState, evaluate: Evaluate, params: MGGParams, config: Config = DEFAULT,
               strategy: MGG | None = None) -> tuple[RunsState, GenerationStats]:
    """Advance every run by one generation; all runs' children are evaluated in one batched call."""
    strategy = make_strategy(config) if strategy is None else strategy
    keys = _typed(state.key)
    k_gen = jax.vmap(jax.random.fold_in)(keys, state.mgg.generation)
    k_tell = jax.vmap(lambda k: jax.random.fold_in(k, 1))(k_gen)
    k_eval = jax.vmap(lambda k: jax.random.fold_in(k, 2))(k_gen)
    x, mstate = jax.vmap(lambda k, s: strategy.ask(k, s, params))(k_gen, state.mgg)
    fit = jax.vmap(evaluate)(x, k_eval)  # [R, K*C]
    mstate, _ = jax.vmap(lambda k, xx, f, s: strategy.tell(k, xx, f, s, params))(k_tell, x, fit.total, mstate)
    failures = _cause_counts(fit)
    new = RunsState(mgg=mstate, key=state.key, failures=state.failures + failures)
    return new, stats(new, failures, strategy.num_children * config.fitness.samples, config)


def run_block(state: RunsState, evaluate: Evaluate, params: MGGParams, n_generations: int,
              config: Config = DEFAULT):
    """``n_generations`` generations of every run as one ``lax.scan``.

    Returns ``(state, GenerationStats)`` with leaves ``[n_generations, R, ...]``.
    """
    strategy = make_strategy(config)

    def body(s, _):
        return generation(s, evaluate, params, config, strategy)

    return jax.lax.scan(body, state, None, length=n_generations)


def best_individuals(state: RunsState) -> Chromosome:
    """Best individual of every run, ``Chromosome[R]``."""
    i = jnp.argmax(state.fitness, -1)
    return jax.tree.map(lambda x: x[jnp.arange(x.shape[0]), i], state.population)


__all__ = ["RunsState", "GenerationStats", "make_strategy", "init_runs", "initial_keys", "init_from_fitness",
           "generation", "run_block", "best_individuals", "posture_counts", "stats"]
