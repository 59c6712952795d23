"""Rollouts on both backends: the tripod walks, MJX agrees with native MuJoCo, batching leaves fitness alone."""

import json
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import mjx_hexapod as mh
from mjx_hexapod import genome
from mjx_hexapod.config import override
from mjx_hexapod.operators import init_population
from mjx_hexapod.task import HexapodTask

DATA = Path(__file__).parent / "data"


def evolved_gaits():
    d = json.loads((DATA / "evolved_gaits.json").read_text())
    return mh.Chromosome(jnp.asarray(d["postures"], jnp.float32), jnp.asarray(d["length"], jnp.int32))


def test_tripod_walks_forward_on_flat_ground():
    f = mh.evaluate(mh.tripod_gait(), "flat", 0, "native")
    assert not f.failed and f.distance / 2 > 0.4  # metres in the 4 s episode
    assert f.heading > 0.8 and f.posture > 0.9


def test_tripod_makes_progress_on_rough_ground():
    task = HexapodTask("rough", 0, mh.DEFAULT, "native")
    traj, per = task.trajectories(genome.stack([mh.tripod_gait()]), samples=1)
    forward = float(traj.body_pos[0, 0, -1, 0] - traj.body_pos[0, 0, 0, 0])
    assert not bool(per.failed[0, 0]) and forward > 0.3


def test_targets_are_clipped_to_table_one(short_config):
    wild = mh.Chromosome(np.full((6, 18), 3.0, np.float32), np.asarray(3, np.int32))
    sched = np.asarray(genome.control_schedule(wild, short_config))
    lo, hi = mh.kinematics.joint_limits()
    assert np.all(sched >= lo - 1e-6) and np.all(sched <= hi + 1e-6)


def test_padding_never_reaches_the_controls(short_config):
    g = mh.tripod_gait(short_config)
    junk = mh.Chromosome(g.postures.at[4:].set(99.0), g.length)
    np.testing.assert_array_equal(np.asarray(genome.control_schedule(g, short_config)),
                                  np.asarray(genome.control_schedule(junk, short_config)))


def test_cycle_timing_gives_every_length_the_same_period(short_config):
    cfg = override(short_config, {"control.timing": "cycle", "control.cycle_period": 0.6})
    for n in (3, 4, 6):
        steps = int(genome.posture_steps(jnp.asarray(n), cfg))
        assert abs(steps * n * cfg.control.timestep - 0.6) <= cfg.control.timestep * n / 2
    assert int(genome.posture_steps(jnp.asarray(3), short_config)) == short_config.steps_per_posture


def test_start_ramp_blends_the_walk_in_from_the_initial_posture(short_config):
    """control.start_ramp: the targets stand at the initial posture while settling, move
    init + w (target - init) with w = (i + 1) dt / start_ramp at walking step i, and are the unramped
    targets once the ramp is over; 0 (the default) is the schedule as it was."""
    g = mh.tripod_gait(short_config)
    ramp_s = 0.1
    cfg = override(short_config, {"control.start_ramp": ramp_s})
    plain = np.asarray(genome.control_schedule(g, short_config))
    ramped = np.asarray(genome.control_schedule(g, cfg))
    init = mh.kinematics.initial_posture(short_config)
    settle, dt = short_config.settle_steps, short_config.control.timestep
    n = round(ramp_s / dt)
    np.testing.assert_array_equal(ramped[:settle], plain[:settle])
    for i in (0, 3, n - 2):
        w = (i + 1) / n
        np.testing.assert_allclose(ramped[settle + i], init + w * (plain[settle + i] - init), atol=1e-6)
    np.testing.assert_allclose(ramped[settle + n - 1:], plain[settle + n - 1:], atol=1e-6)
    assert np.abs(ramped[settle] - plain[settle]).max() > 1e-3  # the blend did something
    with pytest.raises(mh.ConfigError, match="control.start_ramp"):
        override(short_config, {"control.start_ramp": -0.1})


