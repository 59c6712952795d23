"""The MJX window terrain (one proxy box per collider) against native MuJoCo's contacts on all 400 blocks."""

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
from mujoco import mjx

import mjx_hexapod as mh
from mjx_hexapod import constants, kinematics, robot, rollout, terrain


def settled_on_a_block():
    """A native state (full terrain) with foot 1 resting on a block: (model, data)."""
    m = mh.make_model("rough")
    d = mujoco.MjData(m)
    blocks = terrain.make_blocks(0)
    foot1 = np.asarray(mh.forward_kinematics(kinematics.initial_posture()))[0]
    near = np.argsort(np.linalg.norm(blocks.centres, axis=1))
    for b in near[:40]:
        mujoco.mj_resetData(m, d)
        d.qpos[:] = robot.initial_qpos(m)
        d.qpos[:2] = blocks.centres[b] - foot1[:2]
        d.ctrl[:] = m.key_ctrl[0]
        for _ in range(200):
            mujoco.mj_step(m, d)
        mujoco.mj_forward(m, d)
        names = {m.geom(c.geom1).name + m.geom(c.geom2).name for c in d.contact[: d.ncon]}
        if any("block" in n and "foot1" in n for n in names):
            return m, d
    raise AssertionError("no start with foot 1 on a block")


def window_contacts(qpos, config=mh.DEFAULT):
    """MJX's contacts at ``qpos`` on the window terrain: (window model, placed MJX model, contact)."""
    w = mh.make_model("rough", window=True, config=config)
    mx = rollout.put_model(w)
    ground = rollout.ground_for(w, terrain.block_table(0, config))
    dx = mjx.make_data(mx).replace(qpos=jnp.asarray(qpos, jnp.float32))
    dx = mjx.kinematics(mx, dx)
    placed, dx = rollout._place_proxies(mx, ground, dx, config)
    return w, placed, jax.jit(mjx.forward)(placed, dx)._impl.contact


def test_window_contacts_match_native_on_all_blocks():
    m, d = settled_on_a_block()
    name = lambda mm, g: mm.geom(int(g)).name
    native = {}
    for c in d.contact[: d.ncon]:
        a, b = name(m, c.geom1), name(m, c.geom2)
        collider, other = (a, b) if a in constants.COLLIDERS else (b, a)
        native[(collider, "floor" if other == "floor" else "block")] = (c.dist, np.array(c.pos), other)
    assert any(k[1] == "block" for k in native)

    w, placed, c = window_contacts(d.qpos)
    dist, geom, pos = np.asarray(c.dist), np.asarray(c.geom), np.asarray(c.pos)
    got = {}
    for g, dd, p in zip(geom[dist < 1e-9], dist[dist < 1e-9], pos[dist < 1e-9]):
        a, b = name(w, g[0]), name(w, g[1])
        collider, other = (a, b) if a in constants.COLLIDERS else (b, a)
        if other.startswith("proxy"):
            assert other == constants.PROXY_GEOMS[constants.COLLIDERS.index(collider)]
        got[(collider, "floor" if other == "floor" else "block")] = (dd, p)
    assert set(got) == set(native), (sorted(got), sorted(native))
    for key, (dd, p, _) in native.items():
        assert abs(got[key][0] - dd) < 2e-5  # penetration depth (m), float32 vs float64
        np.testing.assert_allclose(got[key][1], p, atol=2e-4)
    # each proxy sits exactly on the block the native contact touched
    for (collider, kind), (_, _, block_name) in native.items():
        if kind == "block":
            k = constants.COLLIDERS.index(collider)
            proxy = mujoco.mj_name2id(w, mujoco.mjtObj.mjOBJ_GEOM, constants.PROXY_GEOMS[k])
            block = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, block_name)
            np.testing.assert_allclose(np.asarray(placed.geom_pos[proxy]), m.geom_pos[block], atol=1e-6)
            np.testing.assert_allclose(np.asarray(placed.geom_size[proxy]), m.geom_size[block], atol=1e-6)


def test_window_wraps_periodically_over_tiles():
    cfg = mh.config.override(mh.DEFAULT, {"terrain.tiles": 3})
    table = terrain.block_table(0, cfg)
    span = cfg.terrain.blocks_per_side * cfg.terrain.grid_pitch
    pts = jnp.asarray([[0.01, -0.02], [0.01 + span, -0.02], [0.01, -0.02 - span], [0.01 + 2 * span, 0.0]])
    pos, quat, half = terrain.window_blocks(table, pts, cfg)
    pos = np.asarray(pos)
    np.testing.assert_allclose(pos[1, :2] - pos[0, :2], [span, 0], atol=1e-5)  # the same block one tile over
    np.testing.assert_allclose(pos[2, :2] - pos[0, :2], [0, -span], atol=1e-5)
    np.testing.assert_array_equal(np.asarray(half[0]), np.asarray(half[1]))
    assert pos[3, 2] < 0  # beyond the tiles: no block (1 m under the floor)


def test_foot_friction_is_the_configs_on_floor_and_blocks():
    """``robot.friction`` sets a foot's sliding friction on the floor and the blocks, below 1 as well: the
    feet take priority (MuJoCo otherwise takes the larger of the two geoms' frictions, the ground's 1)."""
    m0, d0 = settled_on_a_block()
    cfg = mh.config.override(mh.DEFAULT, {"robot.friction": 0.6})
    name = lambda mm, g: mm.geom(int(g)).name
    m = mh.make_model("rough", config=cfg)
    d = mujoco.MjData(m)
    d.qpos[:] = d0.qpos
    mujoco.mj_forward(m, d)
    native = {}
    for c in d.contact[: d.ncon]:
        names = {name(m, c.geom1), name(m, c.geom2)}
        native[frozenset(names)] = c.friction[0]
    feet = {k: f for k, f in native.items() if any(n.startswith("foot") for n in k)}
    assert any(any(n.startswith("block") for n in k) for k in feet) and any("floor" in k for k in feet)
    np.testing.assert_allclose(list(feet.values()), 0.6)
    np.testing.assert_allclose([f for k, f in native.items() if k not in feet], 1.0)  # belly spheres: the ground's

    w, _, c = window_contacts(d.qpos, cfg)
    hit = np.asarray(c.dist) < 1e-9
    fric, geom = np.asarray(c.friction)[hit, 0], np.asarray(c.geom)[hit]
    foot = np.array([name(w, a).startswith("foot") or name(w, b).startswith("foot") for a, b in geom])
    assert foot.sum() == len(feet)
    np.testing.assert_allclose(fric[foot], 0.6, rtol=1e-6)
    np.testing.assert_allclose(fric[~foot], 1.0, rtol=1e-6)
