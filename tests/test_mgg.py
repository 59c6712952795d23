"""MGG as a generic strategy: a toy problem, hand-built survivor selection, invariants, no recompilation."""

import collections
import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from mjx_hexapod.mgg import MGG, MGGState, gaussian_variation

DIM = 8


def sphere(x):
    """The toy problem: maximise -sum(x^2) over 8-dimensional vectors."""
    return -jnp.sum(x**2, -1)


def toy(num_families=1, roulette="proportional", sigma=0.3, floor=-1e3):
    return MGG(population_size=20, num_offspring=10, num_families=num_families,
               variation=gaussian_variation(sigma), roulette=roulette, roulette_floor=floor)


def optimise(strategy, params, generations, seed=0):
    """The README example: init / ask / tell under one lax.scan."""
    key = jax.random.key(seed)
    pop = jax.random.uniform(key, (20, DIM), minval=-3, maxval=3)
    state = strategy.init(key, pop, sphere(pop), params)

    def step(state, k):
        k_ask, k_tell = jax.random.split(k)
        x, state = strategy.ask(k_ask, state, params)
        state, metrics = strategy.tell(k_tell, x, sphere(x), state, params)
        return state, metrics.best_fitness

    return jax.lax.scan(step, state, jax.random.split(jax.random.fold_in(key, 1), generations))


run = jax.jit(optimise, static_argnums=(0, 2, 3))


@pytest.mark.parametrize("roulette", ["proportional", "shifted"])
def test_toy_problem_is_solved_and_best_never_decreases(roulette):
    strategy = toy(roulette=roulette)
    state, best = run(strategy, strategy.default_params, 400)
    best = np.asarray(best)
    assert np.all(np.diff(best) >= 0)
    assert best[0] < -5.0 and best[-1] > -0.5  # from a random start near -24 to close to the optimum 0
    assert int(state.evaluations) == 20 + 400 * 10


def test_changing_a_rate_does_not_recompile():
    strategy = toy()
    traces = collections.Counter()

    def counted(params):
        traces["n"] += 1
        return optimise(strategy, params, 5)

    f = jax.jit(counted)
    p = strategy.default_params
    a, _ = f(p)
    b, _ = f(dataclasses.replace(p, variation={"sigma": jnp.float32(0.01)}, roulette_eps=jnp.float32(0.5)))
    assert traces["n"] == 1
    assert not np.allclose(a.population, b.population)  # the new rate took effect


def test_survivors_are_the_family_best_and_one_other_member():
    strategy = MGG(population_size=6, num_offspring=3, num_families=1, variation=gaussian_variation(0.0),
                   roulette="shifted")
    params = strategy.default_params
    pop = jnp.arange(6.0)[:, None] * jnp.ones((1, 2))
    fit = jnp.arange(6.0)
    state = strategy.init(None, pop, fit, params)
    x, state = strategy.ask(jax.random.key(0), state, params)
    pair = np.asarray(state.pairs[0])
    kid_fit = jnp.array([10.0, -5.0, 3.5])
    new, _ = strategy.tell(jax.random.key(1), x, kid_fit, state, params)
    others = np.setdiff1d(np.arange(6), pair)
    np.testing.assert_array_equal(new.fitness[others], fit[others])  # nobody else changes
    got = sorted(np.asarray(new.fitness[pair]).tolist())
    assert got[1] == 10.0  # the family's best survives
    family = [10.0, -5.0, 3.5] + np.asarray(fit[pair]).tolist()
    assert got[0] in family and got[0] != 10.0


def test_roulette_draws_in_proportion_and_never_the_best():
    """The proportional roulette picks member i with probability (f_i - floor + eps) / sum, the best never."""
    strategy = MGG(population_size=2, num_offspring=3, num_families=1, variation=gaussian_variation(0.0),
                   roulette="proportional", roulette_floor=0.0, roulette_eps=1e-3)
    params = strategy.default_params
    fit = jnp.array([1.0, 2.0, 3.0, 6.0, 4.0])  # kids 1, 2, 3; parents 6 (best), 4
    rest = jnp.arange(5) != 3
    w = np.asarray(strategy.roulette_weights(fit, rest, params))
    np.testing.assert_allclose(w, [1.001, 2.001, 3.001, 0.0, 4.001], rtol=1e-6)
    keys = jax.random.split(jax.random.key(0), 20000)
    draws = np.asarray(jax.vmap(lambda k: jax.random.categorical(k, jnp.where(rest, jnp.log(w), -jnp.inf)))(keys))
    freq = np.bincount(draws, minlength=5) / len(draws)
    assert freq[3] == 0.0
    np.testing.assert_allclose(freq, w / w.sum(), atol=0.015)
    shifted = MGG(population_size=2, num_offspring=3, variation=gaussian_variation(0.0), roulette="shifted")
    ws = np.asarray(shifted.roulette_weights(fit, rest, shifted.default_params))
    np.testing.assert_allclose(ws, [1e-3, 1.001, 2.001, 0.0, 3.001], rtol=1e-5)  # the weakest gets ~nothing


