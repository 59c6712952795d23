"""Fitness of paper Eq. (2) and (3) from a trajectory (Fig. 7), failure causes, robust aggregation.

    f = eta_a f_a + eta_q f_q + eta_d f_d

* ``f_a = exp(-phi_r^2)`` (Eq. 3): ``phi_r`` is the angle between the walking
  direction (the torso's displacement over the scored episode, in the ground
  plane) and the commanded straight-ahead direction, the direction the robot
  faces at its start state (``Trajectory.start_yaw``; world +x unperturbed).
* ``f_q``: the inner product of the robot's heading (torso forward axis in
  the ground plane) and the unit moving direction, averaged over the frames.
* ``f_d``: the distance moved, ``|d(T)|`` in metres.

A rollout that failed gets ``total = fitness.worst``, below any valid f.
Failures are detected for what they are, first matching cause wins:

* ``diverged``: a NaN, a simulator reset, or ``|qvel| > fitness.max_qvel``
  (and, only if ``fitness.max_speed > 0``, a mean speed above it);
* ``launched``: the torso rose above ``launch_height`` (standing height +
  highest block + ``fitness.launch_margin``) or moved vertically faster than
  ``fitness.launch_speed``: a solver glitch threw the robot, which walking
  never does (this replaces a cap on forward speed, which stood where the
  fastest real gaits are);
* ``fallen``: the torso upside down in any frame (tilted past ``fitness.fall_tilt_deg``
  from upright, 90 by default; less counts a near-fall that recovered as a fall);
* ``left_area``: the torso left the (tiled) rough ground.

Robust evaluation (:func:`aggregate`): ``fitness.samples = E`` rollouts of
one chromosome from perturbed starts become one record; ``total`` is the
mean (or a lower quantile) of the samples' totals, failed samples counting
as ``worst``; the cause fields count samples.
"""

from __future__ import annotations

import dataclasses
import math

import jax
import jax.numpy as jnp

from mjx_hexapod.config import DEFAULT, Config
from mjx_hexapod.rollout import Trajectory

CAUSES = ("diverged", "launched", "fallen", "left_area")


@jax.tree_util.register_dataclass
@dataclasses.dataclass(frozen=True)
class Fitness:
    """Fitness of each evaluated chromosome; every field has the batch shape.

    total: Eq. (2) (aggregated over samples); heading: eta_a f_a; posture:
    eta_q f_q; distance: eta_d f_d (means over the samples that did not
    fail, 0 if all failed); diverged, launched, fallen, left_area: how many
    of the chromosome's samples failed for that cause (0 or 1 with one sample).
    """

    total: jax.Array
    heading: jax.Array
    posture: jax.Array
    distance: jax.Array
    diverged: jax.Array
    launched: jax.Array
    fallen: jax.Array
    left_area: jax.Array

    @property
    def failures(self) -> jax.Array:
        """Failed samples per chromosome (each failed sample has exactly one cause)."""
        return self.diverged + self.launched + self.fallen + self.left_area

    @property
    def failed(self) -> jax.Array:
        """At least one sample failed."""
        return self.failures > 0

    def causes(self) -> dict:
        return {c: getattr(self, c) for c in CAUSES}


def torso_axes(quat):
    """The torso's axes from its quaternions ``[..., 4]`` (w, x, y, z): ``forward [..., 2]`` its x axis (the
    walking direction) on the ground plane, not normalised; ``up [..., 3]`` its z axis in the world (upside
    down where ``up[..., 2] < 0``: a fall)."""
    w, x, y, z = (quat[..., i] for i in range(4))
    forward = jnp.stack([1 - 2 * (y * y + z * z), 2 * (x * y + w * z)], -1)
    up = jnp.stack([2 * (x * z + w * y), 2 * (y * z - w * x), 1 - 2 * (x * x + y * y)], -1)
    return forward, up


def fall_cos(config: Config = DEFAULT) -> float:
    """The torso's up-vector height below which it has fallen: cos(``fitness.fall_tilt_deg``), exactly 0 at
    90 degrees (upside down)."""
    tilt = float(config.fitness.fall_tilt_deg)
    return 0.0 if tilt == 90.0 else math.cos(math.radians(tilt))  # cos(pi/2) is 6e-17, not 0


