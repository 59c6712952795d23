"""``HexapodTask``: the hexapod on one terrain, as a reusable optimisation problem.

A task owns, once, everything a rollout needs: the ``MjModel`` (the full
terrain, for the native simulator and for rendering), the MJX model (the
window model on rough box terrain), the block table, the start state and
the area. It is a pytree: its arrays (the MJX model, the ground, the start
state) are its leaves, so ``jax.jit(f)(task, x)`` passes the model into the
compiled program as an argument, not as a constant, and a task on another
terrain seed of the same size reuses the compiled program.

::

    task = HexapodTask("rough", seed=0, config=config, backend="mjx")
    fit = task.evaluate(chromosomes)                 # Fitness, shaped like chromosomes.length
    fit = jax.jit(lambda t, c, k: t.evaluate(c, k))(task, chromosomes, key)
    x = task.random(key, 20)                         # random genomes (Table I)
    v = task.to_vector(x, postures=3)                # [20, 54] in [0, 1], for fixed-length optimisers

On the native backend ``evaluate`` is a ``jax.pure_callback`` into
``mujoco.rollout`` that works under ``jit`` and ``vmap``.
"""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np

from mjx_hexapod import _xla_guard, constants, kinematics, robot, rollout, terrain as terrain_mod
from mjx_hexapod.config import DEFAULT, Config, ConfigError
from mjx_hexapod.fitness import Fitness, aggregate, fitness
from mjx_hexapod.genome import Chromosome
from mjx_hexapod.operators import init_population

CPU_DISPATCH_INLINE = _xla_guard.sync_cpu_dispatch()  # the native backend's callback must not wait on itself
CPU_CLIENT_GUARDED = _xla_guard.guard_cpu_client()  # jaxlib 0.10: the CPU client starts on one core (item 2)


def gpu_visible() -> bool:
    """Whether JAX sees a GPU: what ``"auto"`` (the backend, ``control.mjx_impl``) decides by."""
    return any(d.platform == "gpu" for d in jax.devices())


def resolve_backend(backend: str) -> str:
    """``"auto"`` is MJX where JAX sees a GPU, the native simulator otherwise."""
    if backend == "auto":
        return "mjx" if gpu_visible() else "native"
    if backend not in rollout.BACKENDS:
        raise ConfigError(f"backend={backend!r} is not allowed: 'auto', 'mjx' or 'native'")
    return backend


def resolve_mjx_impl(config: Config) -> Config:
    """``config`` with ``control.mjx_impl="auto"`` made ``"warp"`` (MuJoCo Warp) where JAX sees a GPU and
    warp-lang imports, ``"jax"`` otherwise; any other config unchanged. Runs and studies resolve it before
    their folder is made, so config.json says which implementation ran and a resumed run keeps it. Warp is
    chosen on the evidence of docs/performance.md, "The study on MuJoCo Warp": at the study's size its
    gaits, simulated again natively, drop and fail as the JAX implementation's do, in less wall time."""
    if config.control.mjx_impl != "auto":
        return config
    return config.replace(control=dataclasses.replace(
        config.control, mjx_impl="warp" if gpu_visible() and rollout.warp_available() else "jax"))


def mjx_impl_note(requested: Config, resolved: Config) -> str | None:
    """A line saying what ``control.mjx_impl="auto"`` chose and why; None where it was not "auto"."""
    if requested.control.mjx_impl != "auto":
        return None
    if resolved.control.mjx_impl == "warp":
        return "control.mjx_impl auto: MuJoCo Warp (JAX sees a GPU and warp-lang is installed)"
    return ("control.mjx_impl auto: the JAX implementation (" +
            ("warp-lang is not installed: pip install 'mjx_hexapod[warp]' for MuJoCo Warp, about 3x the "
             "rollouts a second on an H200)" if gpu_visible() else "no GPU: MuJoCo Warp runs on NVIDIA GPUs") + ")")


class _Native:
    """The native simulator's host objects; compared by identity (each task its own callback)."""

    def __init__(self, model, config: Config):
        self.model = model
        self.datas = rollout.make_datas(model, config)


