"""Features of the reference tripod gait, the transfer function, and the transfer metrics."""

import jax
import jax.numpy as jnp
import numpy as np

import mjx_hexapod as mh
from mjx_hexapod import features as feat
from mjx_hexapod import metrics, mgg, transfer

CFG = mh.DEFAULT


def test_tripod_phases_and_groups():
    f = feat.gait_features(mh.tripod_gait())
    assert f.shape == (feat.N_FEATURES,)
    n, mean, c = feat.unpack(f)
    assert int(n) == 4
    ph = np.asarray(feat.leg_phases(c))
    groups = feat.phase_groups(ph)
    np.testing.assert_array_equal(groups, [1, 2, 2, 1, 1, 2])  # legs 1-4-5 against 2-3-6 (Table III)
    a, b = ph[[0, 3, 4]], ph[[1, 2, 5]]
    assert np.ptp(a) < 1e-4 and np.ptp(b) < 1e-4
    assert abs(((a[0] - b[0]) % 1.0) - 0.5) < 1e-4  # half a cycle apart


def test_tripod_motion_vectors_point_back_and_are_equal():
    _, c = feat.harmonics(feat.foot_paths(mh.tripod_gait()))
    v = np.asarray(feat.motion_vectors(c))
    assert np.all(v[:, 0] < 0)  # stance stroke pushes backwards
    np.testing.assert_allclose(np.linalg.norm(v, axis=1), np.linalg.norm(v[0]), rtol=1e-4)


def test_foot_paths_hit_the_postures():
    g = mh.tripod_gait()
    paths = np.asarray(feat.foot_paths(g, samples=8))  # 8 samples, 4 postures: every other sample
    for k in range(4):
        np.testing.assert_allclose(paths[2 * k], np.asarray(mh.forward_kinematics(g.postures[k])), atol=1e-6)


def test_transfer_reproduces_the_first_harmonic():
    f = feat.gait_features(mh.tripod_gait())
    chrom, reach = transfer.chromosome_from_features(f, None, CFG)
    assert int(chrom.length) == 4 and float(reach) == 1.0
    n, mean, c = feat.unpack(f)
    for k in range(4):
        want = np.asarray(mean + jnp.real(c * np.exp(2j * np.pi * k / 4)))
        np.testing.assert_allclose(np.asarray(mh.forward_kinematics(chrom.postures[k])), want, atol=1e-5)
    # and the transferred gait has the source's phases
    _, c2 = feat.harmonics(feat.foot_paths(chrom))
    np.testing.assert_array_equal(feat.phase_groups(feat.leg_phases(c2)), [1, 2, 2, 1, 1, 2])


def test_transfer_population_is_pure_jittable_and_vmappable():
    src = jnp.stack([feat.gait_features(mh.tripod_gait(swing_deg=s)) for s in (15.0, 20.0, 25.0)])
    fn = jax.jit(lambda f, k: transfer.initial_population(f, k, CFG))
    p1 = fn(src, jax.random.key(0))
    p2 = fn(src, jax.random.key(0))
    np.testing.assert_array_equal(p1.postures, p2.postures)
    assert p1.length.shape == (20,)
    np.testing.assert_array_equal(p1.length[:10], 4)
    # the random part equals the scratch population from the same key
    scratch = jax.jit(lambda k: mgg.init_population(k, CFG))(jax.random.key(0))
    np.testing.assert_array_equal(p1.postures[10:], scratch.postures[10:])
    # repeats of a source are jittered, the first copies are not
    np.testing.assert_allclose(p1.postures[0], transfer.chromosome_from_features(src[0])[0].postures, atol=1e-6)
    assert not np.allclose(p1.postures[0], p1.postures[3])
    many = jax.vmap(lambda f, k: transfer.initial_population(f, k, CFG))(
        jnp.stack([src, src]), jax.random.split(jax.random.key(1), 2))
    assert many.postures.shape == (2, 20, 6, 18)


def test_transferred_tripod_still_walks():
    f = feat.gait_features(mh.tripod_gait())
    chrom, _ = transfer.chromosome_from_features(f)
    fit = mh.evaluate(chrom, "flat", 0, "native")
    assert fit.distance / 2 > 0.3 and fit.total > 2.5


def test_metrics_on_hand_built_curves():
    evals = np.arange(11) * 10.0
    scratch = np.tile(np.linspace(0.0, 2.0, 11), (3, 1))
    transfer_c = scratch + 0.5
    m = metrics.transfer_metrics(transfer_c, scratch, evals, worst=-2.0, threshold_frac=0.9)
    np.testing.assert_allclose(m["jumpstart"]["per_seed"], 0.5)
    np.testing.assert_allclose(m["asymptotic"]["mean"], 0.5)
    # threshold -2 + 0.9 * 4 = 1.6: scratch reaches it at index 8 (80 evals), transfer at index 6 (60)
    assert m["threshold"] == 1.6
    np.testing.assert_allclose(m["time_to_threshold"]["per_seed"], 20.0)
    area_s = np.trapezoid(scratch[0] + 2.0, evals)
    np.testing.assert_allclose(m["area_ratio"]["mean"], 0.5 * 100 / area_s, rtol=1e-9)
    assert m["jumpstart"]["ci95"] == [0.5, 0.5]
    assert all(metrics.verdict(m)[k]["favours_transfer"] for k in metrics.verdict(m))
