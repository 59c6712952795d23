import jax
import mujoco
import numpy as np
import pytest

import mjx_hexapod as mh
from mjx_hexapod import constants, kinematics, robot, terrain
from mjx_hexapod.config import ConfigError, override


def test_model_structure_follows_table_one():
    m = mh.make_model("flat")
    assert m.nu == 18 and m.nq == 7 + 18
    lo, hi = kinematics.joint_limits()
    np.testing.assert_allclose(m.jnt_range[1:, 0], lo, atol=1e-6)  # MJCF holds 6 digits
    np.testing.assert_allclose(m.jnt_range[1:, 1], hi, atol=1e-6)
    np.testing.assert_allclose(m.actuator_ctrlrange[:, 0], lo, atol=1e-6)
    np.testing.assert_allclose(robot.initial_qpos(m)[7:], kinematics.initial_posture(), atol=1e-6)
    names = [m.actuator(i).name for i in range(m.nu)]
    assert names == [f"{j}_act" for j in constants.JOINT_NAMES]


def test_only_feet_and_belly_collide_with_the_ground():
    m = mh.make_model("rough")
    colliders = {m.geom(i).name for i in range(m.ngeom) if m.geom_contype[i]}
    assert colliders == set(constants.COLLIDERS)
    assert all(m.geom_conaffinity[i] == 0 for i in range(m.ngeom) if m.geom_contype[i])


def test_window_model_pairs_each_collider_with_its_own_proxy_only():
    from mujoco.mjx._src.collision_driver import geom_pairs

    m = mh.make_model("rough", window=True)
    name = lambda g: m.geom(int(g)).name
    pairs = {tuple(sorted((name(a), name(b)))) for a, b, _ in geom_pairs(m)}
    want = {tuple(sorted((c, "floor"))) for c in constants.COLLIDERS}
    want |= {tuple(sorted((c, p))) for c, p in zip(constants.COLLIDERS, constants.PROXY_GEOMS)}
    assert pairs == want
    assert not any(m.geom(i).name.startswith("block") for i in range(m.ngeom))


def test_initial_posture_stands(short_config):
    from mjx_hexapod.task import HexapodTask

    cfg = short_config
    still = mh.Chromosome(np.tile(kinematics.initial_posture(), (1, 6, 1)).astype(np.float32), np.array([3], np.int32))
    traj, _ = HexapodTask("flat", 0, cfg, "native").trajectories(still, samples=1)
    traj = jax.tree.map(lambda x: np.asarray(x)[:, 0], traj)
    z = traj.body_pos[0, :, 2]
    # torso within 1 cm of the kinematic standing height, belly clear of the ground
    assert np.all(np.abs(z - robot.standing_height(cfg)) < 0.01)
    assert np.all(z - cfg.robot.body_height > 0.1)
    # at rest: under 1 mm of creep in 0.5 s (version 0.1's 1-iteration solver crept 5.7 mm)
    assert np.abs(traj.body_pos[0, -1] - traj.body_pos[0, 0]).max() < 0.001
    assert traj.max_qvel[0] < 5.0


def test_terrain_is_deterministic_and_seeded():
    a, b, c = terrain.make_blocks(3), terrain.make_blocks(3), terrain.make_blocks(4)
    np.testing.assert_array_equal(a.half_sizes, b.half_sizes)
    np.testing.assert_array_equal(a.yaws, b.yaws)
    # two seeds: the blocks sit on the same grid but differ in size, height and yaw, block by block
    np.testing.assert_array_equal(a.centres, c.centres)
    assert np.mean(np.abs(a.yaws - c.yaws) > 1e-3) > 0.95
    assert np.mean(np.abs(a.half_sizes - c.half_sizes).max(1) > 1e-4) > 0.95
    ma, mc = mh.make_model("rough", 3), mh.make_model("rough", 4)
    blocks = [i for i in range(ma.ngeom) if ma.geom(i).name.startswith("block")]
    assert np.mean(np.abs(ma.geom_quat[blocks] - mc.geom_quat[blocks]).max(1) > 1e-4) > 0.95


def test_block_statistics():
    cfg = mh.DEFAULT
    blk = terrain.make_blocks(0)
    assert blk.centres.shape == (400, 2)
    sides = 2 * blk.half_sizes[:, :2] / cfg.robot.body_length
    assert sides.min() >= 0.10 and sides.max() <= 0.20
    assert sides.min() < 0.11 and sides.max() > 0.19  # the whole range is used
    lo, hi = cfg.terrain.block_height
    assert blk.heights.min() >= lo and blk.heights.max() <= hi
    # yaw uniform on [0, pi): mean pi/2, std pi/sqrt(12)
    assert abs(blk.yaws.mean() - np.pi / 2) < 0.15 and abs(blk.yaws.std() - np.pi / np.sqrt(12)) < 0.1
    # a 20 x 20 grid at the configured pitch
    xs = np.unique(np.round(blk.centres[:, 0], 6))
    assert len(xs) == 20 and np.allclose(np.diff(xs), cfg.terrain.grid_pitch)


def test_rough_model_has_400_blocks_with_contact_caps_and_tiles():
    m = mh.make_model("rough")
    blocks = [i for i in range(m.ngeom) if m.geom(i).name.startswith("block")]
    assert len(blocks) == 400
    assert "max_geom_pairs" in [m.numeric(i).name for i in range(m.nnumeric)]
    t3 = mh.make_model("rough", 0, override(mh.DEFAULT, {"terrain.tiles": 3}))
    blocks3 = [i for i in range(t3.ngeom) if t3.geom(i).name.startswith("block")]
    assert len(blocks3) == 3600
    span = mh.DEFAULT.terrain.blocks_per_side * mh.DEFAULT.terrain.grid_pitch
    np.testing.assert_allclose(t3.geom_pos[blocks3[:400]], m.geom_pos[blocks])  # the middle tile first
    shifted = t3.geom_pos[blocks3[400:800]] - m.geom_pos[blocks]
    assert np.allclose(np.abs(shifted[:, :2]).max(1), span) and np.allclose(shifted[:, 2], 0)


def test_hfield_representation_builds():
    cfg = override(mh.DEFAULT, {"terrain.representation": "hfield", "terrain.hfield_cell": 0.02})
    m = mh.make_model("rough", 0, cfg)
    assert m.nhfield == 1 and m.hfield_data.max() > 0


def test_window_needs_a_sparse_enough_grid():
    with pytest.raises(ConfigError, match="terrain.grid_pitch"):
        override(mh.DEFAULT, {"terrain.grid_pitch": 0.1})
    override(mh.DEFAULT, {"terrain.grid_pitch": 0.1, "terrain.mjx_collision": "all"})  # every block: allowed


def test_bad_terrain_name():
    with pytest.raises(ConfigError, match="terrain"):
        mh.make_model("mars")
