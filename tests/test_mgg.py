"""MGG invariants with a fitness that is a known function of the genes (no simulator)."""

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import mjx_hexapod as mh
from mjx_hexapod import mgg
from mjx_hexapod.fitness import Fitness

CFG = mh.DEFAULT


def target_fitness(c):
    """Higher when the cycle's angles are near 0.3 rad (padding excluded)."""
    m = c.mask[..., None]
    err = jnp.sum(jnp.where(m, (c.postures - 0.3) ** 2, 0.0), (-1, -2)) / jnp.sum(m, (-1, -2))
    z = jnp.zeros_like(err, dtype=bool)
    return Fitness(-err, -err, -err, -err, z, z, z)


def start(n_runs=3, config=CFG, seed=0):
    return mgg.init_runs(jax.random.split(jax.random.key(seed), n_runs), target_fitness, config)


block = jax.jit(lambda s, n: mgg.run_block(s, target_fitness, n, CFG), static_argnums=1)


def test_population_and_best_never_decrease():
    s = start()
    s2, st = block(s, 60)
    assert s2.population.length.shape == (3, 20) and s2.fitness.shape == (3, 20)
    best = np.concatenate([np.asarray(s.fitness).max(-1)[None], np.asarray(st.best)])
    assert np.all(np.diff(best, axis=0) >= 0)
    assert np.all(best[-1] > best[0])  # the GA improves a known function
    np.testing.assert_array_equal(np.asarray(s2.evaluations), 20 + 60 * 10)
    np.testing.assert_array_equal(np.asarray(st.posture_counts).sum(-1), 20)


def test_survivors_come_from_the_family():
    s = jax.tree.map(lambda x: x[0], start(1))
    pairs, kids = mgg.ask(s, CFG)
    fit = target_fitness(kids)
    s2 = mgg.tell(s, pairs, kids, fit, CFG)
    pool = np.concatenate([np.asarray(kids.postures[0]), np.asarray(s.population.postures[pairs[0]])])
    for idx in np.asarray(pairs[0]):
        p = np.asarray(s2.population.postures[idx])
        assert any(np.array_equal(p, q) for q in pool)
    others = np.setdiff1d(np.arange(20), np.asarray(pairs[0]))
    np.testing.assert_array_equal(s2.population.postures[others], s.population.postures[others])
    # the family's best survives
    fam = np.concatenate([np.asarray(fit.total[0]), np.asarray(s.fitness[pairs[0]])])
    assert np.isclose(np.asarray(s2.fitness[pairs[0]]).max(), fam.max())


def test_parents_are_distinct_and_families_disjoint():
    cfg = CFG.replace(mgg=dataclasses.replace(CFG.mgg, families=10))
    s = jax.tree.map(lambda x: x[0], start(1, cfg))
    pairs, kids = mgg.ask(s, cfg)
    assert pairs.shape == (10, 2) and len(set(np.asarray(pairs).ravel())) == 20
    assert kids.length.shape == (10, 10)


def test_same_key_same_run_and_different_key_differs():
    a, _ = block(start(seed=1), 10)
    b, _ = block(start(seed=1), 10)
    c, _ = block(start(seed=2), 10)
    np.testing.assert_array_equal(a.population.postures, b.population.postures)
    assert not np.array_equal(a.population.postures, c.population.postures)


def test_scan_equals_steps_one_by_one():
    s = start()
    scanned, _ = block(s, 5)
    step = jax.jit(lambda x: mgg.generation(x, target_fitness, CFG))
    for _ in range(5):
        s = step(s)
    np.testing.assert_array_equal(scanned.population.postures, s.population.postures)
    np.testing.assert_array_equal(scanned.fitness, s.fitness)


def test_nothing_retraces_after_the_first_block():
    traces = []

    def counting(c):
        traces.append(1)
        return target_fitness(c)

    f = jax.jit(lambda s: mgg.run_block(s, counting, 4, CFG))
    s = start()
    for _ in range(3):
        s, _ = f(s)
    assert len(traces) == 1


@pytest.mark.parametrize("families", [1, 5])
def test_negative_fitness_roulette_is_defined(families):
    cfg = CFG.replace(mgg=dataclasses.replace(CFG.mgg, families=families))
    s = start(2, cfg)
    s2, st = jax.jit(lambda x: mgg.run_block(x, target_fitness, 3, cfg))(s)
    assert np.all(np.isfinite(np.asarray(s2.fitness)))
    assert np.all(np.asarray(s2.fitness) < 0)  # the fitness used here is negative everywhere
