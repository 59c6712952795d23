import mujoco
import numpy as np
import pytest

import mjx_hexapod as mh
from mjx_hexapod import constants, kinematics, robot


def random_angles(rng, n):
    lo, hi = kinematics.joint_limits()
    return rng.uniform(lo, hi, size=(n, 18))


def test_fk_initial_posture_by_hand():
    # Eq. (1) at (0, 45, 45) deg: femur 45 deg down, tibia vertical.
    r = mh.DEFAULT.robot
    feet = np.asarray(mh.forward_kinematics(kinematics.initial_posture()))
    reach = r.body_width / 2 + r.l1 + r.l2 * np.cos(np.pi / 4)
    drop = r.l2 * np.sin(np.pi / 4) + r.l3
    np.testing.assert_allclose(feet[0], [r.leg_spacing, reach, -drop], atol=1e-6)
    np.testing.assert_allclose(feet[5], [-r.leg_spacing, -reach, -drop], atol=1e-6)


def test_positive_swing_moves_every_foot_forward():
    a = kinematics.initial_posture().reshape(6, 3).copy()
    base = np.asarray(mh.forward_kinematics(a))
    a[:, 0] = np.deg2rad(20)
    moved = np.asarray(mh.forward_kinematics(a))
    assert np.all(moved[:, 0] > base[:, 0] + 0.01)


def test_fk_matches_simulator_sites():
    model = mh.make_model("flat")
    data = mujoco.MjData(model)
    rng = np.random.default_rng(0)
    for angles in random_angles(rng, 20):
        data.qpos[:] = robot.initial_qpos(model)
        data.qpos[3:7] = rng.normal(size=4) / 2 + [1, 0, 0, 0]
        data.qpos[3:7] /= np.linalg.norm(data.qpos[3:7])
        data.qpos[7:] = angles
        mujoco.mj_kinematics(model, data)
        torso = data.body(constants.TORSO)
        rot = torso.xmat.reshape(3, 3)
        sites = np.stack([data.site(s).xpos for s in constants.FOOT_SITES])
        body_frame = (sites - torso.xpos) @ rot
        np.testing.assert_allclose(np.asarray(mh.forward_kinematics(angles)), body_frame, atol=2e-6)


def test_ik_round_trip_inside_workspace():
    rng = np.random.default_rng(1)
    angles = random_angles(rng, 500).reshape(500, 6, 3).astype(np.float32)
    feet = mh.forward_kinematics(angles)
    back, ok = mh.inverse_kinematics(feet)
    assert np.all(np.asarray(ok))
    again = np.asarray(mh.forward_kinematics(back))
    # float32: positions of ~0.2 m carry ~1e-7 relative rounding per operation
    np.testing.assert_allclose(again, np.asarray(feet), atol=2e-6)


def test_ik_outside_workspace_is_flagged_and_defined():
    far = np.asarray(mh.forward_kinematics(kinematics.initial_posture())) * np.array([1, 3, 1])
    angles, ok = mh.inverse_kinematics(far)
    assert not np.any(np.asarray(ok))
    lo, hi = kinematics.joint_limits()
    a = np.asarray(angles).reshape(-1)
    assert np.all(np.isfinite(a)) and np.all(a >= lo - 1e-6) and np.all(a <= hi + 1e-6)
    # the nearest reachable configuration of a too-far target is the stretched leg
    np.testing.assert_allclose(a.reshape(6, 3)[:, 2], 0.0, atol=1e-3)


@pytest.mark.parametrize("shape", [(18,), (6, 3), (4, 5, 6, 3)])
def test_fk_batch_shapes(shape):
    x = np.zeros(shape, np.float32)
    out = mh.forward_kinematics(x)
    assert out.shape == (shape[:-1] if shape[-1] == 18 else shape[:-2]) + (6, 3)


def test_forward_kinematics_and_the_harmonic_fit_multiply_in_full_float32_on_every_device():
    """Every matrix product of Eq. (1) and of the foot paths' first harmonic (what the transfer reads) asks
    for HIGHEST precision, so a GPU that would run JAX's default on TF32 tensor cores (about 0.1 mm on a
    foot) gives the knowledge a CPU does."""
    import re

    import jax
    import jax.numpy as jnp

    from mjx_hexapod import features

    for fn, n in ((mh.forward_kinematics, 8), (features.harmonics, 1)):
        text = jax.jit(fn).lower(jnp.zeros((4, 6, 3), jnp.float32)).as_text()
        dots = re.findall(r"stablehlo\.dot_general.*", text)
        assert len(dots) == n and all("precision = [HIGHEST, HIGHEST]" in d for d in dots), (fn, dots)
