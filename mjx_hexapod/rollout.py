"""Rollout backends: a batch of chromosomes and start states to trajectories, on MJX or native MuJoCo.

Both backends play the same control schedule (:func:`genome.joint_targets`,
one target per physics step) from the same start states and return the same
:class:`Trajectory`: the torso pose and the feet at ``R`` recorded frames
(frame 0 at the end of the settling phase, then every ``record_every``
physics steps), and what failure detection needs over every physics step of
the walk (largest joint speed, highest torso, fastest vertical torso speed,
NaN or a simulator reset). Nothing raises on a diverged rollout: it comes
back flagged and the fitness gives it the defined worst value.

A start state is the keyframe "stand" moved by an offset ``(dx, dy, yaw)``
(:func:`start_qpos`); :func:`start_offsets` draws them for robust evaluation.

On MJX the rough box terrain uses the window model (:mod:`terrain`): each
collider's proxy box is moved onto the block of its grid cell before every
physics step. Only arrays (the MJX model, the block table, the start
states) enter the compiled program, so another terrain seed of the same
size reuses it.

Note on sensors: MuJoCo computes sensors inside ``mj_forward`` before
integrating, so the feet of a frame lag its torso pose by one physics step
on both backends alike.
"""

from __future__ import annotations

import collections
import contextlib
import dataclasses
import importlib
import io
import os
import threading
import time
import warnings

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
from mujoco import rollout as mj_rollout

from mjx_hexapod import constants, terrain as terrain_mod
from mjx_hexapod.config import DEFAULT, Config, ConfigError
from mjx_hexapod.genome import Chromosome, control_schedule, joint_targets

with contextlib.redirect_stdout(io.StringIO()):  # MJX prints "Failed to import warp" when the optional backend is absent
    from mujoco import mjx
    from mujoco.mjx._src import math as mjx_math  # the quaternion convention MJX itself uses

BACKENDS = ("mjx", "native")

# MuJoCo's own warnings ("Nan, Inf or huge value in QACC ... unstable") are counted here instead of
# printed; every such event also shows in a rollout's ``unstable`` flag.
WARNINGS: collections.Counter = collections.Counter()


def _count_warning(message: str) -> None:
    WARNINGS[message.split(" at ")[0].split(".")[0]] += 1


mujoco.set_mju_user_warning(_count_warning)


@jax.tree_util.register_dataclass
@dataclasses.dataclass(frozen=True)
class Trajectory:
    """What the fitness needs from a rollout; every field has the batch shape in front.

    body_pos ``[..., R, 3]`` torso position (world); body_quat ``[..., R, 4]``
    (w, x, y, z); feet ``[..., R, 6, 3]`` foot centres (world); over the
    walk's physics steps: max_qvel ``[...]`` largest ``|qvel|``, max_height
    ``[...]`` highest torso z, max_vz ``[...]`` fastest ``|torso vz|``; nan
    ``[...]`` a NaN was seen or the simulator reset itself (native: bad
    accelerations); start_yaw ``[...]`` the start state's yaw (the commanded
    straight-ahead direction). qpos ``[..., R, nq]`` only when recorded
    (videos), else None.
    """

    body_pos: jax.Array
    body_quat: jax.Array
    feet: jax.Array
    max_qvel: jax.Array
    max_height: jax.Array
    max_vz: jax.Array
    nan: jax.Array
    start_yaw: jax.Array
    qpos: jax.Array | None = None


def n_frames(config: Config = DEFAULT) -> int:
    return config.walk_steps // config.control.record_every + 1


def reshape(traj: Trajectory, shape) -> Trajectory:
    """Give the leading (flat batch) axis of every field the shape ``shape``."""
    return jax.tree.map(lambda x: x.reshape(tuple(shape) + x.shape[1:]), traj)


# ------------------------------------------------------------------ start states


