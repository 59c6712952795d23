"""Rollouts on both backends: the tripod walks, MJX agrees with native MuJoCo, batching is exact."""

import dataclasses

import jax
import numpy as np
import pytest

import mjx_hexapod as mh
from mjx_hexapod import mgg  # noqa: F401  (mh.mgg)
from mjx_hexapod import fitness, genome, rollout
from mjx_hexapod.config import override


def test_tripod_walks_forward_on_flat_ground():
    f = mh.evaluate(mh.tripod_gait(), "flat", 0, "native")
    assert not f.failed and f.distance / 2 > 0.4  # metres in the 4 s episode
    assert f.heading > 0.8 and f.posture > 0.9


def test_tripod_makes_progress_on_rough_ground():
    traj = rollout.rollout_native(genome.stack([mh.tripod_gait()]), "rough", 0)
    f = fitness.fitness(traj)
    forward = traj.body_pos[0, -1, 0] - traj.body_pos[0, 0, 0]
    assert not f.failed[0] and forward > 0.3


def test_targets_are_clipped_to_table_one(short_config):
    wild = mh.Chromosome(np.full((6, 18), 3.0, np.float32), np.asarray(3, np.int32))
    sched = np.asarray(genome.control_schedule(wild, short_config))
    lo, hi = mh.kinematics.joint_limits()
    assert np.all(sched >= lo - 1e-6) and np.all(sched <= hi + 1e-6)


def test_padding_never_reaches_the_controls(short_config):
    g = mh.tripod_gait(short_config)
    junk = mh.Chromosome(g.postures.at[4:].set(99.0), g.length)
    np.testing.assert_array_equal(np.asarray(genome.control_schedule(g, short_config)),
                                  np.asarray(genome.control_schedule(junk, short_config)))


@pytest.mark.parametrize("terrain", ["flat", "rough"])
def test_mjx_matches_native(terrain, parity_config):
    """Same model, same controls, converged solver: float32 MJX vs float64 native.

    After 0.7 s the torso agrees to 0.1 mm (benchmarks/parity.py measured 4.3e-7 m on flat ground).
    With the default 1-iteration solver both are unconverged in different
    ways and drift apart by up to 3.3 cm in 0.7 s, so the check uses 10 iterations.
    """
    batch = genome.stack([mh.tripod_gait(parity_config), mh.tripod_gait(parity_config, swing_deg=10.0)])
    ref = rollout.rollout(batch, terrain, 0, "native", parity_config)
    got = jax.tree.map(np.asarray, rollout.rollout(batch, terrain, 0, "mjx", parity_config))
    np.testing.assert_allclose(got.body_pos, ref.body_pos, atol=1e-4)
    np.testing.assert_allclose(got.feet, ref.feet, atol=5e-4)
    np.testing.assert_allclose(got.body_quat, ref.body_quat, atol=1e-3)


@pytest.mark.parametrize("backend", ["native", "mjx"])
def test_batch_of_one_equals_batch_of_eight(backend, short_config, parity_config):
    """Native: bit-identical. MJX: XLA vectorises a batch of 8 differently from a batch of 1,
    so float32 sums round differently; with a converged solver the torso stays within
    0.1 mm. (With the default 1-iteration solver the unconverged contact solve amplifies
    that rounding to up to 2.6 cm in 0.7 s, benchmarks/parity.py: why parity_config is used.)"""
    cfg = short_config if backend == "native" else parity_config
    short_config = cfg
    pop = genome.stack([mh.tripod_gait(short_config, swing_deg=s) for s in np.linspace(5, 40, 8)])
    eight = jax.tree.map(np.asarray, rollout.rollout(pop, "flat", 0, backend, short_config))
    tol = 0 if backend == "native" else 1e-4
    for i in (0, 5):
        one = jax.tree.map(np.asarray, rollout.rollout(pop[i:i + 1], "flat", 0, backend, short_config))
        np.testing.assert_allclose(one.body_pos, eight.body_pos[i:i + 1], atol=tol)
        np.testing.assert_allclose(one.feet, eight.feet[i:i + 1], atol=10 * tol)


def test_runs_axis(short_config):
    pop = mh.mgg.init_population(jax.random.key(4), short_config)[:6].reshape(2, 3)
    f = mh.evaluate(pop, "flat", 0, "native", short_config)
    assert f.total.shape == (2, 3) and f.diverged.shape == (2, 3)
    flat = mh.evaluate(pop.reshape(6), "flat", 0, "native", short_config)
    np.testing.assert_array_equal(f.total.reshape(6), flat.total)


def test_divergence_is_flagged_not_raised(short_config):
    absurd = override(short_config, {"robot.kp": 1e7, "robot.max_torque": 1e7, "robot.armature": 0.0,
                                     "robot.joint_damping": 0.0, "control.timestep": 0.02})
    pop = mh.mgg.init_population(jax.random.key(5), absurd)[:4]
    f = mh.evaluate(pop, "flat", 0, "native", absurd)
    assert np.all(f.failed)
    assert np.all(f.total == absurd.fitness.worst)
    assert np.all(np.isfinite(f.heading))