@pytest.mark.parametrize("terrain", ["flat", "rough"])
def test_mjx_matches_native_and_other_seeds_reuse_the_program(terrain, parity_config):
    """Same model, same controls, converged solver: float32 MJX (window terrain) vs float64 native (all blocks).

    After 0.7 s the torso agrees to 0.1 mm on flat ground. On the blocks the two find the same contacts at
    the same points (checked frame by frame: pairs, depths and positions agree to 0.01 mm), but the tripod
    stands on two block edges at once and the float32 and float64 solves of that stiff problem part by
    0.8 mm of torso (seed 0, measured 2026-12-15; the window and MJX's all-blocks collision give the same
    0.8 mm). A task on another terrain seed of the same size runs through the same compiled program
    (the model is an argument, not a constant)."""
    batch = genome.stack([mh.tripod_gait(parity_config), mh.tripod_gait(parity_config, swing_deg=10.0)])
    traces = []

    def run(task, c):
        traces.append(1)
        return task.trajectories(c, samples=1)

    f = jax.jit(run)
    ref, _ = HexapodTask(terrain, 0, parity_config, "native").trajectories(batch, samples=1)
    got, _ = f(HexapodTask(terrain, 0, parity_config, "mjx"), batch)
    tol = 1.0 if terrain == "flat" else 10.0  # rough: 1 mm of torso, 5 mm of foot, 0.01 of quaternion
    np.testing.assert_allclose(np.asarray(got.body_pos), np.asarray(ref.body_pos), atol=1e-4 * tol)
    np.testing.assert_allclose(np.asarray(got.feet), np.asarray(ref.feet), atol=5e-4 * tol)
    np.testing.assert_allclose(np.asarray(got.body_quat), np.asarray(ref.body_quat), atol=1e-3 * tol)
    if terrain == "rough":
        other, _ = f(HexapodTask(terrain, 7, parity_config, "mjx"), batch)
        ref7, _ = HexapodTask(terrain, 7, parity_config, "native").trajectories(batch, samples=1)
        np.testing.assert_allclose(np.asarray(other.body_pos), np.asarray(ref7.body_pos), atol=1e-4)
        assert not np.allclose(np.asarray(other.body_pos), np.asarray(got.body_pos), atol=1e-3)
    assert len(traces) == 1


@pytest.mark.parametrize("settle", [0.175, 0.0])
def test_the_settling_shares_the_walks_scan_and_its_frames_match_native(settle):
    """The MJX rollout runs the settling as segments of the walk's scan, so its program holds one copy of
    ``mjx.step`` where the settling is whole segments (every preset; two copies before 2026-12-23) and
    two where a remainder runs alone: counted as the lowered program's while loops, two scans (segments,
    steps) and the step's own per copy. Either way the frames are those of native MuJoCo's own indexing
    (frame k after step settle + k * record_every; with no settling, frame 0 the start), here with a
    remainder (35 steps of settling, segments of 10) and with none: torso to 0.1 mm on flat ground. With
    no settling frame 0's feet are the start's own on both backends (before 2026-12-23: zeros on MJX,
    native MuJoCo's first step's), checked against the keyframe's foot sites."""
    from conftest import short
    from mjx_hexapod import rollout as rollout_mod

    config = short(episode=0.3, settle=settle, solver_iterations=10, ls_iterations=10)
    assert (config.settle_steps, config.settle_steps % config.control.record_every) == \
        ((35, 5) if settle else (0, 0))
    batch = genome.stack([mh.tripod_gait(config), mh.tripod_gait(config, swing_deg=10.0)])
    loops = lambda f, *a: jax.jit(f).lower(*a).as_text().count("stablehlo.while")
    task = HexapodTask("flat", 0, config, "mjx")
    offsets = jnp.zeros((2, 3))
    data = rollout_mod.mjx.make_data(task.mx)
    per_step = loops(rollout_mod.mjx.step, task.mx, data)
    assert per_step >= 1
    assert loops(lambda t, c: t.rollout(c, offsets), task, batch) == (3 + 2 * per_step if settle else 2 + per_step)
    whole = HexapodTask("flat", 0, short(episode=0.3, settle=0.2, solver_iterations=10, ls_iterations=10), "mjx")
    assert loops(lambda t, c: t.rollout(c, offsets), whole, batch) == 2 + per_step  # 40 steps: 4 segments
    got, _ = task.trajectories(batch, samples=1)
    ref, _ = HexapodTask("flat", 0, config, "native").trajectories(batch, samples=1)
    assert got.body_pos.shape == ref.body_pos.shape and got.body_pos.shape[-2:] == (rollout_mod.n_frames(config), 3)
    np.testing.assert_allclose(np.asarray(got.body_pos), np.asarray(ref.body_pos), atol=1e-4)
    np.testing.assert_allclose(np.asarray(got.feet), np.asarray(ref.feet), atol=5e-4)
    if not settle:  # feet: [..., frames, legs, 3]; both gaits start from the keyframe
        import mujoco

        model = HexapodTask("flat", 0, config, "native").model
        data = mujoco.MjData(model)
        mujoco.mj_resetDataKeyframe(model, data, 0)
        mujoco.mj_kinematics(model, data)
        feet0 = data.site_xpos[model.sensor_objid]
        for feet in (got.feet, ref.feet):
            np.testing.assert_allclose(np.asarray(feet)[..., 0, :, :].reshape(-1, 6, 3),
                                       np.broadcast_to(feet0, (2, 6, 3)), atol=1e-6)