def start_offsets(key, n: int, terrain: str, config: Config = DEFAULT):
    """``[n, 3]`` start offsets ``(dx, dy, yaw)`` for robust evaluation, uniform in the ``fitness.start_*`` ranges.

    On rough ground the position also moves by up to ``fitness.start_cells``
    grid pitches, so the robot starts over other blocks.
    """
    fz = config.fitness
    reach = fz.start_xy + (fz.start_cells * config.terrain.grid_pitch if terrain == "rough" else 0.0)
    u = jax.random.uniform(key, (n, 3), minval=-1.0, maxval=1.0)
    return u * jnp.asarray([reach, reach, np.deg2rad(fz.start_yaw_deg)], jnp.float32)


def start_qpos(qpos0, offsets):
    """Start ``qpos[..., nq]`` from the keyframe ``qpos0[nq]`` and offsets ``[..., 3]`` (dx, dy, yaw).

    Works on numpy (float64) and JAX arrays alike.
    """
    xp = jnp if isinstance(offsets, jax.Array) else np
    offsets = xp.asarray(offsets)
    base = xp.broadcast_to(xp.asarray(qpos0, offsets.dtype), offsets.shape[:-1] + (qpos0.shape[-1],))
    half = offsets[..., 2] / 2
    quat = xp.stack([xp.cos(half), 0 * half, 0 * half, xp.sin(half)], -1)  # the keyframe's torso is upright, yaw 0
    xy = base[..., :2] + offsets[..., :2]
    return xp.concatenate([xy, base[..., 2:3], quat, base[..., 7:]], -1)


# --------------------------------------------------------------------------- MJX


@jax.tree_util.register_dataclass
@dataclasses.dataclass(frozen=True)
class Ground:
    """What a rough MJX rollout needs besides the model: the block table and the geom ids it moves.

    ``table`` is None on flat ground or a height field (nothing moves).
    """

    table: terrain_mod.BlockTable | None
    colliders: jax.Array
    proxies: jax.Array
    data0: object = None  # MJX Data to start from, made from the MjModel (MuJoCo Warp's must be); None: made in the trace


def warp_available() -> bool:
    """Whether MJX's MuJoCo Warp implementation can be used here (the ``warp-lang`` package imports)."""
    return mjx.warp.warp is not None and mjx.warp.mujoco_warp is not None


# How MJX's Warp binding runs a step's kernels on a GPU (warp.JaxCallableGraphMode), a speed knob that does
# not change the physics: "warp" (MJX's default on a GPU: Warp captures a CUDA graph and replays it while the
# step's buffers keep their addresses, up to 32 graphs a callable), "warp_staged" / "warp_staged_ex" (one
# graph on staging buffers, the step's arrays copied in and out inside / outside it), "jax" (the kernels
# launched on XLA's stream, where XLA's command buffers may capture them with the loop around them; MJX's
# choice on a CPU), "none" (plain launches). Chosen by MJX_HEXAPOD_WARP_GRAPH; unset: MJX's choice. On a CPU
# Warp takes "jax" and "none" only (the others fail at the first call: "not supported for JAX CPU FFI calls");
# on a GPU "jax" fails at the first call (an H200: CUDA_ERROR_NOT_SUPPORTED creating a child graph node, as
# MJX's own test notes; docs/performance.md, "Warp's CUDA graph modes").
WARP_GRAPH_MODES = ("warp", "warp_staged", "warp_staged_ex", "jax", "none")


def warp_graph_mode():
    """``MJX_HEXAPOD_WARP_GRAPH`` as a ``warp.JaxCallableGraphMode`` (None where unset: MJX's choice)."""
    name = os.environ.get("MJX_HEXAPOD_WARP_GRAPH", "")
    if not name:
        return None
    if name not in WARP_GRAPH_MODES:
        raise ConfigError(f"MJX_HEXAPOD_WARP_GRAPH={name!r}: allowed {', '.join(WARP_GRAPH_MODES)} (or unset)")
    return getattr(mjx.warp.warp.JaxCallableGraphMode, name.upper())


