"""The chosen rough-terrain representation (capped box geoms) against native MuJoCo's contacts."""

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
from mujoco import mjx

import mjx_hexapod as mh
from mjx_hexapod import kinematics, robot, terrain


def settled_on_a_block():
    """A native state with foot 1 resting on a block: (model, data)."""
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


def test_mjx_contacts_match_native_on_blocks():
    m, d = settled_on_a_block()
    native = {}
    for c in d.contact[: d.ncon]:
        native[tuple(sorted((int(c.geom1), int(c.geom2))))] = (c.dist, np.array(c.pos))
    mx = mjx.put_model(m, impl="jax")
    dx = mjx.make_data(mx).replace(qpos=jnp.asarray(d.qpos, jnp.float32))
    dx = jax.jit(mjx.forward)(mx, dx)
    c = dx._impl.contact
    dist, geom, pos = np.asarray(c.dist), np.asarray(c.geom), np.asarray(c.pos)
    active = dist < m.geom_margin.max() + 1e-9
    got = {tuple(sorted(map(int, g))): (dd, p) for g, dd, p in zip(geom[active], dist[active], pos[active])}
    assert set(got) == set(native), (sorted(got), sorted(native))
    assert any(m.geom(g).name.startswith("block") for pair in native for g in pair)
    for pair, (dd, p) in native.items():
        assert abs(got[pair][0] - dd) < 2e-5  # penetration depth (m), float32 vs float64
        np.testing.assert_allclose(got[pair][1], p, atol=2e-4)
