"""Forward kinematics (paper Eq. 1) and analytic inverse kinematics of a leg.

Eq. (1) chains translations and rotations from the body to the foot:

    P = Tr(mount) Rot(z, psi_m) Rot(z, s_m theta_1) Tr(l1) Rot(y, theta_2) Tr(l2)
        Rot(y, theta_3) Tr(l3) u

with ``u`` the origin in homogeneous coordinates. The paper writes the leg
along its local y axis with theta_1 about y; here the leg points along its
local x axis (outward) and z is up, which is the same chain in a renamed
frame. ``psi_m`` = +90 deg for left legs and -90 deg for right legs,
``s_m`` = -1 on the left and +1 on the right so that a positive theta_1
swings every foot forward. Angles in radians, positions in metres, in the
body (torso) frame.
"""

from __future__ import annotations

import functools

import jax
import jax.numpy as jnp
import numpy as np

from mjx_hexapod import constants
from mjx_hexapod.config import DEFAULT, Config


def leg_mounts(config: Config = DEFAULT) -> np.ndarray:
    """Hip positions in the body frame, ``[6, 3]``."""
    r = config.robot
    return np.array(
        [[row * r.leg_spacing, side * r.body_width / 2, 0.0] for row, side in zip(constants.LEG_ROW, constants.LEG_SIDE)]
    )


def leg_yaws() -> np.ndarray:
    """Mount yaw ``psi_m`` of each leg, ``[6]`` radians."""
    return np.array([side * np.pi / 2 for side in constants.LEG_SIDE])


def swing_signs() -> np.ndarray:
    """``s_m``: joint-1 axis sign so that positive theta_1 is a forward swing, ``[6]``."""
    return -np.array(constants.LEG_SIDE, dtype=float)


def joint_limits(config: Config = DEFAULT) -> tuple[np.ndarray, np.ndarray]:
    """Table I ranges as ``(low[18], high[18])`` radians."""
    rng = np.deg2rad(np.array(config.robot.joint_range_deg))
    lo = np.tile(rng[:, 0], constants.N_LEGS)
    hi = np.tile(rng[:, 1], constants.N_LEGS)
    return lo, hi


def initial_posture(config: Config = DEFAULT) -> np.ndarray:
    """Table I initial angles for all legs, ``[18]`` radians."""
    return np.tile(np.deg2rad(np.array(config.robot.initial_deg)), constants.N_LEGS)


def _rot_z(a):
    c, s = jnp.cos(a), jnp.sin(a)
    z, o = jnp.zeros_like(a), jnp.ones_like(a)
    return jnp.stack([jnp.stack([c, -s, z, z], -1), jnp.stack([s, c, z, z], -1),
                      jnp.stack([z, z, o, z], -1), jnp.stack([z, z, z, o], -1)], -2)


def _rot_y(a):
    c, s = jnp.cos(a), jnp.sin(a)
    z, o = jnp.zeros_like(a), jnp.ones_like(a)
    return jnp.stack([jnp.stack([c, z, s, z], -1), jnp.stack([z, o, z, z], -1),
                      jnp.stack([-s, z, c, z], -1), jnp.stack([z, z, z, o], -1)], -2)


def _tr(v):
    v = jnp.asarray(v)
    eye = jnp.broadcast_to(jnp.eye(4, dtype=v.dtype), v.shape[:-1] + (4, 4))
    return eye.at[..., :3, 3].set(v)


# full float32 on every device: JAX's default lets a GPU since Ampere multiply float32 on TF32 tensor cores
# (a 10-bit mantissa: about 0.1 mm on a 0.2 m foot position), so the foot paths the transfer reads would
# depend on the card (docs/design.md, "The GPU's matrix products")
_matmul = functools.partial(jnp.matmul, precision=jax.lax.Precision.HIGHEST)


