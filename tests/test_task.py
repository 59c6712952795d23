"""HexapodTask: one object owns the model; jit with the model as an argument, vmap on native, vector adapter."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import mjx_hexapod as mh
from mjx_hexapod import genome
from mjx_hexapod.task import HexapodTask


@pytest.fixture(scope="module")
def native_flat(short_config):
    return HexapodTask("flat", 0, short_config, "native")


def test_evaluate_under_jit_and_vmap_on_native(native_flat, short_config):
    g = genome.stack([mh.tripod_gait(short_config), mh.tripod_gait(short_config, swing_deg=10.0)])
    plain = native_flat.evaluate(g)
    jitted = jax.jit(lambda t, c: t.evaluate(c))(native_flat, g)
    np.testing.assert_array_equal(np.asarray(plain.total), np.asarray(jitted.total))
    runs = jax.tree.map(lambda x: jnp.stack([x, x[::-1]]), g)  # [2 runs, 2 gaits]
    keys = jnp.stack([jax.random.key(0)] * 2)  # the key evaluate() uses by default
    per_run = jax.jit(jax.vmap(lambda c, k: native_flat.evaluate(c, k)))(runs, keys)
    assert per_run.total.shape == (2, 2)
    np.testing.assert_array_equal(np.asarray(per_run.total[0]), np.asarray(plain.total))
    # common random numbers: a gait's fitness does not depend on its place in the batch
    np.testing.assert_array_equal(np.asarray(per_run.total[1]), np.asarray(plain.total)[::-1])


def test_perturbed_samples_differ_and_zero_perturbation_is_the_keyframe(native_flat, short_config):
    g = genome.stack([mh.tripod_gait(short_config)])
    traj, per = native_flat.trajectories(g, jax.random.key(1), samples=4)
    assert traj.body_pos.shape[:2] == (1, 4)
    starts = np.asarray(traj.start_yaw[0])
    assert np.ptp(starts) > 0 and np.all(np.abs(starts) <= np.deg2rad(short_config.fitness.start_yaw_deg) + 1e-6)
    still, _ = native_flat.trajectories(g, jax.random.key(1), samples=4, perturb=0.0)
    assert np.all(np.asarray(still.start_yaw) == 0)
    one, _ = native_flat.trajectories(g, samples=1)
    np.testing.assert_array_equal(np.asarray(still.body_pos[0, 0]), np.asarray(one.body_pos[0, 0]))


def test_robust_fitness_is_the_mean_of_the_samples(native_flat, short_config):
    g = genome.stack([mh.tripod_gait(short_config)])
    _, per = native_flat.trajectories(g, jax.random.key(2), samples=3)
    agg = native_flat.evaluate(g, jax.random.key(2), samples=3)
    np.testing.assert_allclose(np.asarray(agg.total), np.asarray(per.total).mean(-1), rtol=1e-6)


def test_vector_adapter_round_trip(native_flat):
    x = native_flat.random(jax.random.key(0), 5)
    assert x.postures.shape == (5, 6, 18) and np.all((x.length >= 3) & (x.length <= 6))
    v = native_flat.to_vector(x, postures=3)
    assert v.shape == (5, 54) and float(v.min()) >= 0 and float(v.max()) <= 1
    back = native_flat.from_vector(v, postures=3)
    np.testing.assert_allclose(np.asarray(back.postures[:, :3]), np.asarray(x.postures[:, :3]), atol=1e-6)
    assert np.all(np.asarray(back.length) == 3) and np.all(np.asarray(back.postures[:, 3:]) == 0)
    clipped = native_flat.from_vector(jnp.full((54,), 2.0), postures=3)  # outside [0, 1] -> Table I upper bounds
    np.testing.assert_allclose(np.asarray(clipped.postures[0]), mh.kinematics.joint_limits()[1], atol=1e-6)
    with pytest.raises(mh.ConfigError, match="postures"):
        native_flat.from_vector(v, postures=2)


def test_bad_terrain_is_refused():
    with pytest.raises(mh.ConfigError, match="terrain"):
        HexapodTask("mars")