@jax.tree_util.register_pytree_node_class
class HexapodTask:
    """The hexapod walking task on ``terrain`` ("flat" | "rough") with ``seed``, on one backend.

    ``launch_height``: a torso above it [m] was launched (standing height +
    highest block + ``fitness.launch_margin``).
    """

    def __init__(self, terrain: str = "flat", seed: int = 0, config: Config | None = None, backend: str = "auto"):
        config = DEFAULT if config is None else config
        if terrain not in robot.TERRAINS:
            raise ConfigError(f"terrain={terrain!r} is not allowed: one of {robot.TERRAINS}")
        self.terrain = terrain
        self.seed = int(seed) if terrain == "rough" else 0
        self.config = config
        self.backend = resolve_backend(backend)
        self.model = robot.make_model(terrain, self.seed, config)
        top = config.terrain.block_height[1] if terrain == "rough" else 0.0
        self.launch_height = robot.standing_height(config) + top + config.fitness.launch_margin
        self.qpos0 = jnp.asarray(robot.initial_qpos(self.model), jnp.float32)
        t = config.terrain
        window = terrain == "rough" and t.representation == "boxes" and t.mjx_collision == "window"
        self.mx, self.ground, self._native = None, None, None
        if self.backend == "mjx":
            if jax.default_backend() == "cpu":
                from mjx_hexapod import _xla_guard

                _xla_guard.serialise_cpu_pool()
            mjx_model = robot.make_model(terrain, self.seed, config, window=window) if window else self.model
            impl = resolve_mjx_impl(config).control.mjx_impl
            self.mx = rollout.put_model(mjx_model, impl)
            self.ground = rollout.ground_for(mjx_model, terrain_mod.block_table(self.seed, config) if window else None,
                                             impl)
        else:
            self._native = _Native(self.model, config)

    # ------------------------------------------------------------- pytree
    def tree_flatten(self):
        children = (self.mx, self.ground, self.qpos0)
        aux = (self.terrain, self.seed if self.backend == "native" else None, self.config, self.backend,
               self.launch_height, self._native)
        return children, aux

    @classmethod
    def tree_unflatten(cls, aux, children):
        obj = object.__new__(cls)
        obj.terrain, seed, obj.config, obj.backend, obj.launch_height, obj._native = aux
        obj.seed = seed
        obj.mx, obj.ground, obj.qpos0 = children
        obj.model = obj._native.model if obj._native is not None else None
        return obj

    def with_table(self, table) -> "HexapodTask":
        """This task with the MJX window's block table ``table`` (a :class:`~mjx_hexapod.terrain.BlockTable`,
        traced or not): another terrain seed of the same size is this task with that seed's table, the only
        field in which the two differ. A task that moves no blocks (flat, native, full collision) takes
        only None and is returned as it is."""
        if self.ground is None or self.ground.table is None:
            if table is not None:
                raise ValueError(f"with_table: a {self.terrain} {self.backend} task moves no blocks; table must be None")
            return self
        if table is None:
            raise ValueError("with_table: a task that moves blocks needs a table (None would leave its blocks unplaced)")
        children, aux = self.tree_flatten()
        mx, ground, qpos0 = children
        return HexapodTask.tree_unflatten(aux, (mx, dataclasses.replace(ground, table=table), qpos0))

    # ---------------------------------------------------------- properties
    @property
    def area_half_width(self) -> float:
        """Half width of the (tiled) rough ground; a torso beyond it left the area."""
        if self.terrain == "flat":
            return float("inf")
        return terrain_mod.area_half_width(self.config) * self.config.terrain.tiles

    # --------------------------------------------------------------- rollouts
    def rollout(self, chromosomes: Chromosome, offsets, record_qpos: bool = False) -> rollout.Trajectory:
        """Rollouts of a flat batch ``chromosomes[B]`` from the keyframe moved by ``offsets[B, 3]``
        (dx, dy, yaw; :func:`rollout.start_qpos`), traceable. The native backend builds its start
        states in float64 from the model's own keyframe, so zero offsets are the keyframe exactly."""
        if self.backend == "mjx":
            qpos = rollout.start_qpos(self.qpos0, offsets)
            return _rollout_mjx(self.mx, self.ground, chromosomes, qpos, self.config, record_qpos)
        return _rollout_native(self._native, chromosomes, offsets, self.config, record_qpos)

    def start_offsets(self, key, n: int, samples: int, perturb=None):
        """``[n * samples, 3]`` start offsets (:func:`rollout.start_offsets`) times ``perturb``.

        ``perturb`` (traced or not; default ``samples > 1``) scales the offsets:
        0 gives the keyframe itself, the paper's single start.
        """
        perturb = samples > 1 if perturb is None else perturb
        key = jax.random.key(0) if key is None else key
        offsets = rollout.start_offsets(key, n * samples, self.terrain, self.config)
        return offsets * jnp.asarray(perturb, jnp.float32)

    def evaluate(self, chromosomes: Chromosome, key=None, samples: int | None = None, perturb=None) -> Fitness:
        """Fitness (Eq. 2) of every chromosome, any batch shape; jittable, vmappable.

        ``samples`` rollouts each (default ``fitness.samples``; 1 = the paper's
        single rollout, unperturbed); with more, the starts are perturbed by
        draws from ``key`` (None: a fixed key, so repeated calls agree) and the
        records are aggregated (:func:`fitness.aggregate`). ``perturb`` (a
        traced 0/1 is fine) overrides whether starts are perturbed.
        """
        samples = self.config.fitness.samples if samples is None else int(samples)
        perturb = samples > 1 if perturb is None else perturb
        return _evaluate(self, chromosomes, key, samples, perturb)

    def trajectories(self, chromosomes: Chromosome, key=None, samples: int | None = None, perturb=None,
                     record_qpos: bool = False):
        """The rollouts behind :meth:`evaluate`: ``(Trajectory[..., E], per-sample Fitness[..., E])``."""
        samples = self.config.fitness.samples if samples is None else int(samples)
        perturb = samples > 1 if perturb is None else perturb
        return _trajectories(self, chromosomes, key, samples, perturb, record_qpos)

    # ----------------------------------------------------------------- genomes
    def random(self, key, n: int) -> Chromosome:
        """``n`` random genomes: n uniform in min..max postures, angles uniform in Table I (canonical)."""
        return init_population(key, self.config, n)

    def to_vector(self, chromosomes: Chromosome, postures: int = 3):
        """The first ``postures`` postures as numbers in [0, 1] (Table I ranges), ``[..., postures * 18]``."""
        lo, hi = (jnp.asarray(x, jnp.float32) for x in kinematics.joint_limits(self.config))
        p = chromosomes.postures[..., :postures, :]
        return ((p - lo) / (hi - lo)).reshape(p.shape[:-2] + (postures * constants.N_JOINTS,))

    def from_vector(self, vectors, postures: int = 3) -> Chromosome:
        """Inverse of :meth:`to_vector`: ``[..., postures * 18]`` in [0, 1] (clipped) to chromosomes of that length."""
        g = self.config.mgg
        if not g.min_postures <= postures <= g.padded_postures:
            raise ConfigError(f"postures={postures} is not allowed: {g.min_postures}..{g.padded_postures}")
        lo, hi = (jnp.asarray(x, jnp.float32) for x in kinematics.joint_limits(self.config))
        v = jnp.clip(jnp.asarray(vectors, jnp.float32), 0.0, 1.0)
        p = lo + v.reshape(v.shape[:-1] + (postures, constants.N_JOINTS)) * (hi - lo)
        pad = jnp.zeros(p.shape[:-2] + (g.padded_postures - postures, constants.N_JOINTS), jnp.float32)
        length = jnp.full(p.shape[:-2], postures, jnp.int32)
        return Chromosome(jnp.concatenate([p, pad], -2), length)