def forward_kinematics(angles, config: Config = DEFAULT):
    """Foot positions in the body frame from joint angles (Eq. 1).

    Args:
      angles: ``[..., 6, 3]`` joint angles (radians), or ``[..., 18]``.
    Returns:
      ``[..., 6, 3]`` foot-centre positions (metres, body frame).
    """
    angles = jnp.asarray(angles)
    if angles.shape[-1] == constants.N_JOINTS:
        angles = angles.reshape(angles.shape[:-1] + (constants.N_LEGS, constants.JOINTS_PER_LEG))
    r = config.robot
    dtype = angles.dtype if jnp.issubdtype(angles.dtype, jnp.floating) else jnp.float32
    angles = angles.astype(dtype)
    th1, th2, th3 = angles[..., 0], angles[..., 1], angles[..., 2]
    mount = jnp.asarray(leg_mounts(config), dtype)
    yaw = jnp.asarray(leg_yaws(), dtype)
    sgn = jnp.asarray(swing_signs(), dtype)

    def along_x(length):
        return _tr(jnp.broadcast_to(jnp.array([length, 0.0, 0.0], dtype), th1.shape + (3,)))

    t = functools.reduce(_matmul, [
        _tr(jnp.broadcast_to(mount, th1.shape + (3,))),
        _rot_z(jnp.broadcast_to(yaw, th1.shape)),
        _rot_z(sgn * th1),
        along_x(r.l1),
        _rot_y(th2),
        along_x(r.l2),
        _rot_y(th3),
        along_x(r.l3),
    ])
    u = jnp.array([0.0, 0.0, 0.0, 1.0], dtype)
    return _matmul(t, u)[..., :3]



def inverse_kinematics(feet, config: Config = DEFAULT):
    """Joint angles that put each foot at a body-frame point (analytic, knee-down branch).

    Args:
      feet: ``[..., 6, 3]`` foot-centre targets (metres, body frame).
    Returns:
      ``(angles[..., 6, 3], reachable[..., 6])``: where the target is outside
      the workspace (too far, too near, or needing angles beyond Table I),
      ``reachable`` is False and ``angles`` point the leg at the nearest
      reachable configuration (the distance clipped to the leg's reach, then
      every angle clipped to Table I).
    """
    feet = jnp.asarray(feet)
    r = config.robot
    dtype = feet.dtype if jnp.issubdtype(feet.dtype, jnp.floating) else jnp.float32
    feet = feet.astype(dtype)
    q = feet - jnp.asarray(leg_mounts(config), dtype)
    yaw = jnp.asarray(leg_yaws(), dtype)
    sgn = jnp.asarray(swing_signs(), dtype)
    c, s = jnp.cos(yaw), jnp.sin(yaw)
    a = c * q[..., 0] + s * q[..., 1]  # outward
    b = -s * q[..., 0] + c * q[..., 1]  # sideways in the leg frame
    z = q[..., 2]
    th1 = sgn * jnp.arctan2(b, a)
    rad = jnp.sqrt(a**2 + b**2) - r.l1
    rho2 = rad**2 + z**2
    cos3 = (rho2 - r.l2**2 - r.l3**2) / (2 * r.l2 * r.l3)
    in_reach = (cos3 >= -1.0 - 1e-6) & (cos3 <= 1.0 + 1e-6)
    th3 = jnp.arccos(jnp.clip(cos3, -1.0, 1.0))
    th2 = jnp.arctan2(-z, rad) - jnp.arctan2(r.l3 * jnp.sin(th3), r.l2 + r.l3 * jnp.cos(th3))
    angles = jnp.stack([th1, th2, th3], -1)
    rng = jnp.deg2rad(jnp.asarray(config.robot.joint_range_deg, dtype))
    tol = 1e-5
    in_range = jnp.all((angles >= rng[:, 0] - tol) & (angles <= rng[:, 1] + tol), -1)
    angles = jnp.clip(angles, rng[:, 0], rng[:, 1])
    return angles, in_reach & in_range
