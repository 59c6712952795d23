"""Rollout backends: a batch of chromosomes to trajectories, on MJX or native MuJoCo.

Both backends play the same control schedule (:func:`genome.joint_targets`,
one target per physics step) on the same ``MjModel`` and return the same
:class:`Trajectory`: the torso pose and the feet at ``R`` recorded frames
(frame 0 at the end of the settling phase, then every ``record_every``
physics steps), the largest joint speed seen and a NaN flag. Nothing raises
on a diverged rollout: it comes back flagged and the fitness gives it the
defined worst value.

Note on sensors: MuJoCo computes sensors inside ``mj_forward`` before
integrating, so the feet of a frame lag its torso pose by one physics step
on both backends alike.
"""

from __future__ import annotations

import dataclasses
import functools
import os

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
from mujoco import mjx
from mujoco import rollout as mj_rollout

from mjx_hexapod import constants, robot
from mjx_hexapod.config import DEFAULT, Config
from mjx_hexapod.genome import Chromosome, control_schedule, joint_targets

BACKENDS = ("mjx", "native")


@jax.tree_util.register_dataclass
@dataclasses.dataclass(frozen=True)
class Trajectory:
    """What the fitness needs from a rollout; every field has the batch shape in front.

    body_pos: ``[..., R, 3]`` torso position (world); body_quat: ``[..., R, 4]``
    (w, x, y, z); feet: ``[..., R, 6, 3]`` foot centres (world); max_qvel: ``[...]``
    largest ``|qvel|`` over every physics step; nan: ``[...]`` any NaN seen.
    """

    body_pos: jax.Array
    body_quat: jax.Array
    feet: jax.Array
    max_qvel: jax.Array
    nan: jax.Array


def n_frames(config: Config = DEFAULT) -> int:
    return config.walk_steps // config.control.record_every + 1


# --------------------------------------------------------------------------- MJX


def _mjx_rollout_one(mx: mjx.Model, chromosome: Chromosome, qpos0: jax.Array, config: Config) -> Trajectory:
    settle, rec = config.settle_steps, config.control.record_every
    data = mjx.make_data(mx).replace(qpos=qpos0)

    def physics_step(carry, step):
        d, vmax, bad = carry
        d = d.replace(ctrl=joint_targets(chromosome, step, config))
        d = mjx.step(mx, d)
        speed = jnp.max(jnp.abs(d.qvel))
        bad = bad | ~jnp.isfinite(speed) | jnp.any(~jnp.isfinite(d.qpos))
        vmax = jnp.maximum(vmax, jnp.where(jnp.isfinite(speed), speed, jnp.inf))
        return (d, vmax, bad), None

    def frame(d):
        return d.qpos[:3], d.qpos[3:7], d.sensordata.reshape(constants.N_LEGS, 3)

    carry = (data, jnp.float32(0.0), jnp.bool_(False))
    carry, _ = jax.lax.scan(physics_step, carry, jnp.arange(settle))

    def segment(carry, j):
        carry, _ = jax.lax.scan(physics_step, carry, settle + j * rec + jnp.arange(rec))
        return carry, frame(carry[0])

    first = frame(carry[0])
    (d, vmax, bad), frames = jax.lax.scan(segment, carry, jnp.arange(n_frames(config) - 1))
    pos, quat, feet = (jnp.concatenate([f0[None], fs], 0) for f0, fs in zip(first, frames))
    return Trajectory(pos, quat, feet, vmax, bad)


@functools.lru_cache(maxsize=None)
def mjx_rollout_fn(config: Config):
    """A jitted ``(mjx_model, chromosomes[B], qpos0) -> Trajectory[B]`` for ``config``.

    The MJX model is an argument, not a constant, so terrains of the same
    size (other seeds) reuse the compiled program.
    """

    def batched(mx, chromosomes, qpos0):
        return jax.vmap(lambda c: _mjx_rollout_one(mx, c, qpos0, config))(chromosomes)

    return jax.jit(batched)


@functools.lru_cache(maxsize=16)
def put_model(terrain: str, seed: int, config: Config) -> mjx.Model:
    return mjx.put_model(robot.make_model(terrain, seed, config), impl="jax")


def rollout_mjx(chromosomes: Chromosome, terrain: str = "flat", seed: int = 0, config: Config = DEFAULT) -> Trajectory:
    """MJX rollouts of a flat batch ``chromosomes[B]`` (see :class:`Trajectory`)."""
    model = robot.make_model(terrain, seed, config)
    mx = put_model(terrain, int(seed) if terrain == "rough" else 0, config)
    qpos0 = jnp.asarray(robot.initial_qpos(model, config), jnp.float32)
    return mjx_rollout_fn(config)(mx, chromosomes, qpos0)


