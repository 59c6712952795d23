"""Genetic operators on hand-built chromosomes, plus property-based checks."""

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
from hypothesis import given, settings, strategies as st

import mjx_hexapod as mh
from mjx_hexapod import kinematics, operators
from mjx_hexapod.genome import Chromosome

CFG = mh.DEFAULT
LO, HI = kinematics.joint_limits()


def labelled(n, base=0.0):
    """Posture k has every angle = base + 0.01 * (k + 1) (inside Table I)."""
    p = np.zeros((6, 18), np.float32)
    for k in range(n):
        p[k] = base + 0.01 * (k + 1)
    return Chromosome(jnp.asarray(p), jnp.asarray(n, jnp.int32))


def rows(c):
    n = int(c.length)
    return [round(float(c.postures[k, 0]), 4) for k in range(n)]


def valid(c):
    n = int(c.length)
    p = np.asarray(c.postures)
    return (CFG.mgg.min_postures <= n <= CFG.mgg.max_postures and np.all(p[:n] >= LO - 1e-6)
            and np.all(p[:n] <= HI + 1e-6) and np.all(p[n:] == 0))


def test_crossover_point_and_child_length():
    a, b = labelled(5, 0.0), labelled(3, 0.5)
    seen = set()
    for i in range(40):
        child = operators.crossover(jax.random.key(i), a, b)
        assert int(child.length) == 3  # the second parent's length
        r = rows(child)
        c = sum(1 for x in r if x < 0.5)
        assert 1 <= c <= 2  # cut inside the shorter parent, both parents contribute
        assert r == rows(a)[:c] + rows(b)[c:]
        seen.add(c)
    assert seen == {1, 2}


def test_insertion_blends_neighbours():
    cfg = CFG.replace(mgg=dataclasses.replace(CFG.mgg, insertion_sigma=0.0))
    c = labelled(4, 0.1)
    for i in range(20):
        out = operators.insertion(jax.random.key(i), c, cfg)
        assert int(out.length) == 5
        r = rows(out)
        new = [k for k, x in enumerate(r) if round(x, 4) not in [round(y, 4) for y in rows(c)]]
        assert len(new) == 1
        k = new[0]
        left, right = rows(c)[(k - 1) % 4], rows(c)[k % 4]
        assert abs(r[k] - 0.5 * (left + right)) < 1e-4  # w = 0.5 exactly when sigma = 0
        assert r[:k] + r[k + 1:] == rows(c)


def test_insertion_not_performed_at_max():
    c = labelled(6, 0.1)
    out = operators.insertion(jax.random.key(0), c)
    assert int(out.length) == 6 and rows(out) == rows(c)


def test_deletion_removes_one_and_respects_min():
    c = labelled(5, 0.1)
    out = operators.deletion(jax.random.key(1), c)
    assert int(out.length) == 4
    r = rows(out)
    assert all(x in rows(c) for x in r) and len(set(rows(c)) - set(r)) == 1
    small = labelled(3, 0.1)
    assert rows(operators.deletion(jax.random.key(2), small)) == rows(small)


def test_exchange_swaps_two_postures():
    c = labelled(5, 0.1)
    for i in range(10):
        r = rows(operators.replacement(jax.random.key(i), c))
        diff = [k for k in range(5) if r[k] != rows(c)[k]]
        assert len(diff) == 2 and sorted(r) == sorted(rows(c))


def test_resample_replaces_one_posture_in_range():
    cfg = CFG.replace(mgg=dataclasses.replace(CFG.mgg, replacement="resample"))
    c = labelled(4, 0.1)
    out = operators.replacement(jax.random.key(3), c, cfg)
    changed = [k for k in range(4) if not np.allclose(out.postures[k], c.postures[k])]
    assert len(changed) == 1 and valid(out)


def test_padding_is_ignored():
    c = labelled(4, 0.1)
    junk = Chromosome(c.postures.at[4:].set(9.0), c.length)
    for op in (operators.insertion, operators.deletion, operators.replacement):
        np.testing.assert_array_equal(op(jax.random.key(5), c).postures, op(jax.random.key(5), junk).postures)


chromosomes = st.builds(
    lambda seed, n: Chromosome(
        jnp.asarray(np.random.default_rng(seed).uniform(LO, HI, size=(6, 18)), jnp.float32), jnp.asarray(n, jnp.int32)),
    st.integers(0, 2**31 - 1), st.integers(3, 6))

_offspring = jax.jit(operators.make_offspring)


@settings(max_examples=60, deadline=None)
@given(a=chromosomes, b=chromosomes, seed=st.integers(0, 2**31 - 1))
def test_any_valid_parents_give_valid_children(a, b, seed):
    child = _offspring(jax.random.key(seed), a, b)
    assert valid(child)
    assert child.postures.shape == (6, 18) and child.length.dtype == jnp.int32


def test_angle_mutation_changes_one_posture_within_table_one():
    c = labelled(4, 0.3)
    out = operators.angle_mutation(jax.random.key(0), c, CFG, sigma=0.05)
    changed = [k for k in range(4) if not np.allclose(out.postures[k], c.postures[k])]
    assert len(changed) == 1 and valid(out) and int(out.length) == 4
    d = np.asarray(out.postures[changed[0]] - c.postures[changed[0]])
    assert 0.01 < np.std(d) < 0.1  # about sigma = 0.05 rad


def test_rates_are_traced_and_the_angle_mutation_switches_on():
    a, b = labelled(4, 0.1), labelled(5, 0.4)
    var = operators.HexapodVariation(CFG)
    p0 = var.default_params
    assert float(p0.angle_rate) == 0.0
    traces = []

    def child(params):
        traces.append(1)
        return var(jax.random.key(7), a, b, params)

    f = jax.jit(child)
    base = f(p0)
    on = f(dataclasses.replace(p0, angle_rate=jnp.float32(1.0), crossover_rate=jnp.float32(0.0),
                               insertion_rate=jnp.float32(0.0), deletion_rate=jnp.float32(0.0),
                               replacement_rate=jnp.float32(0.0)))
    assert len(traces) == 1  # a new rate is a new argument, not a new program
    # with every other operator off and the angle mutation on, the child is parent b with one posture moved
    diff = [k for k in range(5) if not np.allclose(on.postures[k], b.postures[k])]
    assert int(on.length) == 5 and len(diff) == 1
    assert not np.array_equal(base.postures, on.postures)
    # (that angle_rate = 0 leaves version 0.1's random stream untouched is checked end to end by
    # tests/test_experiment.py::test_legacy_smoke_run_is_bit_identical)