# ----------------------------------------------------------------- compiled parts

_rollout_mjx = jax.jit(rollout.rollout_mjx, static_argnames=("config", "record_qpos"))


def _rollout_native(native: _Native, chromosomes: Chromosome, offsets, config: Config, record_qpos: bool):
    b, frames, nq = offsets.shape[0], rollout.n_frames(config), native.model.nq
    f32 = lambda *s: jax.ShapeDtypeStruct(s, jnp.float32)
    shapes = rollout.Trajectory(body_pos=f32(b, frames, 3), body_quat=f32(b, frames, 4),
                                feet=f32(b, frames, constants.N_LEGS, 3), max_qvel=f32(b), max_height=f32(b),
                                max_vz=f32(b), nan=jax.ShapeDtypeStruct((b,), jnp.bool_), start_yaw=f32(b),
                                qpos=f32(b, frames, nq) if record_qpos else None)

    def host(postures, length, off):
        # vmapped axes in front of the batch (vmap_method="expand_dims"): an argument that is not batched
        # along one of them has size 1 there, so broadcast all three to the common leading shape
        lead = np.broadcast_shapes(postures.shape[:-3], length.shape[:-1], off.shape[:-2])
        postures = np.broadcast_to(postures, lead + postures.shape[-3:])
        length = np.broadcast_to(length, lead + length.shape[-1:])
        off = np.broadcast_to(off, lead + off.shape[-2:])
        flat = Chromosome(np.asarray(postures).reshape((-1,) + postures.shape[-2:]), np.asarray(length).reshape(-1))
        q = rollout.start_qpos(native.model.key_qpos[0], np.asarray(off, np.float64).reshape(-1, 3))
        with _xla_guard.all_cores():  # called back on one of XLA's threads: MuJoCo's threads start from it
            traj = rollout.rollout_native(native.model, native.datas, flat, q, config, record_qpos)
        return jax.tree.map(lambda x: x.reshape(lead + (b,) + x.shape[1:]), traj)

    return jax.pure_callback(host, shapes, chromosomes.postures, chromosomes.length, offsets,
                             vmap_method="expand_dims")