# ------------------------------------------------------------------------ native

_STATE = mujoco.mjtState.mjSTATE_FULLPHYSICS


def native_threads(config: Config = DEFAULT) -> int:
    n = config.experiment.native_threads
    return n if n > 0 else (os.cpu_count() or 1)


@functools.lru_cache(maxsize=8)
def _native_data(terrain: str, seed: int, config: Config, nthread: int):
    model = robot.make_model(terrain, seed, config)
    data = [mujoco.MjData(model) for _ in range(nthread)]
    d0 = mujoco.MjData(model)
    d0.qpos[:] = robot.initial_qpos(model, config)
    state0 = np.zeros(mujoco.mj_stateSize(model, _STATE))
    mujoco.mj_getState(model, d0, state0, _STATE)
    return model, data, state0


_control_fn = functools.lru_cache(maxsize=None)(lambda config: jax.jit(lambda c: control_schedule(c, config)))


def rollout_native(
    chromosomes: Chromosome,
    terrain: str = "flat",
    seed: int = 0,
    config: Config = DEFAULT,
    chunk: int = 256,
) -> Trajectory:
    """Native MuJoCo rollouts (``mujoco.rollout`` on a thread pool), same output as MJX.

    Runs in float64; returned as float32 numpy arrays. ``chunk`` bounds memory:
    at most that many full state trajectories are held at once.
    """
    nthread = native_threads(config)
    model, data, state0 = _native_data(terrain, int(seed) if terrain == "rough" else 0, config, nthread)
    flat = chromosomes.reshape(-1)
    batch = flat.length.shape[0]
    settle, rec, frames = config.settle_steps, config.control.record_every, n_frames(config)
    idx = settle + rec * np.arange(frames)  # indices into [initial, after step 1, ...]
    nq = model.nq
    out_pos = np.zeros((batch, frames, 3), np.float32)
    out_quat = np.zeros((batch, frames, 4), np.float32)
    out_feet = np.zeros((batch, frames, constants.N_LEGS, 3), np.float32)
    out_vmax = np.zeros(batch, np.float32)
    out_nan = np.zeros(batch, bool)
    for start in range(0, batch, chunk):
        part = flat[start:start + chunk]
        ctrl = np.asarray(_control_fn(config)(part), np.float64)
        b = ctrl.shape[0]
        state, sensor = mj_rollout.rollout(model, data[: min(nthread, b)], np.tile(state0, (b, 1)), ctrl)
        qpos = np.concatenate([np.tile(state0[1:1 + nq], (b, 1, 1)), state[:, :, 1:1 + nq]], 1)[:, idx]
        qvel = state[:, :, 1 + nq:1 + nq + model.nv]
        sens = np.concatenate([sensor[:, :1], sensor], 1)[:, idx]
        # A rollout that MuJoCo stopped (bad accelerations) holds its last state: time stops.
        time = state[:, :, 0]
        stalled = np.any(np.abs(np.diff(time, axis=1) - model.opt.timestep) > 0.5 * model.opt.timestep, axis=1)
        nan = ~np.all(np.isfinite(state), axis=(1, 2)) | stalled
        vmax = np.max(np.abs(np.nan_to_num(qvel, nan=np.inf)), axis=(1, 2))
        sl = slice(start, start + b)
        out_pos[sl], out_quat[sl] = qpos[..., :3], qpos[..., 3:7]
        out_feet[sl] = sens.reshape(b, frames, constants.N_LEGS, 3)
        out_vmax[sl], out_nan[sl] = np.where(stalled, np.inf, vmax), nan
    shape = chromosomes.batch_shape
    traj = Trajectory(out_pos, out_quat, out_feet, out_vmax, out_nan)
    return jax.tree.map(lambda x: x.reshape(shape + x.shape[1:]), traj)


def rollout(chromosomes: Chromosome, terrain: str = "flat", seed: int = 0, backend: str = "mjx",
            config: Config = DEFAULT) -> Trajectory:
    """Dispatch to :func:`rollout_mjx` or :func:`rollout_native`; any batch shape."""
    if backend == "mjx":
        shape = chromosomes.batch_shape
        traj = rollout_mjx(chromosomes.reshape(-1), terrain, seed, config)
        return jax.tree.map(lambda x: x.reshape(shape + x.shape[1:]), traj)
    if backend == "native":
        return rollout_native(chromosomes, terrain, seed, config)
    raise ValueError(f"backend={backend!r} is not allowed: one of {BACKENDS}")