def test_every_matrix_product_of_the_mjx_step_takes_the_configured_precision():
    """``control.matmul_precision`` reaches every ``dot_general`` of the lowered MJX rollout (the whole of
    ``mjx.step``: smooth dynamics, collision, constraint solver): JAX's DEFAULT, which on NVIDIA GPUs
    since Ampere lets float32 products run on TF32 tensor cores, or HIGHEST ('float32'). A bad name is a
    ConfigError naming the field."""
    import re

    from conftest import short
    from mjx_hexapod.config import ConfigError

    seen = {}
    for name, level in (("default", "DEFAULT"), ("float32", "HIGHEST")):
        config = override(short(episode=0.1, settle=0.0), {"control.matmul_precision": name})
        task = HexapodTask("rough", 0, config, "mjx")
        text = jax.jit(lambda t, c: t.rollout(c, jnp.zeros((1, 3)))).lower(
            task, genome.stack([mh.tripod_gait(config)])).as_text()
        dots = re.findall(r"stablehlo\.dot_general.*", text)
        levels = [m.group(1) if m else None for m in (re.search(r"precision = \[(\w+), \1\]", d) for d in dots)]
        assert len(dots) > 20 and set(levels) == {level}, (name, len(dots), set(levels))
        seen[name] = len(dots)
    assert seen["default"] == seen["float32"]  # the same program but for the precision
    with pytest.raises(ConfigError, match="control.matmul_precision"):
        override(short(), {"control.matmul_precision": "tf32"})


def test_a_config_saved_before_matmul_precision_reads_back_as_the_precision_it_ran_with():
    """The default is full float32 since 2026-12-23; a run saved before (no such field: JAX's default, TF32
    on the GPU study's cards) reads back as 'default', so a resumed or re-simulated run keeps its physics."""
    from mjx_hexapod.config import DEFAULT, from_dict

    assert DEFAULT.control.matmul_precision == "float32"
    saved = DEFAULT.to_dict()
    assert from_dict(saved).control.matmul_precision == "float32"  # a run saved since: as saved
    del saved["control"]["matmul_precision"]
    assert from_dict(saved).control.matmul_precision == "default"
    kept = json.loads((Path(__file__).parents[1] / "docs/data/gpu-study-full/default/config.json").read_text())
    assert "matmul_precision" not in kept["config"]["control"]
    assert from_dict(kept["config"]).control.matmul_precision == "default"