def put_model(model: mujoco.MjModel, impl: str = "jax"):
    """The MJX copy of ``model`` in implementation ``impl`` (``control.mjx_impl``: "jax" or "warp"), on this
    process's first device (``put_model``'s default, ``jax.devices()[0]``, is process 0's where several
    processes run); on Warp with the CUDA graph mode :func:`warp_graph_mode` names."""
    if impl == "warp" and not warp_available():
        raise ConfigError("control.mjx_impl='warp' needs the warp-lang package (pip install 'mjx_hexapod[warp]'); "
                          "allowed without it: 'jax'")
    graph = {"graph_mode": warp_graph_mode()} if impl == "warp" else {}
    with contextlib.redirect_stdout(io.StringIO()):  # Warp prints its banner on first use
        mx = mjx.put_model(model, device=jax.local_devices()[0], impl=impl, **graph)
    if impl == "warp":
        if os.environ.get("MJX_HEXAPOD_WARP_PRELOAD", "1") != "0":
            preload_warp()
        # MuJoCo Warp prints "solver iterations limit reached" from the device at every step that used all of
        # them (most steps at 4 iterations), as neither the JAX implementation nor native MuJoCo does; its
        # warnings of dropped contacts or constraint rows stay on.
        overflow = mjx.warp.mujoco_warp.OverflowType
        quiet = mx.opt._impl.warn_overflow & ~int(overflow.ITERATIONS | overflow.LS_ITERATIONS)
        mx = mx.replace(opt=mx.opt.replace(_impl=mx.opt._impl.replace(warn_overflow=quiet)))
    return mx


# The MuJoCo Warp modules a physics step of this robot loads, kernels MuJoCo Warp makes per model aside
# (modules named "..._locals__...", made while MJX captures the step): MJX's Warp binding, kinematics,
# passive forces, sensors, forward dynamics, the implicit integrator's derivatives, constraints, the solver
# and its support. Warp compiles a module when one of its kernels first runs, one module after another:
# in a paper-shaped run's fresh process on one H200 these nine took 89.9 of the 124.6 s spent loading
# Warp modules; loaded at once, 21.7 s (docs/performance.md, "Warp's kernels compiled at once"). A module
# missing here is still compiled when first used; tests/test_warp.py checks that a rollout loads no other
# module of MuJoCo Warp's own.
WARP_STEP_MODULES = ("mujoco.mjx.warp.ffi",) + tuple(
    "mujoco.mjx.third_party.mujoco_warp._src." + m
    for m in ("smooth", "passive", "sensor", "forward", "derivative", "constraint", "solver", "support"))


def use_warp_kernel_cache(folder: str) -> None:
    """MuJoCo Warp's compiled kernels kept in ``folder`` (``pipeline.enable_compilation_cache``: its
    ``warp/``), unless ``WARP_CACHE_PATH`` names Warp's own, Warp is not installed, or it started before
    (then it keeps the folder it chose, by default ``~/.cache/warp``)."""
    if not warp_available() or "WARP_CACHE_PATH" in os.environ:
        return
    from warp._src import context as warp_context

    if warp_context.runtime is None:  # read by warp.init(), which makes the folder
        mjx.warp.warp.config.kernel_cache_dir = folder


WARP_PRELOADED: dict = {}  # Warp device name -> seconds its preload took (this process)
_WARP_PRELOAD_LOCK = threading.Lock()


def preload_warp(workers: int | None = None) -> float:
    """Compile (or read from Warp's kernel cache: a run's is the ``warp/`` of its compilation cache folder,
    :func:`mjx_hexapod.pipeline.enable_compilation_cache`) and load :data:`WARP_STEP_MODULES`
    on the Warp device of each local JAX device, ``workers`` modules at once (default: one a CPU core, at
    most one a module), once a process and device; the seconds it took (0.0 where done before).
    :func:`put_model` calls it for ``impl="warp"`` unless ``MJX_HEXAPOD_WARP_PRELOAD=0`` (then each module
    is compiled when its first kernel runs, one after another)."""
    wp = mjx.warp.warp
    with _WARP_PRELOAD_LOCK:
        devices = {str(w): w for w in map(wp.device_from_jax, jax.local_devices())}  # CPU devices: one Warp "cpu"
        todo = [d for name, d in devices.items() if name not in WARP_PRELOADED]
        if not todo:
            return 0.0
        workers = min(os.cpu_count() or 1, len(WARP_STEP_MODULES)) if workers is None else workers
        if workers < 1:
            raise ConfigError(f"preload_warp: workers must be 1 or more, not {workers}")
        t0 = time.time()
        modules = []
        for name in WARP_STEP_MODULES:  # imported first: a Warp module holds the kernels its Python module defined
            importlib.import_module(name)
            modules.append(wp.get_module(name))
        wp.force_load(device=todo, modules=modules, max_workers=workers)
        seconds = time.time() - t0
        for d in todo:
            WARP_PRELOADED[str(d)] = round(seconds, 3)
        return seconds