def fitness(traj: Trajectory, config: Config = DEFAULT, area_half_width: float = jnp.inf,
            launch_height: float = jnp.inf) -> Fitness:
    """Eq. (2) and the failure cause of every rollout of ``traj`` (any batch shape, one sample each)."""
    fz = config.fitness
    pos = jnp.asarray(traj.body_pos)
    quat = jnp.asarray(traj.body_quat)
    d = pos[..., -1, :2] - pos[..., 0, :2]
    dist = jnp.linalg.norm(d, axis=-1)
    unit = d / jnp.maximum(dist, 1e-9)[..., None]
    yaw0 = jnp.asarray(traj.start_yaw)
    c, s = jnp.cos(yaw0), jnp.sin(yaw0)
    ahead = c * d[..., 0] + s * d[..., 1]
    side = -s * d[..., 0] + c * d[..., 1]
    phi_r = jnp.arctan2(side, ahead)
    f_a = jnp.exp(-(phi_r**2))
    forward, up = torso_axes(quat)
    up_z = up[..., 2]
    forward = forward / jnp.maximum(jnp.linalg.norm(forward, axis=-1, keepdims=True), 1e-9)
    f_q = jnp.mean(jnp.sum(forward * unit[..., None, :], -1), -1)
    f_d = dist
    total = fz.eta_a * f_a + fz.eta_q * f_q + fz.eta_d * f_d

    finite = jnp.all(jnp.isfinite(pos), axis=(-1, -2)) & jnp.all(jnp.isfinite(quat), axis=(-1, -2))
    diverged = jnp.asarray(traj.nan) | ~finite | ~(jnp.asarray(traj.max_qvel) <= fz.max_qvel) | ~jnp.isfinite(total)
    if fz.max_speed > 0:
        diverged = diverged | (dist > fz.max_speed * config.walk_steps * config.control.timestep)
    launched = ~diverged & ((jnp.asarray(traj.max_height) > launch_height)
                            | (jnp.asarray(traj.max_vz) > fz.launch_speed))
    fallen = ~diverged & ~launched & jnp.any(up_z < fall_cos(config), -1)
    left = ~diverged & ~launched & ~fallen & jnp.any(jnp.max(jnp.abs(pos[..., :2]), -1) > area_half_width, -1)
    failed = diverged | launched | fallen | left
    clean = lambda v: jnp.where(failed, 0.0, v)
    i32 = lambda b: b.astype(jnp.int32)
    return Fitness(
        total=jnp.where(failed, jnp.float32(fz.worst), total),
        heading=clean(fz.eta_a * f_a),
        posture=clean(fz.eta_q * f_q),
        distance=clean(fz.eta_d * f_d),
        diverged=i32(diverged), launched=i32(launched), fallen=i32(fallen), left_area=i32(left),
    )


def aggregate(samples: Fitness, config: Config = DEFAULT) -> Fitness:
    """Combine per-sample records ``[..., E]`` into one per chromosome ``[...]`` (robust evaluation).

    ``total``: the mean over samples (``fitness.aggregate="mean"``) or their
    ``fitness.quantile`` (``"quantile"``), failed samples at ``worst``. The
    weighted terms are means over the samples that did not fail; the causes
    are summed.
    """
    fz = config.fitness
    if fz.aggregate == "mean":
        total = jnp.mean(samples.total, -1)
    else:
        total = jnp.quantile(samples.total, fz.quantile, axis=-1)
    ok = (samples.failures == 0).astype(jnp.float32)
    n_ok = jnp.maximum(jnp.sum(ok, -1), 1.0)
    mean_ok = lambda v: jnp.sum(v * ok, -1) / n_ok
    return Fitness(
        total=total.astype(jnp.float32),
        heading=mean_ok(samples.heading), posture=mean_ok(samples.posture), distance=mean_ok(samples.distance),
        diverged=jnp.sum(samples.diverged, -1), launched=jnp.sum(samples.launched, -1),
        fallen=jnp.sum(samples.fallen, -1), left_area=jnp.sum(samples.left_area, -1),
    )
