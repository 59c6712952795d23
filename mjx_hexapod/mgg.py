"""Minimal Generation Gap (paper Algorithm 1, Fig. 6) as an evosax-style strategy.

The strategy knows nothing of robots: a genome is any pytree whose leaves
have a leading population axis, fitness is a plain array (maximised; a
caller gives failed evaluations a low value), and the variation operator is
a function ``variation(key, a, b, params) -> child`` of two parents.

One generation with ``K = num_families`` disjoint parent pairs (``K = 1`` is
the paper's algorithm exactly):

1. ``ask``: draw ``2K`` distinct individuals at random (without replacement)
   and pair them; each pair makes ``num_offspring`` children with
   ``variation``. ``x`` is the ``K * num_offspring`` children, family-major.
2. the caller evaluates ``x`` (parents are never re-evaluated: the paper);
3. ``tell``: each family is its children plus both parents; the family's
   best and one more member drawn by roulette from the rest replace the two
   parents in the population.

``reevaluate_parents=True`` (for noisy fitness) appends the ``2K`` parents to
``x`` (after the children, pair by pair), so they are evaluated again beside
their children, from the same random starts where the caller uses common
random numbers, and ``tell`` compares the family on those fresh values and
stores them: a survivor keeps no lucky draw from an earlier generation.
Each generation then costs ``K * (num_offspring + 2)`` evaluations.
``accumulate=True`` (with ``reevaluate_parents``) keeps instead the mean of
all of an individual's evaluations so far (``AccumulatedMGGState.counts``
says how many): the fresh value is added to the stored mean, so a long survivor's
fitness rests on many draws and no longer on the last one alone, at no cost
in evaluations. A child enters with its one evaluation.

Roulette (``roulette=``):

* ``"proportional"`` (the paper: "roulette-wheel selection with the weight
  of fitness"): weights ``max(f - floor, 0) + eps`` with a fixed
  ``params.roulette_floor`` below every valid fitness, so weights are
  proportional to fitness measured from that floor;
* ``"shifted"``: weights ``f - min(rest) + eps``: the weakest member of the
  rest gets almost nothing, which is more elitist than the paper.

Static sizes (population, offspring, families, roulette kind) go to the
constructor; everything a sweep may change (rates, floor, eps) lives in the
params pytree and is traced, so changing it does not recompile.

Usage::

    strategy = MGG(population_size=20, num_offspring=10, num_families=1, variation=variation)
    params = strategy.default_params
    state = strategy.init(key, population, fitness, params)
    x, state = strategy.ask(key, state, params)           # x: [K * C, ...] (+ 2K parents if re-evaluated)
    state, metrics = strategy.tell(key, x, fitness, state, params)
"""

from __future__ import annotations

import dataclasses
from typing import Any, Callable

import jax
import jax.numpy as jnp

Variation = Callable[[jax.Array, Any, Any, Any], Any]
ROULETTES = ("proportional", "shifted")


@jax.tree_util.register_dataclass
@dataclasses.dataclass(frozen=True)
class MGGParams:
    """Traced hyperparameters. ``variation`` holds the variation operator's own params."""

    roulette_floor: jax.Array
    roulette_eps: jax.Array
    variation: Any


@jax.tree_util.register_dataclass
@dataclasses.dataclass(frozen=True)
class MGGState:
    """One run's population ``[P, ...]`` and fitness ``[P]``; ``pairs [K, 2]`` from the last ask.

    ``evaluations`` counts evaluated individuals, the initial population's included.
    """

    population: Any
    fitness: jax.Array
    pairs: jax.Array
    generation: jax.Array
    evaluations: jax.Array


@jax.tree_util.register_dataclass
@dataclasses.dataclass(frozen=True)
class AccumulatedMGGState(MGGState):
    """The state of a strategy that accumulates (``accumulate=True``): ``counts [P]``, the evaluations averaged
    in each fitness. A separate class, so that the state (and the checkpoints) of a strategy without it keep
    their fields."""

    counts: jax.Array


@jax.tree_util.register_dataclass
@dataclasses.dataclass(frozen=True)
class MGGMetrics:
    """After a generation: the population's best and mean fitness, evaluations so far."""

    best_fitness: jax.Array
    mean_fitness: jax.Array
    generation: jax.Array
    evaluations: jax.Array