def test_parents_are_distinct_and_families_disjoint():
    strategy = toy(num_families=10)
    params = strategy.default_params
    pop = jnp.zeros((20, DIM))
    state = strategy.init(None, pop, sphere(pop), params)
    x, state = strategy.ask(jax.random.key(3), state, params)
    assert x.shape == (100, DIM)
    assert len(set(np.asarray(state.pairs).ravel())) == 20


def test_any_pytree_genome():
    strategy = MGG(population_size=4, num_offspring=2, variation=gaussian_variation(0.1))
    pop = {"a": jnp.zeros((4, 3)), "b": jnp.ones((4, 2, 2))}
    fit = jnp.zeros(4)
    params = strategy.default_params
    state = strategy.init(None, pop, fit, params)
    x, state = strategy.ask(jax.random.key(0), state, params)
    assert x["a"].shape == (2, 3) and x["b"].shape == (2, 2, 2)
    state, m = strategy.tell(jax.random.key(1), x, jnp.array([1.0, 2.0]), state, params)
    assert float(m.best_fitness) == 2.0


def test_scan_equals_steps_one_by_one():
    strategy = toy()
    params = strategy.default_params
    scanned, _ = run(strategy, params, 6)
    key = jax.random.key(0)
    pop = jax.random.uniform(key, (20, DIM), minval=-3, maxval=3)
    state = strategy.init(key, pop, sphere(pop), params)
    ask, tell = jax.jit(strategy.ask), jax.jit(strategy.tell)
    for k in jax.random.split(jax.random.fold_in(key, 1), 6):
        k_ask, k_tell = jax.random.split(k)
        x, state = ask(k_ask, state, params)
        state, _ = tell(k_tell, x, sphere(x), state, params)
    np.testing.assert_array_equal(scanned.population, state.population)
    # the same genomes; their -sum(x^2) is fused differently inside and outside the scan (float32 ulps)
    np.testing.assert_allclose(scanned.fitness, state.fitness, rtol=1e-6)


def test_bad_sizes_are_refused():
    with pytest.raises(ValueError, match="num_families"):
        MGG(population_size=20, num_families=11, variation=gaussian_variation())
    with pytest.raises(ValueError, match="roulette"):
        MGG(variation=gaussian_variation(), roulette="rank")


def test_readme_example_runs_and_solves_the_toy_problem():
    """The README's MGG example, executed as written."""
    import pathlib
    import re
    readme = (pathlib.Path(__file__).resolve().parents[1] / "README.md").read_text()
    block = next(b for b in re.findall(r"```python\n(.*?)```", readme, re.S) if "MGG(" in b)
    scope: dict = {}
    exec(compile(block.replace("print(", "_ = ("), "README.md", "exec"), scope)
    assert float(scope["metrics"].best_fitness) > -0.2  # from about -8 at the start (8 N(0,1) numbers)
    assert int(scope["state"].generation) == 300


def test_reevaluated_parents_are_scored_on_the_fresh_values():
    """reevaluate_parents: x ends with the 2K parents, and tell compares the family on their new fitness."""
    strategy = MGG(population_size=6, num_offspring=2, num_families=2, variation=gaussian_variation(0.0),
                   reevaluate_parents=True)
    assert strategy.num_children == 2 * (2 + 2)
    pop = jnp.arange(6, dtype=jnp.float32)[:, None] * jnp.ones((6, 3))
    state = strategy.init(None, pop, jnp.full(6, 100.0), strategy.default_params)  # stale, lucky fitness
    x, state = strategy.ask(jax.random.key(0), state, strategy.default_params)
    assert x.shape == (8, 3)
    np.testing.assert_array_equal(np.asarray(x[4:, 0]), np.asarray(state.pairs.reshape(-1), np.float32))
    fresh = jnp.concatenate([jnp.full(4, 1.0), jnp.asarray([5.0, 0.5, 0.5, 6.0])])  # parents re-scored
    new, metrics = strategy.tell(jax.random.key(1), x, fresh, state, strategy.default_params)
    fit = np.asarray(new.fitness)
    assert np.all(fit[np.asarray(state.pairs).reshape(-1)] < 100.0)  # no stale value survives in a family
    for k, best in ((0, 5.0), (1, 6.0)):  # each family's best is the parent whose fresh value is highest
        assert best in fit[np.asarray(state.pairs[k])]
    assert int(new.evaluations) == 6 + 8 and float(metrics.best_fitness) == 100.0  # untouched members keep theirs