@pytest.mark.parametrize("backend", ["native", "mjx"])
def test_batch_of_one_equals_batch_of_n_at_the_default_settings(backend, short_config):
    """The tripod and evolved gaits (tests/data) alone and inside a batch of 6: fitness within 1%.

    Native: bit-identical. MJX vectorises a batch differently from one rollout, so float32 sums round
    differently; at the default (conditioned) physics that stays small (version 0.1's 1-iteration solver
    amplified it to 2.6 cm of torso in 0.7 s and 0.37 m spread over 4 s on the GPU)."""
    cfg = override(short_config, {"control.episode_time": 1.0})
    pop = genome.concatenate([genome.stack([mh.tripod_gait(cfg), mh.tripod_gait(cfg, swing_deg=30.0)]),
                              evolved_gaits()])
    task = HexapodTask("flat", 0, cfg, backend)
    many = np.asarray(task.evaluate(pop).total)
    for i in (0, 2, 4):
        one = np.asarray(task.evaluate(pop[i:i + 1]).total)[0]
        if backend == "native":
            assert one == many[i]
        else:
            assert abs(one - many[i]) <= 0.01 * abs(many[i]), (i, one, many[i])


def test_runs_axis(short_config):
    pop = init_population(jax.random.key(4), short_config)[:6].reshape(2, 3)
    f = mh.evaluate(pop, "flat", 0, "native", short_config)
    assert f.total.shape == (2, 3) and f.diverged.shape == (2, 3)
    flat = mh.evaluate(pop.reshape(6), "flat", 0, "native", short_config)
    np.testing.assert_array_equal(f.total.reshape(6), flat.total)


def test_divergence_is_flagged_not_raised(short_config):
    absurd = override(short_config, {"robot.kp": 1e7, "robot.max_torque": 1e7, "robot.armature": 0.0,
                                     "robot.joint_damping": 0.0, "control.timestep": 0.02})
    pop = init_population(jax.random.key(5), absurd)[:4]
    f = mh.evaluate(pop, "flat", 0, "native", absurd)
    assert np.all(f.failed)
    assert np.all(f.total == absurd.fitness.worst)
    assert np.all(np.isfinite(f.heading))


def test_several_terrains_share_the_packed_programs_calls(short_config):
    """``PackedEvaluator.on_terrains``: the rows of several terrain seeds packed into the same calls of the
    fixed-shape program (each row carrying its own block table) give every field of one call per terrain,
    bit for bit on MJX (so seed 5's rows, run on seed 0's task with seed 5's table, are seed 5's task's);
    natively the same method is one exact call per terrain. 3 gaits in blocks of 2, 2 copies, 2 terrains:
    8 rows in 3 calls of 3 rows instead of 2 calls per terrain."""
    from mjx_hexapod.evaluation import PackedEvaluator

    cfg = override(short_config, {"fitness.samples": 2})
    gaits = genome.stack([mh.tripod_gait(cfg), mh.tripod_gait(cfg, swing_deg=30.0),
                          mh.tripod_gait(cfg, swing_deg=10.0)])
    keys = [jax.random.key(4), jax.random.key(9)]
    for backend in ("mjx", "native"):
        tasks = [HexapodTask("rough", s, cfg, backend) for s in (0, 5)]
        packed = PackedEvaluator(3, 2, cfg)
        together = packed.on_terrains(tasks, gaits, 2, keys)
        programs = packed.evaluate_runs._cache_size()  # (JAX counts a module function's programs process-wide)
        apart = [packed(t, gaits, 2, k) for t, k in zip(tasks, keys)]
        for a, b in zip(together, apart):
            assert a.total.shape == (3, 2)
            for x, y in zip(jax.tree.leaves(a), jax.tree.leaves(b)):
                np.testing.assert_array_equal(x, y)
        assert not np.array_equal(together[0].total, together[1].total)  # the terrains differ
        if backend == "mjx":  # seed 5's rows ran on seed 0's task with seed 5's table, and equal seed 5's own
            assert packed.evaluate_runs._cache_size() == programs  # one program for one terrain and for two
        else:
            with pytest.raises(ValueError, match="table must be None"):
                tasks[0].with_table(HexapodTask("rough", 0, cfg, "mjx").ground.table)