def _take(tree, idx):
    return jax.tree.map(lambda x: x[idx], tree)


class MGG:
    """Minimal Generation Gap over any pytree genome (see the module docstring)."""

    def __init__(self, population_size: int = 20, num_offspring: int = 10, num_families: int = 1,
                 variation: Variation | None = None, roulette: str = "proportional",
                 roulette_floor: float = 0.0, roulette_eps: float = 1e-3, reevaluate_parents: bool = False,
                 accumulate: bool = False):
        if population_size < 2:
            raise ValueError(f"population_size={population_size} is not allowed: >= 2")
        if num_offspring < 1:
            raise ValueError(f"num_offspring={num_offspring} is not allowed: >= 1")
        if not 1 <= num_families <= population_size // 2:
            raise ValueError(f"num_families={num_families} is not allowed: 1..population_size/2 = "
                             f"1..{population_size // 2}")
        if roulette not in ROULETTES:
            raise ValueError(f"roulette={roulette!r} is not allowed: one of {ROULETTES}")
        if variation is None:
            raise ValueError("variation is required: a function (key, a, b, params) -> child")
        if accumulate and not reevaluate_parents:
            raise ValueError("accumulate=True is not allowed without reevaluate_parents=True: only re-evaluated "
                             "parents have evaluations to add")
        self.population_size = population_size
        self.num_offspring = num_offspring
        self.num_families = num_families
        self.variation = variation
        self.roulette = roulette
        self._floor = roulette_floor
        self._eps = roulette_eps
        self.reevaluate_parents = bool(reevaluate_parents)
        self.accumulate = bool(accumulate)

    @property
    def num_kids(self) -> int:
        """Children per generation, ``K * num_offspring``."""
        return self.num_families * self.num_offspring

    @property
    def num_children(self) -> int:
        """Individuals in ``x`` (evaluations per generation): children, plus the parents if re-evaluated."""
        return self.num_families * (self.num_offspring + 2 * self.reevaluate_parents)

    @property
    def default_params(self) -> MGGParams:
        return MGGParams(roulette_floor=jnp.float32(self._floor), roulette_eps=jnp.float32(self._eps),
                         variation=getattr(self.variation, "default_params", None))

    # ------------------------------------------------------------------ API
    def init(self, key, population, fitness, params: MGGParams | None = None) -> MGGState:
        """State from an evaluated initial population (generation 0). ``key`` is unused (API symmetry)."""
        del key, params
        n = jax.tree.leaves(population)[0].shape[0]
        if n != self.population_size:
            raise ValueError(f"population has {n} individuals, the strategy was built for {self.population_size}")
        extra = {"counts": jnp.ones((n,), jnp.int32)} if self.accumulate else {}
        return (AccumulatedMGGState if self.accumulate else MGGState)(
            population=population, fitness=jnp.asarray(fitness, jnp.float32),
            pairs=jnp.zeros((self.num_families, 2), jnp.int32), generation=jnp.zeros((), jnp.int32),
            evaluations=jnp.asarray(n, jnp.int32), **extra)

    def ask(self, key, state: MGGState, params: MGGParams):
        """``x``: the children (``K * num_offspring``, family-major), then the ``2K`` parents pair by pair if
        ``reevaluate_parents``; and the state with the pairs."""
        k_perm, k_child = jax.random.split(key)
        perm = jax.random.permutation(k_perm, self.population_size)
        pairs = perm[: 2 * self.num_families].reshape(self.num_families, 2).astype(jnp.int32)
        keys = jax.random.split(k_child, self.num_kids).reshape(self.num_families, self.num_offspring)

        def family(pair, fkeys):
            first, second = _take(state.population, pair[0]), _take(state.population, pair[1])
            return jax.vmap(lambda k: self.variation(k, first, second, params.variation))(fkeys)

        kids = jax.vmap(family)(pairs, keys)  # leaves [K, C, ...]
        x = jax.tree.map(lambda a: a.reshape((self.num_kids,) + a.shape[2:]), kids)
        if self.reevaluate_parents:
            parents = _take(state.population, pairs.reshape(-1))
            x = jax.tree.map(lambda a, b: jnp.concatenate([a, b], 0), x, parents)
        return x, dataclasses.replace(state, pairs=pairs)

    def roulette_weights(self, fit, rest, params: MGGParams):
        """Unnormalised roulette weights over a family's members (``rest``: eligible members)."""
        if self.roulette == "shifted":
            low = jnp.min(jnp.where(rest, fit, jnp.inf))
            w = fit - low + params.roulette_eps
        else:
            w = jnp.maximum(fit - params.roulette_floor, 0.0) + params.roulette_eps
        return jnp.where(rest, w, 0.0)

    def tell(self, key, x, fitness, state: MGGState, params: MGGParams):
        """Survivor selection: each family's best plus one roulette draw from the rest replace its parents."""
        fam = self.num_families
        n_kids = self.num_kids
        fitness = jnp.asarray(fitness, jnp.float32)
        kids = jax.tree.map(lambda a: a[:n_kids].reshape((fam, self.num_offspring) + a.shape[1:]), x)
        kid_fit = fitness[:n_kids].reshape(fam, self.num_offspring)
        parent_fit = (fitness[n_kids:].reshape(fam, 2) if self.reevaluate_parents
                      else state.fitness[state.pairs])  # [K, 2]
        if self.accumulate:  # the fresh value joins the mean of the parent's earlier evaluations
            old_n = state.counts[state.pairs]
            parent_fit = (state.fitness[state.pairs] * old_n + parent_fit) / (old_n + 1)
        family_fit = jnp.concatenate([kid_fit, parent_fit], 1)  # [K, C + 2]: children, then both parents
        keys = jax.random.split(key, fam)

        def select(pair, members_kids, fit, k):
            parents = _take(state.population, pair)
            members = jax.tree.map(lambda a, b: jnp.concatenate([a, b], 0), members_kids, parents)
            best = jnp.argmax(fit)
            rest = jnp.arange(fit.shape[0]) != best
            w = self.roulette_weights(fit, rest, params)
            roulette = jax.random.categorical(k, jnp.where(rest, jnp.log(w), -jnp.inf))
            chosen = jnp.stack([best, roulette])
            return _take(members, chosen), chosen

        survivors, chosen = jax.vmap(select)(state.pairs, kids, family_fit, keys)  # chosen [K, 2]
        idx = state.pairs.reshape(-1)
        population = jax.tree.map(lambda p, s: p.at[idx].set(s.reshape((-1,) + s.shape[2:])),
                                  state.population, survivors)
        fit = state.fitness.at[idx].set(jnp.take_along_axis(family_fit, chosen, 1).reshape(-1))
        extra = {}
        if self.accumulate:  # a child enters with its one evaluation, a parent with one more than it had
            family_n = jnp.concatenate([jnp.ones_like(kid_fit, jnp.int32), old_n + 1], 1)
            extra["counts"] = state.counts.at[idx].set(jnp.take_along_axis(family_n, chosen, 1).reshape(-1))
        state = dataclasses.replace(state, population=population, fitness=fit, generation=state.generation + 1,
                                    evaluations=state.evaluations + self.num_children, **extra)
        return state, MGGMetrics(best_fitness=jnp.max(fit), mean_fitness=jnp.mean(fit),
                                 generation=state.generation, evaluations=state.evaluations)


def gaussian_variation(sigma: float = 0.1, crossover: bool = True) -> Variation:
    """A variation for real vectors: uniform crossover of the parents, then Gaussian noise.

    ``default_params`` holds ``sigma`` (traced). For toy problems and tests.
    """

    def variation(key, a, b, params):
        k_mask, k_noise = jax.random.split(key)
        leaves_a, tree = jax.tree.flatten(a)
        leaves_b = jax.tree.leaves(b)
        out = []
        for i, (la, lb) in enumerate(zip(leaves_a, leaves_b)):
            km, kn = jax.random.fold_in(k_mask, i), jax.random.fold_in(k_noise, i)
            child = jnp.where(jax.random.bernoulli(km, 0.5, la.shape), la, lb) if crossover else la
            out.append(child + params["sigma"] * jax.random.normal(kn, la.shape, la.dtype))
        return jax.tree.unflatten(tree, out)

    variation.default_params = {"sigma": jnp.float32(sigma)}
    return variation


__all__ = ["MGG", "MGGParams", "MGGState", "AccumulatedMGGState", "MGGMetrics", "ROULETTES", "gaussian_variation"]