def ground_for(model: mujoco.MjModel, table: terrain_mod.BlockTable | None, impl: str = "jax") -> Ground:
    ids = lambda names: jnp.asarray([mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, n) for n in names], jnp.int32)
    data0 = None
    if impl == "warp":
        # one world's data with room for every contact and constraint row the JAX implementation allots
        # (all that can occur): Warp's defaults (64 rows a world) would drop rows of a robot on its belly.
        # Warp keeps the contacts of all worlds in one buffer: rollout_mjx sizes it for the worlds of a call.
        like = mjx.make_data(model, impl="jax")._impl
        with contextlib.redirect_stdout(io.StringIO()):
            data0 = mjx.make_data(model, device=jax.local_devices()[0], impl="warp",
                                  naconmax=int(like.ncon), njmax=max(64, int(like.nefc)))
    return Ground(table, ids(constants.COLLIDERS), ids(constants.PROXY_GEOMS) if table is not None else ids(()),
                  data0)


def _place_proxies(mx, ground: Ground, d, config: Config):
    """The model and data of the next physics step with each proxy on the block under its collider."""
    pos, quat, half = terrain_mod.window_blocks(ground.table, d.geom_xpos[ground.colliders, :2], config)
    p = ground.proxies
    mx = mx.replace(geom_pos=mx.geom_pos.at[p].set(pos), geom_quat=mx.geom_quat.at[p].set(quat),
                    geom_size=mx.geom_size.at[p].set(half))
    if mx.impl == mjx.Impl.WARP:
        # MuJoCo Warp places a geom of the world body once, in make_data, and never again (its kinematics
        # skips them): the proxies' world poses go into the data here. Its broadphase culls pairs by each
        # geom's bounding sphere and box, which the model computed for the proxies' placeholder size.
        # (The JAX implementation computes the poses from geom_pos and reads neither bound for these
        # pairs: its programs stay as they were.)
        mx = mx.replace(geom_rbound=mx.geom_rbound.at[p].set(jnp.linalg.norm(half, axis=-1)),
                        geom_aabb=mx.geom_aabb.at[p].set(jnp.stack([jnp.zeros_like(half), half], 1)))
        mat = jax.vmap(mjx_math.quat_to_mat)(quat)
        d = d.replace(geom_xpos=d.geom_xpos.at[p].set(pos), geom_xmat=d.geom_xmat.at[p].set(mat))
    return mx, d


def batched_from_start(tree, like):
    """``tree`` with ``+0`` taken from ``like`` (the rollout's start state) subtracted from each array leaf, so that
    under ``vmap``, where ``like`` is batched, every leaf is batched; for a finite ``like`` the values are the
    same bit for bit (``x - (+0)`` is ``x``, signed zeros and infinities included; booleans are or-ed with false).

    Given as a scan's initial carry, it lets vmap's scan rule settle which carries are batched in its first pass
    over the body. With a carry partly unbatched at the start (the model's constant data fields, the statistics'
    zeros), the rule batches the body once, finds more of the carry batched, and batches it again. For the
    rollout's two nested scans that second pass was about a third of tracing a runs-vmapped evaluation on the
    JAX implementation (docs/performance.md, "Target 5 on Warp: where a repeat's tracing goes, and a lever for
    the JAX implementation's tracing"; ``docs/data/cpu-trace/trace_time.py``)."""
    zero = jnp.abs(jnp.ravel(like)[0]) * 0  # +0, batched wherever ``like`` is

    def mark(x):
        if not hasattr(x, "dtype"):
            return x
        return x | (zero != 0) if x.dtype == jnp.bool_ else x - zero.astype(x.dtype)
    return jax.tree.map(mark, tree)