def test_only_tasks_that_differ_in_their_table_share_a_packed_call(short_config):
    """Rows of several terrains go into one call only where the tasks differ in the window's block table
    alone; with MJX's all-blocks collision the terrain is in the model itself, so each task keeps its calls."""
    from mjx_hexapod.evaluation import _same_but_table

    window = [HexapodTask("rough", s, short_config, "mjx") for s in (0, 5)]
    assert _same_but_table(*window) and _same_but_table(window[0], window[0])
    full_cfg = override(short_config, {"terrain.mjx_collision": "all"})
    full = [HexapodTask("rough", s, full_cfg, "mjx") for s in (0, 5)]
    assert full[0].ground.table is None and not _same_but_table(*full)
    assert not _same_but_table(window[0], HexapodTask("rough", 0, override(short_config, {"fitness.samples": 2}), "mjx"))
    with pytest.raises(ValueError, match="needs a table"):
        window[0].with_table(None)


def test_the_scans_carries_are_batched_from_the_start_and_keep_every_value(short_config, monkeypatch):
    """``rollout.batched_from_start`` (the JAX implementation's rollout gives it each scan's initial carry, so
    that vmap's scan rule batches the body once instead of twice): under ``vmap`` every array leaf comes out
    batched, with the values of the leaves it was given bit for bit (signed zeros, infinities, integers and
    booleans included); the rollouts with it equal those without it to the last bit, on rough ground under a
    vmap over runs as the pipeline traces them."""
    from jax._src.interpreters.batching import BatchTracer

    from mjx_hexapod import rollout as rollout_mod

    tree = (jnp.float32(-0.0), jnp.float32(-jnp.inf), jnp.arange(3), jnp.bool_(False), jnp.float32(2.5), 7)
    seen = []

    def mark(q):
        out = rollout_mod.batched_from_start(tree, q)
        seen.append([isinstance(x, BatchTracer) for x in out[:5]] + [out[5] == 7])
        return out[:5]

    got = jax.vmap(mark)(jnp.array([[0.3, -1.0], [-0.2, 4.0]]))
    assert seen == [[True] * 6]
    for g, want in zip(got, tree):
        g = np.asarray(g)
        assert g.shape[0] == 2 and g.dtype == np.asarray(want).dtype
        np.testing.assert_array_equal(g, np.broadcast_to(np.asarray(want), g.shape))
    assert np.all(np.signbit(np.asarray(got[0])))  # -0.0 stays -0.0

    task = HexapodTask("rough", 0, short_config, "mjx")
    batch = genome.stack([mh.tripod_gait(short_config), mh.tripod_gait(short_config, swing_deg=10.0)])
    offsets = jnp.array([[0.0, 0.0, 0.0], [0.01, -0.01, 0.05]])
    qpos = jax.vmap(lambda o: rollout_mod.start_qpos(task.qpos0, o))(offsets)
    runs = jax.tree.map(lambda x: jnp.stack([x, x[::-1]]), (batch, qpos))  # 2 runs of 2 rollouts

    def trajectories():  # a fresh program each time, as the pipeline's runs vmap traces the rollout
        f = jax.jit(jax.vmap(lambda c, q: rollout_mod.rollout_mjx(task.mx, task.ground, c, q, short_config)))
        return jax.tree.map(np.asarray, f(*runs))

    with_it = trajectories()
    monkeypatch.setattr(rollout_mod, "batched_from_start", lambda carry, like: carry)
    without = trajectories()
    for a, b in zip(jax.tree.leaves(with_it), jax.tree.leaves(without)):
        np.testing.assert_array_equal(a, b)
    assert with_it.body_pos.shape[:2] == (2, 2) and not np.any(with_it.nan)