def _reshape_tree(tree, shape):
    return jax.tree.map(lambda x: x.reshape(shape + x.shape[1:]), tree)


def _trajectories_flat(task: HexapodTask, chromosomes: Chromosome, key, samples: int, perturb,
                       record_qpos: bool):
    shape = chromosomes.batch_shape
    flat = chromosomes.reshape(-1)
    n = flat.length.shape[0]
    reps = jax.tree.map(lambda x: jnp.repeat(x, samples, 0), flat)
    # common random numbers: every chromosome of the call starts from the same ``samples`` starts, so a
    # gait's fitness does not depend on where it sits in the batch (nor on the batch's size)
    offsets = jnp.tile(task.start_offsets(key, 1, samples, perturb), (n, 1))
    traj = task.rollout(reps, offsets, record_qpos)
    per = fitness(traj, task.config, task.area_half_width, task.launch_height)
    full = shape + (samples,)
    return _reshape_tree(traj, full), _reshape_tree(per, full)


_trajectories = jax.jit(_trajectories_flat, static_argnames=("samples", "record_qpos"))


def _evaluate_impl(task: HexapodTask, chromosomes: Chromosome, key, samples: int, perturb) -> Fitness:
    _, per = _trajectories_flat(task, chromosomes, key, samples, perturb, False)
    return aggregate(per, task.config)


_evaluate = jax.jit(_evaluate_impl, static_argnames=("samples",))


@jax.jit
def mean_over_keys(task: HexapodTask, chromosomes: Chromosome, keys) -> jax.Array:
    """Total fitness of every chromosome averaged over ``keys [S]`` robust evaluations (``S x fitness.samples``
    starts, the same starts for every chromosome): a second look at gaits a search kept. One compiled call."""
    return jnp.mean(jax.vmap(lambda k: task.evaluate(chromosomes, k).total)(keys), 0)


def evaluate(chromosomes: Chromosome, terrain: str = "flat", seed: int = 0, backend: str = "mjx",
             config: Config | None = None, key=None, samples: int | None = None) -> Fitness:
    """Fitness (Eq. 2) of every chromosome: the one-line convenience around :class:`HexapodTask`.

    Any batch shape, e.g. ``[batch]`` or ``[runs, batch]``. Builds a task (model, terrain) for the call;
    for many calls build the task once and use ``task.evaluate``. ``key`` and ``samples``: robust
    evaluation (:meth:`HexapodTask.evaluate`). Returns numpy fields shaped like ``chromosomes.length``.
    """
    task = HexapodTask(terrain, seed, DEFAULT if config is None else config, backend)
    return jax.tree.map(np.asarray, task.evaluate(chromosomes, key, samples))