def _mjx_rollout_one(mx, ground: Ground, chromosome: Chromosome, qpos0, config: Config, record_qpos: bool):
    settle, rec = config.settle_steps, config.control.record_every
    data = (mjx.make_data(mx) if ground.data0 is None else ground.data0).replace(qpos=qpos0)
    window = ground.table is not None
    if window:
        data = mjx.kinematics(mx, data)  # collider positions for the first placement

    def physics_step(carry, step):
        d, vmax, zmax, vzmax, bad = carry
        m, d = _place_proxies(mx, ground, d, config) if window else (mx, d)
        d = d.replace(ctrl=joint_targets(chromosome, step, config))
        d = mjx.step(m, d)
        speed = jnp.max(jnp.abs(d.qvel))
        bad = bad | ~jnp.isfinite(speed) | jnp.any(~jnp.isfinite(d.qpos))
        walking = step >= settle
        vmax = jnp.where(walking, jnp.maximum(vmax, jnp.where(jnp.isfinite(speed), speed, jnp.inf)), vmax)
        zmax = jnp.where(walking, jnp.maximum(zmax, d.qpos[2]), zmax)
        vzmax = jnp.where(walking, jnp.maximum(vzmax, jnp.abs(d.qvel[2])), vzmax)
        return (d, vmax, zmax, vzmax, bad), None

    def frame(d):
        out = (d.qpos[:3], d.qpos[3:7], d.sensordata.reshape(constants.N_LEGS, 3))
        return out + ((d.qpos,) if record_qpos else ())

    zero = jnp.float32(0.0)
    carry = (data, zero, jnp.float32(-jnp.inf), zero, jnp.bool_(False))
    if ground.data0 is None:  # the JAX implementation (Warp's shared contact buffer must stay unbatched): the
        carry = batched_from_start(carry, qpos0)  # outer scan's carry batched from its start, so the inner's too
    # The settling runs as whole segments of ``rec`` steps where it can (``settle`` a multiple of
    # ``rec``, as in every preset), in the same scan as the walk: the program then holds one copy of
    # ``mjx.step``, not two (a scan for the settling and another for the walk trace it twice: twice
    # the program to compile and to read back from the cache). The same steps either way; the
    # frames of the settling segments but its last are dropped. A remainder of the settling, if
    # any, runs in a scan of its own before them.
    lead = settle % rec
    if lead:
        carry, _ = jax.lax.scan(physics_step, carry, jnp.arange(lead))
    first_step = lead + jnp.arange(rec)

    def segment(carry, j):
        carry, _ = jax.lax.scan(physics_step, carry, first_step + j * rec)
        return carry, frame(carry[0])

    settling = settle // rec  # segments before the walk's first frame (frame 0 ends the last of them)
    (d, vmax, zmax, vzmax, bad), frames = jax.lax.scan(segment, carry, jnp.arange(settling + n_frames(config) - 1))
    if settling:
        fields = [fs[settling - 1:] for fs in frames]
    else:  # no settling: frame 0 is the start itself, its foot sensors (site positions) from its kinematics
        start = data if window else mjx.kinematics(mx, data)  # the window's placement computed it already
        f0 = frame(start.replace(sensordata=start.site_xpos[mx.sensor_objid].reshape(-1)))
        fields = [jnp.concatenate([a[None], fs], 0) for a, fs in zip(f0, frames)]
    yaw = 2 * jnp.arctan2(qpos0[6], qpos0[3])
    return Trajectory(fields[0], fields[1], fields[2], vmax, zmax, vzmax, bad, yaw,
                      fields[3] if record_qpos else None)