def test_accumulated_fitness_is_the_mean_of_every_evaluation_an_individual_had():
    """accumulate: against a reference that keeps every evaluation of every individual by identity (a genome
    is a unique number; children are fresh random numbers), over 30 generations with noisy fitness and
    K < P / 2 (some individuals wait a generation): each stored fitness is the mean of its individual's
    evaluations and ``counts`` their number; the evaluations counted are those without accumulation."""
    def fresh_id(key, a, b, params):
        return jax.random.uniform(key, minval=1.0, maxval=2.0)  # never an initial id (0..P-1)

    p, c, k = 8, 3, 3
    strategy = MGG(population_size=p, num_offspring=c, num_families=k, variation=fresh_id,
                   reevaluate_parents=True, accumulate=True, roulette_floor=-10.0)
    params = strategy.default_params
    ids = jnp.arange(p, dtype=jnp.float32)
    rng = np.random.default_rng(0)
    fit0 = rng.normal(size=p).astype(np.float32)
    state = strategy.init(None, ids, jnp.asarray(fit0), params)
    seen = {float(i): [float(f)] for i, f in zip(np.asarray(ids), fit0)}
    ask, tell = jax.jit(strategy.ask), jax.jit(strategy.tell)
    for g in range(30):
        x, state = ask(jax.random.key(2 * g), state, params)
        f = (np.asarray(x) + rng.normal(size=x.shape[0])).astype(np.float32)  # true value = id, plus noise
        for i, v in zip(np.asarray(x), f):
            seen.setdefault(float(i), []).append(float(v))
        state, _ = tell(jax.random.key(2 * g + 1), x, jnp.asarray(f), state, params)
        for i, fit, n in zip(np.asarray(state.population), np.asarray(state.fitness), np.asarray(state.counts)):
            assert n == len(seen[float(i)]), (g, i)
            np.testing.assert_allclose(fit, np.mean(seen[float(i)], dtype=np.float64), rtol=1e-5, atol=1e-5)
    assert np.asarray(state.counts).max() > 5  # long survivors were averaged over many draws
    assert int(state.evaluations) == p + 30 * k * (c + 2)


def test_without_accumulation_the_state_has_no_counts_field():
    """Only an accumulating strategy's state has ``counts``: the state's fields (so its checkpoints, whose
    tree orbax checks field by field) are those of MGG before the option; and accumulation without
    re-evaluated parents is refused."""
    plain = MGG(population_size=4, num_offspring=2, variation=gaussian_variation(), reevaluate_parents=True)
    s = plain.init(None, jnp.zeros((4, 2)), jnp.zeros(4))
    assert type(s) is MGGState and [f.name for f in dataclasses.fields(s)] == [
        "population", "fitness", "pairs", "generation", "evaluations"]
    x, s = plain.ask(jax.random.key(0), s, plain.default_params)
    assert type(plain.tell(jax.random.key(1), x, jnp.zeros(x.shape[0]), s, plain.default_params)[0]) is MGGState
    acc = MGG(population_size=4, num_offspring=2, variation=gaussian_variation(), reevaluate_parents=True,
              accumulate=True)
    assert np.asarray(acc.init(None, jnp.zeros((4, 2)), jnp.zeros(4)).counts).tolist() == [1, 1, 1, 1]
    with pytest.raises(ValueError, match="accumulate=True is not allowed without reevaluate_parents"):
        MGG(population_size=4, variation=gaussian_variation(), accumulate=True)


def test_accumulate_needs_reevaluated_parents_in_the_config():
    from mjx_hexapod.config import DEFAULT, ConfigError, override
    from mjx_hexapod.evolution import make_strategy

    assert make_strategy(override(DEFAULT, {"mgg.accumulate": True})).accumulate
    with pytest.raises(ConfigError, match="mgg.accumulate.*unless mgg.reevaluate is true"):
        override(DEFAULT, {"mgg.accumulate": True, "mgg.reevaluate": False})
