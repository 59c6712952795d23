"""Features of the reference tripod gait and the transfer rebuild against the source postures."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import mjx_hexapod as mh
from mjx_hexapod import features as feat
from mjx_hexapod import transfer
from mjx_hexapod.config import override
from mjx_hexapod.genome import make_chromosome
from mjx_hexapod.operators import init_population

CFG = mh.DEFAULT


def test_tripod_phases_and_groups():
    f = feat.gait_features(mh.tripod_gait())
    assert f.shape == (feat.n_features(CFG),)
    n, mean, c, verts = feat.unpack(f)
    assert int(n) == 4 and verts.shape == (6, 6, 3)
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


def random_gaits(n, seed=0):
    """Gaits inside the workspace: random postures near the standing posture (IK reachable)."""
    rng = np.random.default_rng(seed)
    lo, hi = mh.kinematics.joint_limits()
    base = mh.kinematics.initial_posture()
    out = []
    for i in range(n):
        k = 3 + i % 4
        p = np.clip(base + rng.normal(scale=0.25, size=(k, 18)), lo + 0.02, hi - 0.02)
        out.append(make_chromosome(p))
    return out


@pytest.mark.parametrize("gait", [mh.tripod_gait()] + random_gaits(4), ids=lambda g: f"{int(g.length)}postures")
def test_path_transfer_puts_every_foot_where_the_source_put_it(gait):
    """knowledge='paths': posture k of the transferred gait puts each foot where the source's posture k did.

    Checked against the source postures themselves (forward kinematics, Eq. 1), not against the
    rebuild's own features: within 5 mm everywhere (these gaits lie inside the workspace)."""
    f = feat.gait_features(gait)
    chrom, reach = transfer.chromosome_from_features(f, None, CFG)
    n = int(gait.length)
    assert int(chrom.length) == n and float(reach) == 1.0
    want = np.asarray(mh.forward_kinematics(gait.postures[:n]))
    got = np.asarray(mh.forward_kinematics(chrom.postures[:n]))
    assert np.abs(got - want).max() < 0.005
    # the stroke (fore-aft extent of each foot's path) is kept, unlike the first-harmonic rebuild
    stroke = lambda p: np.ptp(p[..., 0], axis=0)
    np.testing.assert_allclose(stroke(got), stroke(want), atol=0.005)
    if n == 3:
        old = transfer.chromosome_from_features(f, None, override(CFG, {"transfer.knowledge": "harmonic"}))[0]
        kept = stroke(np.asarray(mh.forward_kinematics(old.postures[:n]))) / np.maximum(stroke(want), 1e-9)
        assert np.median(kept[stroke(want) > 0.01]) < 0.85  # version 0.1 lost about 30% of a 3-posture stroke


def test_vector_transfer_gives_each_phase_group_one_phase():
    """knowledge='vectors' (the paper's motion vectors and phase classes): legs of a Table III group move together."""
    cfg = override(CFG, {"transfer.knowledge": "vectors"})
    g = random_gaits(1, seed=3)[0]
    f = feat.gait_features(g)
    _, _, c, _ = feat.unpack(f)
    groups = feat.phase_groups(np.asarray(feat.leg_phases(c)))
    chrom, _ = transfer.chromosome_from_features(f, None, cfg)
    c2 = np.asarray(transfer.group_phases(c, cfg.transfer.phase_tolerance_deg))
    ph2 = np.asarray(feat.leg_phases(jnp.asarray(c2)))
    for grp in set(groups):
        legs = np.nonzero(groups == grp)[0]
        d = (ph2[legs] - ph2[legs[0]] + 0.5) % 1.0 - 0.5
        assert np.abs(d).max() < 1e-4
    np.testing.assert_allclose(np.abs(c2), np.abs(np.asarray(c)), rtol=1e-5)  # only phases move, not amplitudes
    assert int(chrom.length) == int(g.length)


def test_transfer_population_is_pure_jittable_and_vmappable():
    src = jnp.stack([feat.gait_features(mh.tripod_gait(swing_deg=s)) for s in (15.0, 20.0, 25.0)])
    fn = jax.jit(lambda f, k: transfer.initial_population(f, k, CFG))
    p1 = fn(src, jax.random.key(0))
    p2 = fn(src, jax.random.key(0))
    np.testing.assert_array_equal(p1.postures, p2.postures)
    assert p1.length.shape == (20,)
    np.testing.assert_array_equal(p1.length[:10], 4)
    # the random part equals the scratch population from the same key
    scratch = jax.jit(lambda k: init_population(k, CFG))(jax.random.key(0))
    np.testing.assert_array_equal(p1.postures[10:], scratch.postures[10:])
    # repeats of a source are jittered, the first copies are not
    np.testing.assert_allclose(p1.postures[0], transfer.chromosome_from_features(src[0])[0].postures, atol=1e-6)
    assert not np.allclose(p1.postures[0], p1.postures[3])
    many = jax.vmap(lambda f, k: transfer.initial_population(f, k, CFG))(
        jnp.stack([src, src]), jax.random.split(jax.random.key(1), 2))
    assert many.postures.shape == (2, 20, 6, 18)


def test_transferred_gaits_keep_their_flat_ground_fitness(short_config):
    """Done-when of the fidelity issue: a gait rebuilt from its own knowledge (paths, no noise) keeps at least 90%
    of its robust flat-ground fitness, for the tripod and the evolved gaits kept as test data; the same starts."""
    from mjx_hexapod import genome
    from mjx_hexapod.task import HexapodTask
    from test_rollout import evolved_gaits

    cfg = override(short_config, {"control.episode_time": 1.5})
    src = genome.concatenate([genome.stack([mh.tripod_gait(cfg)]), evolved_gaits()])
    rebuilt = jax.vmap(lambda f: transfer.chromosome_from_features(f, None, cfg)[0])(feat.batch_features(src, cfg))
    task = HexapodTask("flat", 0, cfg, "native")
    f_src = np.asarray(task.evaluate(src, jax.random.key(5)).total)
    f_re = np.asarray(task.evaluate(rebuilt, jax.random.key(5)).total)
    assert np.all(f_src > 0.5), f_src  # walking gaits, so the ratio means something
    assert np.all(f_re >= 0.9 * f_src), (f_src, f_re)


def test_the_reports_batched_knowledge_is_each_gaits_own():
    """``analysis.batch_knowledge`` (one compiled program for all seeds' best gaits, as the report uses it)
    gives every gait the paths, motion vectors, phases and groups of ``analysis.gait_knowledge`` alone."""
    from mjx_hexapod import analysis

    pop = init_population(jax.random.key(4), CFG, n=5)  # random gaits of 3 to 6 postures
    pop = jax.tree.map(lambda a, b: jnp.concatenate([a, b[None]]), pop, mh.tripod_gait(CFG))
    batched = analysis.batch_knowledge(pop, CFG)
    assert len(batched) == 6 and len(set(np.asarray(pop.length).tolist())) > 1
    for i, got in enumerate(batched):
        alone = analysis.gait_knowledge(jax.tree.map(lambda x: x[i], pop), CFG)
        assert set(got) == set(alone)
        for k in ("paths", "mean", "motion_vectors", "phases"):
            np.testing.assert_allclose(got[k], alone[k], atol=1e-5, err_msg=f"gait {i}, {k}")
        np.testing.assert_array_equal(got["groups"], alone["groups"])
    np.testing.assert_array_equal(batched[-1]["groups"], [1, 2, 2, 1, 1, 2])  # the tripod (Table III)