def rollout_mjx(mx, ground: Ground, chromosomes: Chromosome, qpos: jax.Array, config: Config,
                record_qpos: bool = False) -> Trajectory:
    """MJX rollouts of a flat batch ``chromosomes[B]`` from start states ``qpos[B, nq]``; traceable.

    The model and the ground are arguments, so callers under ``jit`` pass them
    in as arrays and the compiled program is shared by every terrain seed.
    """
    warp = ground.data0 is not None
    if warp:
        ground = dataclasses.replace(ground, data0=_warp_data_for(ground.data0, _worlds(qpos)))
    with WARP_TRACE_LOCK if warp else contextlib.nullcontext(), matmul_precision(config):
        return jax.vmap(lambda c, q: _mjx_rollout_one(mx, ground, c, q, config, record_qpos))(chromosomes, qpos)


# MuJoCo Warp's JAX binding (warp 1.20.1, ``warp/_src/jax/ffi.py``, ``FfiCallable.__call__``) numbers each
# traced call from a counter it reads and increments unlocked, and keys the call's static inputs by that
# number: two threads tracing Warp rollouts at once (the pipeline's prefetch) could take one number for two
# calls. Every Warp call of this package is traced inside ``rollout_mjx``, which holds this lock meanwhile.
WARP_TRACE_LOCK = threading.RLock()


def _worlds(qpos) -> int:
    """How many rollouts a call of ``rollout_mjx`` on ``qpos[B, nq]`` runs at once: B, times the size of
    every ``vmap`` it is traced under (the pipeline maps its runs over it, the report its terrains), mapped
    over ``qpos`` or not (MJX's Warp binding broadcasts the data to each)."""
    n = qpos.shape[0]
    try:
        from jax._src import core  # the one way to see the enclosing vmaps (JAX's trace stack)
        from jax._src.interpreters import batching

        trace = core.trace_ctx.trace
        while trace is not None:
            if isinstance(trace, batching.BatchTrace):
                n *= trace.axis_data.size
            trace = getattr(trace, "parent_trace", None)
    except (ImportError, AttributeError) as err:  # another JAX's internals: Warp's overflow warnings will say so
        warnings.warn(f"cannot count the vmaps around this rollout ({err!r}); MuJoCo Warp's contact buffer is "
                      f"sized for {n} worlds", RuntimeWarning, stacklevel=2)
    return int(n)


def _warp_data_for(one_world, worlds: int):
    """MuJoCo Warp start data whose contact buffer (shared by all worlds of a call) has one world's room
    ``worlds`` times over."""
    impl = one_world._impl
    per_world = impl.naconmax
    fields = {f.name: jnp.tile(getattr(impl, f.name), (worlds,) + (1,) * (getattr(impl, f.name).ndim - 1))
              for f in dataclasses.fields(impl) if f.name.startswith("contact__")}
    return one_world.replace(_impl=impl.replace(naconmax=per_world * worlds, naccdmax=impl.naccdmax * worlds,
                                                **fields))


def matmul_precision(config: Config):
    """The context that gives the matrix products traced inside it (the whole of ``mjx.step``)
    ``control.matmul_precision``: a trace-time setting, so wrap the tracing (a jitted function's body)."""
    p = config.control.matmul_precision
    return contextlib.nullcontext() if p == "default" else jax.default_matmul_precision(p)


# ------------------------------------------------------------------------ native

_STATE = mujoco.mjtState.mjSTATE_FULLPHYSICS


def native_threads(config: Config = DEFAULT) -> int:
    n = config.experiment.native_threads
    return n if n > 0 else (os.cpu_count() or 1)


_schedule = jax.jit(control_schedule, static_argnums=1)


