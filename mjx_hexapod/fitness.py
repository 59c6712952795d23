"""Fitness of paper Eq. (2) and (3) from a trajectory (Fig. 7).

    f = eta_a f_a + eta_q f_q + eta_d f_d

* ``f_a = exp(-phi_r^2)`` (Eq. 3): ``phi_r`` is the angle between the walking
  direction (the torso's displacement over the scored episode, in the ground
  plane) and the commanded straight-ahead direction, the world +x axis the
  robot faces at the start.
* ``f_q``: the inner product of the robot's heading (torso forward axis in
  the ground plane) and the unit moving direction, averaged over the frames.
* ``f_d``: the distance moved, ``|d(T)|`` in metres.

The record returns the three weighted terms beside ``total``. A rollout that
diverged (NaN, a joint faster than ``fitness.max_qvel``) or fell (the torso
upside down in any frame) gets ``total = fitness.worst``, below any valid f.
So does a rollout that moved faster on average than ``control.max_speed``:
such distances come from solver glitches (a foot popping out of a block
launches the robot), not from walking, and the GA would otherwise breed
the glitch (seen once on MJX: f = 22 against about 5 for real gaits).
"""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp

from mjx_hexapod.config import DEFAULT, Config
from mjx_hexapod.rollout import Trajectory


@jax.tree_util.register_dataclass
@dataclasses.dataclass(frozen=True)
class Fitness:
    """Per-rollout fitness; every field has the batch shape.

    total: Eq. (2); heading: eta_a f_a; posture: eta_q f_q; distance: eta_d f_d;
    diverged: NaN or exploding rollout; fallen: torso flipped; left_area: the
    torso left the terrain's block area (only meaningful on rough ground).
    """

    total: jax.Array
    heading: jax.Array
    posture: jax.Array
    distance: jax.Array
    diverged: jax.Array
    fallen: jax.Array
    left_area: jax.Array

    @property
    def failed(self) -> jax.Array:
        return self.diverged | self.fallen


def _axes(quat):
    w, x, y, z = (quat[..., i] for i in range(4))
    forward = jnp.stack([1 - 2 * (y * y + z * z), 2 * (x * y + w * z)], -1)
    up_z = 1 - 2 * (x * x + y * y)
    return forward, up_z


def fitness(traj: Trajectory, config: Config = DEFAULT, area_half_width: float = jnp.inf) -> Fitness:
    """Eq. (2) for every rollout of ``traj`` (any batch shape)."""
    fz = config.fitness
    pos = jnp.asarray(traj.body_pos)
    quat = jnp.asarray(traj.body_quat)
    d = pos[..., -1, :2] - pos[..., 0, :2]
    dist = jnp.linalg.norm(d, axis=-1)
    unit = d / jnp.maximum(dist, 1e-9)[..., None]
    phi_r = jnp.arctan2(d[..., 1], d[..., 0])
    f_a = jnp.exp(-(phi_r**2))
    forward, up_z = _axes(quat)
    forward = forward / jnp.maximum(jnp.linalg.norm(forward, axis=-1, keepdims=True), 1e-9)
    f_q = jnp.mean(jnp.sum(forward * unit[..., None, :], -1), -1)
    f_d = dist
    diverged = jnp.asarray(traj.nan) | (jnp.asarray(traj.max_qvel) > fz.max_qvel)
    diverged = diverged | ~jnp.all(jnp.isfinite(pos), axis=(-1, -2)) | ~jnp.all(jnp.isfinite(quat), axis=(-1, -2))
    diverged = diverged | (dist > config.control.max_speed * config.walk_steps * config.control.timestep)
    fallen = jnp.any(up_z < 0.0, -1)
    left = jnp.any(jnp.max(jnp.abs(pos[..., :2]), -1) > area_half_width, -1)
    total = fz.eta_a * f_a + fz.eta_q * f_q + fz.eta_d * f_d
    failed = diverged | fallen | ~jnp.isfinite(total)
    worst = jnp.float32(fz.worst)
    clean = lambda v: jnp.where(failed, 0.0, v)
    return Fitness(
        total=jnp.where(failed, worst, total),
        heading=clean(fz.eta_a * f_a),
        posture=clean(fz.eta_q * f_q),
        distance=clean(fz.eta_d * f_d),
        diverged=diverged,
        fallen=fallen,
        left_area=left,
    )