def rollout_native(model: mujoco.MjModel, datas, chromosomes: Chromosome, qpos: np.ndarray, config: Config,
                   record_qpos: bool = False, chunk: int = 256) -> Trajectory:
    """Native MuJoCo rollouts (``mujoco.rollout`` on a thread pool per ``datas``), same output as MJX.

    ``chromosomes[B]`` flat, start states ``qpos[B, nq]``. Runs in float64;
    returned as float32 numpy arrays. ``chunk`` bounds memory: at most that
    many full state trajectories are held at once.
    """
    flat = jax.tree.map(np.asarray, chromosomes)
    batch = flat.length.shape[0]
    qpos = np.asarray(qpos, np.float64).reshape(batch, -1)
    settle, rec, frames = config.settle_steps, config.control.record_every, n_frames(config)
    idx = settle + rec * np.arange(frames)  # indices into [initial, after step 1, ...]
    nq, nv = model.nq, model.nv
    d0 = mujoco.MjData(model)
    state0 = np.zeros(mujoco.mj_stateSize(model, _STATE))
    mujoco.mj_getState(model, d0, state0, _STATE)
    out = {"pos": np.zeros((batch, frames, 3), np.float32), "quat": np.zeros((batch, frames, 4), np.float32),
           "feet": np.zeros((batch, frames, constants.N_LEGS, 3), np.float32)}
    vmax, zmax, vzmax = (np.zeros(batch, np.float32) for _ in range(3))
    nan = np.zeros(batch, bool)
    qpos_out = np.zeros((batch, frames, nq), np.float32) if record_qpos else None
    for start in range(0, batch, chunk):
        sl = slice(start, min(start + chunk, batch))
        part = jax.tree.map(lambda x: x[sl], flat)
        ctrl = np.asarray(_schedule(Chromosome(jnp.asarray(part.postures), jnp.asarray(part.length)), config),
                          np.float64)
        b = ctrl.shape[0]
        init = np.tile(state0, (b, 1))
        init[:, 1:1 + nq] = qpos[sl]
        state, sensor = mj_rollout.rollout(model, datas[: min(len(datas), b)], init, ctrl)
        traj_q = np.concatenate([qpos[sl][:, None], state[:, :, 1:1 + nq]], 1)
        q = traj_q[:, idx]
        walk_q = state[:, settle:, 1:1 + nq]
        walk_v = state[:, settle:, 1 + nq:1 + nq + nv]
        sens = np.concatenate([_start_sensors(model, d0, qpos[sl]) if settle == 0 else sensor[:, :1], sensor],
                              1)[:, idx]
        # A rollout that MuJoCo reset (bad accelerations) jumps back in time.
        time = state[:, :, 0]
        reset = np.any(np.abs(np.diff(time, axis=1) - model.opt.timestep) > 0.5 * model.opt.timestep, axis=1)
        nan[sl] = ~np.all(np.isfinite(state), axis=(1, 2)) | reset
        v = np.max(np.abs(np.nan_to_num(walk_v, nan=np.inf)), axis=(1, 2))
        vmax[sl] = np.where(reset, np.inf, v)
        zmax[sl] = np.nan_to_num(walk_q[..., 2], nan=np.inf).max(1)
        vzmax[sl] = np.abs(np.nan_to_num(walk_v[..., 2], nan=np.inf)).max(1)
        out["pos"][sl], out["quat"][sl] = q[..., :3], q[..., 3:7]
        out["feet"][sl] = sens.reshape(b, frames, constants.N_LEGS, 3)
        if record_qpos:
            qpos_out[sl] = q
    yaw = (2 * np.arctan2(qpos[:, 6], qpos[:, 3])).astype(np.float32)
    return Trajectory(out["pos"], out["quat"], out["feet"], vmax, zmax, vzmax, nan, yaw, qpos_out)


def _start_sensors(model: mujoco.MjModel, data, qpos: np.ndarray) -> np.ndarray:
    """``[B, 1, nsensordata]``: the foot sensors (frame positions of sites) at the start states, before any
    step (frame 0 of a rollout with no settling; MuJoCo's rollout gives the sensors after each step)."""
    out = np.zeros((qpos.shape[0], 1, model.nsensordata))
    for i, q in enumerate(qpos):
        data.qpos[:] = q
        mujoco.mj_kinematics(model, data)
        out[i, 0] = data.site_xpos[model.sensor_objid].reshape(-1)
    return out


def make_datas(model: mujoco.MjModel, config: Config = DEFAULT) -> list:
    """One ``MjData`` per native thread."""
    return [mujoco.MjData(model) for _ in range(native_threads(config))]
