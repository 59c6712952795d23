"""One frozen config object for a whole run, saved as JSON beside it.

Sections follow the paper: ``robot`` (section II, Table I), ``terrain``
(IV.A), ``control`` (how a chromosome is played), ``fitness`` (Eq. 2, 3),
``mgg`` (Algorithm 1, Table II), ``transfer`` (III.B) and ``experiment``
(what the runner does). Every field is validated by :func:`validate`; a bad
value raises :class:`ConfigError` naming the field, the value and what is
allowed.
"""

from __future__ import annotations

import dataclasses
import json
import math
from typing import Any, Mapping


# control.matmul_precision: the names jax.default_matmul_precision takes ("default": leave JAX's own)
MATMUL_PRECISIONS = ("default", "tensorfloat32", "float32")
MJX_IMPLS = ("jax", "warp", "auto")


class ConfigError(ValueError):
    """A config field (or CLI option) holds a value outside what is allowed."""


def F(default, help: str):
    """A config field with its one-line meaning (shown by ``--help``, unit in brackets)."""
    return dataclasses.field(default=default, metadata={"help": help})


@dataclasses.dataclass(frozen=True)
class RobotConfig:
    """Body and legs (paper section II, Fig. 1-2, Table I). Lengths in m, masses in kg."""

    body_length: float = F(0.30, "torso length along x [m]")
    body_width: float = F(0.16, "torso width along y [m]")
    body_height: float = F(0.04, "torso height [m]")
    body_mass: float = F(1.0, "torso mass [kg]")
    leg_spacing: float = F(0.12, "fore-aft distance between neighbouring leg mounts [m] (equal spacing)")
    l1: float = F(0.04, "coxa length, joint 1 to joint 2 [m]")
    l2: float = F(0.08, "femur length, joint 2 to joint 3 [m]")
    l3: float = F(0.10, "tibia length, joint 3 to the foot centre [m]")
    segment_mass: float = F(0.03, "mass of each leg segment [kg]")
    foot_mass: float = F(0.005, "mass of each foot sphere [kg]")
    foot_radius: float = F(0.012, "foot sphere radius [m]")
    joint_range_deg: tuple = F(((-45.0, 45.0), (0.0, 60.0), (0.0, 60.0)),
                               "Table I ranges of joints 1-3 [deg]: swing, lift, knee")
    initial_deg: tuple = F((0.0, 45.0, 45.0), "Table I initial angles of joints 1-3 [deg]")
    kp: float = F(8.0, "position-servo gain [N m/rad]")
    joint_damping: float = F(0.15, "joint damping [N m s/rad]")
    armature: float = F(0.002, "joint armature (rotor inertia) [kg m^2]")
    max_torque: float = F(1.0, "servo torque limit [N m] (3.0 until 2026-12-22; docs/design.md: \"The default "
                                 "physics: 4 iterations and a third of the torque\")")
    friction: float = F(1.0, "foot sliding friction coefficient on the floor and the blocks (the feet take "
                                 "priority, so values under the ground's 1 apply too)")
    contact_solref: tuple = F((0.02, 1.0), "contact solref (time constant [s], damping ratio); 4 timesteps, "
                                           "see docs/design.md")


@dataclasses.dataclass(frozen=True)
class TerrainConfig:
    """Rough terrain (paper IV.A): blocks 10-20% of the body length in a grid, random yaw."""

    blocks_per_side: int = F(20, "blocks per side of the grid (20 x 20 = 400, the paper)")
    block_size_frac: tuple = F((0.10, 0.20), "block side range as a fraction of robot.body_length")
    block_height: tuple = F((0.03, 0.06), "block height range [m]: 10-20% of the 0.30 m body, the paper's "
                                          "block size (docs/design.md: the terrain sweep)")
    grid_pitch: float = F(0.15, "distance between block centres [m]")
    tiles: int = F(1, "copies of the block grid per side (odd); with 3 the ground repeats, so a robot that walks "
                      "off the 400 blocks meets the same blocks again (the paper returns it to the centre); free on "
                      "MJX, 2.5x slower natively (docs/design.md)")
    representation: str = F("boxes", "'boxes' (exact walls) or 'hfield' (rasterised height field)")
    hfield_cell: float = F(0.01, "height-field cell [m] (representation 'hfield')")
    mjx_collision: str = F("window", "MJX contacts with blocks: 'window' (each foot and belly sphere "
                                     "against the block of its grid cell) or 'all' (every block, capped pairs)")
    max_geom_pairs: int = F(24, "MJX 'all' collision: nearest block pairs kept per step")
    max_contact_points: int = F(32, "MJX 'all' collision: deepest block contacts kept per step")


@dataclasses.dataclass(frozen=True)
class ControlConfig:
    """Physics settings and how a chromosome's cycle of postures becomes joint targets."""

    timestep: float = F(0.005, "physics timestep [s]; one joint target per step")
    solver_iterations: int = F(4, "Newton solver iterations per step (docs/design.md: 1 is chaotic, 2 until "
                                   "2026-12-22)")
    ls_iterations: int = F(4, "line-search iterations per solver iteration (6 until 2026-12-22, 8 until 2026-12-24)")
    matmul_precision: str = F("float32", "precision of the MJX physics' float32 matrix products: 'float32' "
                                         "(full float32 on every device), 'tensorfloat32', or 'default' (JAX's: "
                                         "TensorFloat-32 tensor cores on NVIDIA GPUs since Ampere, float32 on "
                                         "a CPU; what every run saved before 2026-12-23 used); the native "
                                         "backend is float64 whatever it says")
    mjx_impl: str = F("jax", "implementation of the mjx backend: 'jax' (MJX in JAX), 'warp' (MuJoCo Warp "
                             "through MJX, NVIDIA GPUs; needs the warp-lang package: pip install "
                             "'mjx_hexapod[warp]'), or 'auto' (warp where JAX sees a GPU and warp-lang "
                             "imports, jax otherwise; a run folder's config.json holds the one chosen, and the "
                             "study preset's default); docs/performance.md, 'MuJoCo Warp'")
    timing: str = F("posture", "'posture': every posture lasts posture_duration (the cycle grows with n); "
                               "'cycle': the cycle lasts cycle_period whatever n")
    posture_duration: float = F(0.2, "time to reach one posture [s] (timing 'posture')")
    cycle_period: float = F(0.8, "time of one cycle of postures [s] (timing 'cycle')")
    interpolation: str = F("linear", "'linear' (targets move linearly between postures) or 'hold'")
    settle_time: float = F(0.5, "time standing in the initial posture before walking [s]")
    start_ramp: float = F(0.0, "time over which the walk's targets blend in from the initial posture, linearly "
                               "[s] (0: the paper's start, every posture at full amplitude from the first step)")
    episode_time: float = F(4.0, "walking time that is scored [s]")
    record_every: int = F(10, "physics steps between recorded frames (and video frames)")


@dataclasses.dataclass(frozen=True)
class FitnessConfig:
    """Eq. (2) weights (Table II), robust evaluation and failure detection."""

    eta_a: float = F(1.0, "weight of f_a, the direction term (Eq. 2-3)")
    eta_q: float = F(1.0, "weight of f_q, the heading term (Eq. 2)")
    eta_d: float = F(2.0, "weight of f_d, the distance term [1/m] (Eq. 2)")
    worst: float = F(-2.0, "fitness of a failed rollout, below any valid f (f >= -eta_q)")
    samples: int = F(4, "rollouts per evaluation from perturbed starts, averaged (1: the paper's single rollout, "
                         "unperturbed; docs/design.md: why 4)")
    aggregate: str = F("mean", "how samples combine: 'mean' or 'quantile'")
    quantile: float = F(0.25, "the quantile of the samples used when aggregate is 'quantile'")
    start_xy: float = F(0.01, "start position perturbation, uniform in +-start_xy [m] (samples > 1)")
    start_yaw_deg: float = F(5.0, "start yaw perturbation, uniform in +-start_yaw_deg [deg] (samples > 1)")
    start_cells: float = F(1.0, "rough ground: start cell perturbation, uniform in +-start_cells grid pitches")
    max_qvel: float = F(200.0, "a joint or torso faster than this [rad/s, m/s] has diverged")
    max_speed: float = F(0.0, "a rollout faster on average than this [m/s] counts as diverged (0: no cap; "
                              "version 0.1 capped at 0.35, where the fastest real gaits are)")
    launch_margin: float = F(0.12, "a torso higher than standing height + highest block + this [m] was launched")
    launch_speed: float = F(2.5, "a torso rising or falling faster than this [m/s] was launched")
    fall_tilt_deg: float = F(90.0, "a torso tilted further than this from upright in any frame has fallen [deg] "
                                   "(90: upside down, the paper's fall; less counts near-falls as falls)")


@dataclasses.dataclass(frozen=True)
class MGGConfig:
    """Minimal Generation Gap (Algorithm 1) and Table II operator rates."""

    population: int = F(20, "individuals in the population (Table II)")
    offspring: int = F(10, "children per family (Table II)")
    families: int = F(1, "disjoint parent pairs per generation (1 = the paper's MGG)")
    min_postures: int = F(3, "fewest postures in a chromosome (Table II)")
    max_postures: int = F(6, "most postures in a chromosome (Table II)")
    padded_postures: int = F(6, "rows of the padded chromosome array")
    crossover_rate: float = F(1.0, "probability of one-point crossover per child")
    insertion_rate: float = F(0.15, "probability of insertion mutation (Table II)")
    deletion_rate: float = F(0.15, "probability of deletion mutation (Table II)")
    replacement_rate: float = F(0.1, "probability of replacement mutation (Table II)")
    replacement: str = F("exchange", "replacement: 'exchange' two postures or 'resample' one posture")
    insertion_sigma: float = F(0.25, "std of the Gaussian blend weight of insertion, around 0.5")
    angle_rate: float = F(0.0, "probability of the Gaussian angle mutation (not in the paper; 0 = off)")
    angle_sigma_deg: float = F(5.0, "std of the angle mutation [deg]")
    roulette: str = F("proportional", "survivor roulette: 'proportional' to f - roulette_floor (the paper) "
                                      "or 'shifted' (f - min of the family's rest)")
    roulette_floor: float = F(0.0, "roulette 'proportional': weights are max(f - floor, 0) + eps")
    roulette_eps: float = F(1e-3, "added to every roulette weight")
    reevaluate: bool = F(True, "evaluate both parents again beside their children each generation, so no "
                               "survivor keeps a lucky draw (not in the paper: false; costs 2 evaluations a "
                               "family; docs/design.md)")
    accumulate: bool = F(False, "with reevaluate: a parent's fitness is the mean of all its evaluations so far "
                                "(each generation's fresh one added), not the last alone, so a gait that "
                                "survives long is known from many starts (docs/design.md)")


@dataclasses.dataclass(frozen=True)
class TransferConfig:
    """Knowledge transfer (section III.B)."""

    n_transfer: int = F(10, "transferred individuals in the target's initial population")
    knowledge: str = F("paths", "'paths': each leg's foot path (the source's foot positions at its postures) "
                                "and phases; 'vectors': only motion vectors and phase classes (the paper's words); "
                                "'harmonic': each leg's first harmonic (version 0.1)")
    source: str = F("ga", "'ga': the best source gaits; 'tripod': the hand-made tripod as knowledge")
    foot_noise: float = F(0.005, "jitter on the foot targets of repeated sources [m]")
    path_samples: int = F(12, "foot-path samples per cycle in the features")
    phase_tolerance_deg: float = F(45.0, "legs within this phase difference form one group [deg] (Table III)")


@dataclasses.dataclass(frozen=True)
class ExperimentConfig:
    """What the runner does; the preset sets these."""

    seeds: int = F(5, "independent seeds (paired: transfer and scratch share a seed's random population)")
    source_trials: int = F(10, "source-task runs per seed; each seed's best gaits are transferred")
    generations: int = F(1000, "source-task generations")
    target_generations: int = F(1000, "target-task generations")
    block: int = F(50, "generations per compiled block (metrics rows, checkpoints)")
    checkpoint_every: int = F(100, "generations between checkpoints (rounded up to whole blocks)")
    keep_checkpoints: int = F(3, "checkpoints kept")
    backend: str = F("auto", "'auto' (MJX on a GPU, native MuJoCo otherwise), 'mjx' or 'native'")
    terrain_seed: int = F(0, "seed of the target task's rough terrain")
    generalisation_terrains: int = F(5, "unseen rough terrains the best target gaits are tested on")
    threshold_frac: float = F(0.9, "time to threshold: fraction of the scratch runs' mean final best (shifted by worst)")
    fidelity: bool = F(True, "re-evaluate the best gaits: other backend, converged solver, fresh starts, unseen terrains")
    fidelity_starts: int = F(8, "fresh perturbed starts per best gait in the fidelity check")
    fidelity_copies: int = F(8, "perturbed starts (fitness.samples rollouts each) per best gait of the fidelity "
                                "check's same-starts, other-backend and converged looks, the same starts for all "
                                "three (1: one start, as before 2026-12-24)")
    validation_starts: int = F(8, "fresh starts (fitness.samples rollouts each) on which each target run's best "
                                  "gait is chosen among validation_candidates, and as many others on which it is "
                                  "scored (the fitness reported for it); 0: the GA's best and its GA fitness")
    validation_candidates: int = F(5, "best individuals of each final target population (by GA fitness) compared "
                                      "in the validation")
    validation_backend: str = F("native", "simulator of the validation: 'native' (the same numbers on any machine "
                                          "and in any batch) or 'run' (the run's backend; MJX on a GPU gives the "
                                          "same gait from the same start slightly different numbers in different "
                                          "batches)")
    video: bool = F(True, "render MP4 videos of the best source and target gaits")
    native_threads: int = F(0, "threads of the native simulator (0: all cores)")


@dataclasses.dataclass(frozen=True)
class Config:
    robot: RobotConfig = RobotConfig()
    terrain: TerrainConfig = TerrainConfig()
    control: ControlConfig = ControlConfig()
    fitness: FitnessConfig = FitnessConfig()
    mgg: MGGConfig = MGGConfig()
    transfer: TransferConfig = TransferConfig()
    experiment: ExperimentConfig = ExperimentConfig()

    # Derived quantities used across modules -------------------------------
    @property
    def steps_per_posture(self) -> int:
        """Physics steps per posture with timing 'posture' (see :func:`genome.posture_steps` for 'cycle')."""
        return max(1, round(self.control.posture_duration / self.control.timestep))

    @property
    def settle_steps(self) -> int:
        return round(self.control.settle_time / self.control.timestep)

    @property
    def walk_steps(self) -> int:
        r = self.control.record_every
        return r * max(1, round(self.control.episode_time / self.control.timestep / r))

    @property
    def total_steps(self) -> int:
        return self.settle_steps + self.walk_steps

    def replace(self, **sections: Any) -> "Config":
        return dataclasses.replace(self, **sections)

    def to_dict(self) -> dict:
        return dataclasses.asdict(self)

    def to_json(self) -> str:
        return json.dumps(self.to_dict(), indent=2, sort_keys=True)


SECTIONS = {f.name: f.type for f in dataclasses.fields(Config)}
_SECTION_CLASSES = {
    "robot": RobotConfig,
    "terrain": TerrainConfig,
    "control": ControlConfig,
    "fitness": FitnessConfig,
    "mgg": MGGConfig,
    "transfer": TransferConfig,
    "experiment": ExperimentConfig,
}


def tuplify(x: Any) -> Any:
    if isinstance(x, (list, tuple)):
        return tuple(tuplify(v) for v in x)
    return x


def from_dict(d: Mapping[str, Any]) -> Config:
    """Inverse of :meth:`Config.to_dict`; unknown sections or fields are an error. A saved section without a
    field added since (:data:`_SAVED_BEFORE`) gets the value the runs saved before it ran with."""
    kwargs = {}
    for name, values in d.items():
        if name not in _SECTION_CLASSES:
            raise ConfigError(f"unknown config section {name!r}; allowed: {sorted(_SECTION_CLASSES)}")
        cls = _SECTION_CLASSES[name]
        known = {f.name for f in dataclasses.fields(cls)}
        unknown = set(values) - known
        if unknown:
            raise ConfigError(f"unknown field(s) {sorted(unknown)} in section {name!r}")
        values = {**_SAVED_BEFORE.get(name, {}), **values}
        kwargs[name] = cls(**{k: tuplify(v) for k, v in values.items()})
    return validate(Config(**kwargs))


# Fields added after runs were saved without them, with the value those runs ran with (not today's default):
# a saved config read back means the physics it was run with
_SAVED_BEFORE = {"control": {"matmul_precision": "default"}}


def override(config: Config, dotted: Mapping[str, Any]) -> Config:
    """Return ``config`` with ``{"mgg.population": 30, ...}`` applied and validated."""
    d = config.to_dict()
    for key, value in dotted.items():
        section, _, field = key.partition(".")
        if section not in d or field not in d[section]:
            raise ConfigError(f"unknown config field {key!r}")
        d[section][field] = value
    return from_dict(d)


# Fields the source task (flat ground) never reads: runs whose configs differ only in these evolve the same
# source gaits from the same keys (experiments/source.py hides them; a study shares one source among them).
TARGET_ONLY = ("terrain.", "transfer.", "experiment.target_generations", "experiment.terrain_seed",
               "experiment.generalisation_terrains", "experiment.threshold_frac", "experiment.validation_")


def source_differences(a: Config, b: Config) -> dict[str, tuple]:
    """``{"section.field": (a's value, b's value)}`` for the fields outside :data:`TARGET_ONLY` where the two
    configs differ: empty when both evolve the same source task."""
    return _differences(a, b, TARGET_ONLY)


# Fields the target task's scratch runs never read (they start from random individuals of the run's keys):
# runs whose configs differ only in these evolve the same scratch runs (a study shares them as well).
TRANSFER_ONLY = ("transfer.",)


def scratch_differences(a: Config, b: Config) -> dict[str, tuple]:
    """Like :func:`source_differences` outside :data:`TRANSFER_ONLY`: empty when both configs evolve the same
    source task and the same scratch runs of the target task."""
    return _differences(a, b, TRANSFER_ONLY)


def _differences(a: Config, b: Config, free: tuple) -> dict[str, tuple]:
    da, db = a.to_dict(), b.to_dict()
    return {f"{s}.{f}": (da[s][f], db[s][f]) for s in da for f in da[s]
            if not f"{s}.{f}".startswith(free) and da[s][f] != db[s][f]}


def field_types() -> dict[str, type]:
    """``{"section.field": python type}`` for every field (used by the CLI)."""
    out = {}
    for name, cls in _SECTION_CLASSES.items():
        for f in dataclasses.fields(cls):
            out[f"{name}.{f.name}"] = type(f.default)
    return out


def field_help() -> dict[str, str]:
    """``{"section.field": one-line meaning with unit}`` for every field (used by ``--help``)."""
    return {f"{name}.{f.name}": f.metadata.get("help", "")
            for name, cls in _SECTION_CLASSES.items() for f in dataclasses.fields(cls)}


def _check(ok: bool, field: str, value: Any, allowed: str) -> None:
    if not ok:
        raise ConfigError(f"{field}={value!r} is not allowed: {allowed}")


def _is_num(x: Any) -> bool:
    return isinstance(x, (int, float)) and not isinstance(x, bool) and math.isfinite(x)


def _is_int(x: Any) -> bool:
    return isinstance(x, int) and not isinstance(x, bool)


def validate(c: Config) -> Config:
    """Check types, ranges and consistency of every field; return ``c`` unchanged."""
    for name, cls in _SECTION_CLASSES.items():
        sec = getattr(c, name)
        for f in dataclasses.fields(cls):
            v = getattr(sec, f.name)
            want = type(f.default)
            key = f"{name}.{f.name}"
            if want is bool:
                _check(isinstance(v, bool), key, v, "true or false")
            elif want is int:
                _check(_is_int(v), key, v, "an integer")
            elif want is float:
                _check(_is_num(v), key, v, "a finite number")
            elif want is str:
                _check(isinstance(v, str), key, v, "a string")
            elif want is tuple:
                _check(isinstance(v, tuple), key, v, "a list")

    r, t, k, fz, g, tr, e = c.robot, c.terrain, c.control, c.fitness, c.mgg, c.transfer, c.experiment
    for key in ("body_length", "body_width", "body_height", "body_mass", "leg_spacing", "l1", "l2", "l3",
                "segment_mass", "foot_mass", "foot_radius", "kp", "max_torque", "friction"):
        v = getattr(r, key)
        _check(v > 0, f"robot.{key}", v, "> 0")
    for key in ("joint_damping", "armature"):
        _check(getattr(r, key) >= 0, f"robot.{key}", getattr(r, key), ">= 0")
    _check(2 * r.leg_spacing <= r.body_length, "robot.leg_spacing", r.leg_spacing,
           f"<= body_length / 2 = {r.body_length / 2} (the legs must sit on the body)")
    _check(len(r.joint_range_deg) == 3 and all(len(p) == 2 and p[0] < p[1] for p in r.joint_range_deg),
           "robot.joint_range_deg", r.joint_range_deg, "3 pairs (low < high), degrees")
    _check(len(r.initial_deg) == 3 and all(lo <= a <= hi for a, (lo, hi) in zip(r.initial_deg, r.joint_range_deg)),
           "robot.initial_deg", r.initial_deg, "3 angles inside robot.joint_range_deg")
    _check(len(r.contact_solref) == 2 and r.contact_solref[0] > 0 and r.contact_solref[1] > 0,
           "robot.contact_solref", r.contact_solref, "[time constant > 0 s, damping ratio > 0]")

    _check(1 <= t.blocks_per_side <= 60, "terrain.blocks_per_side", t.blocks_per_side, "1..60")
    lo, hi = (t.block_size_frac + (None, None))[:2]
    _check(len(t.block_size_frac) == 2 and 0 < lo <= hi <= 1, "terrain.block_size_frac", t.block_size_frac,
           "[lo, hi] with 0 < lo <= hi <= 1")
    _check(len(t.block_height) == 2 and 0 < t.block_height[0] <= t.block_height[1] <= 0.2,
           "terrain.block_height", t.block_height, "[lo, hi] with 0 < lo <= hi <= 0.2 m")
    _check(t.grid_pitch >= hi * r.body_length * math.sqrt(2), "terrain.grid_pitch", t.grid_pitch,
           f">= {hi * r.body_length * math.sqrt(2):.4f} m (largest block diagonal), so blocks never overlap")
    _check(t.tiles >= 1 and t.tiles % 2 == 1, "terrain.tiles", t.tiles, "an odd number >= 1")
    _check(t.representation in ("boxes", "hfield"), "terrain.representation", t.representation, "'boxes' or 'hfield'")
    _check(0.002 <= t.hfield_cell <= 0.05, "terrain.hfield_cell", t.hfield_cell, "0.002..0.05 m")
    _check(t.mjx_collision in ("window", "all"), "terrain.mjx_collision", t.mjx_collision, "'window' or 'all'")
    if t.mjx_collision == "window" and t.representation == "boxes":
        reach = hi * r.body_length / math.sqrt(2) + max(r.foot_radius, r.body_height / 2)
        _check(t.grid_pitch > 2 * reach, "terrain.grid_pitch", t.grid_pitch,
               f"> {2 * reach:.4f} m with terrain.mjx_collision='window' (a foot or belly sphere can then touch "
               "only the block of its own grid cell); use terrain.mjx_collision='all' for denser grids")
    _check(t.max_geom_pairs >= 6, "terrain.max_geom_pairs", t.max_geom_pairs, ">= 6 (one per foot)")
    _check(t.max_contact_points >= 6, "terrain.max_contact_points", t.max_contact_points, ">= 6")

    _check(1e-4 <= k.timestep <= 0.02, "control.timestep", k.timestep, "1e-4..0.02 s")
    _check(1 <= k.solver_iterations <= 100, "control.solver_iterations", k.solver_iterations, "1..100")
    _check(1 <= k.ls_iterations <= 100, "control.ls_iterations", k.ls_iterations, "1..100")
    _check(k.matmul_precision in MATMUL_PRECISIONS, "control.matmul_precision", k.matmul_precision,
           " or ".join(repr(v) for v in MATMUL_PRECISIONS))
    _check(k.mjx_impl in MJX_IMPLS, "control.mjx_impl", k.mjx_impl, " or ".join(repr(v) for v in MJX_IMPLS))
    _check(k.timing in ("posture", "cycle"), "control.timing", k.timing, "'posture' or 'cycle'")
    _check(k.posture_duration >= k.timestep, "control.posture_duration", k.posture_duration,
           f">= control.timestep ({k.timestep})")
    _check(k.cycle_period >= g.max_postures * k.timestep, "control.cycle_period", k.cycle_period,
           f">= mgg.max_postures * control.timestep ({g.max_postures * k.timestep})")
    _check(k.interpolation in ("linear", "hold"), "control.interpolation", k.interpolation, "'linear' or 'hold'")
    _check(k.settle_time >= 0, "control.settle_time", k.settle_time, ">= 0")
    _check(0 <= k.start_ramp <= k.episode_time, "control.start_ramp", k.start_ramp,
           f"0..control.episode_time ({k.episode_time} s)")
    _check(k.episode_time >= k.timestep * k.record_every, "control.episode_time", k.episode_time,
           ">= one recorded frame")
    _check(1 <= k.record_every <= 1000, "control.record_every", k.record_every, "1..1000")

    for key in ("eta_a", "eta_q", "eta_d"):
        _check(getattr(fz, key) >= 0, f"fitness.{key}", getattr(fz, key), ">= 0")
    _check(fz.worst < -fz.eta_q, "fitness.worst", fz.worst, f"< -fitness.eta_q = {-fz.eta_q} (below any valid f)")
    _check(1 <= fz.samples <= 256, "fitness.samples", fz.samples, "1..256")
    _check(fz.aggregate in ("mean", "quantile"), "fitness.aggregate", fz.aggregate, "'mean' or 'quantile'")
    _check(0.0 <= fz.quantile <= 1.0, "fitness.quantile", fz.quantile, "[0, 1]")
    _check(0.0 <= fz.start_xy <= 0.2, "fitness.start_xy", fz.start_xy, "0..0.2 m")
    _check(0.0 <= fz.start_yaw_deg <= 180.0, "fitness.start_yaw_deg", fz.start_yaw_deg, "0..180 deg")
    _check(0.0 <= fz.start_cells <= t.blocks_per_side / 2, "fitness.start_cells", fz.start_cells,
           f"0..terrain.blocks_per_side / 2 ({t.blocks_per_side / 2})")
    _check(fz.max_qvel > 0, "fitness.max_qvel", fz.max_qvel, "> 0")
    _check(fz.max_speed >= 0, "fitness.max_speed", fz.max_speed, ">= 0 m/s (0: no cap)")
    _check(fz.launch_margin > 0, "fitness.launch_margin", fz.launch_margin, "> 0 m")
    _check(fz.launch_speed > 0, "fitness.launch_speed", fz.launch_speed, "> 0 m/s")
    _check(10.0 <= fz.fall_tilt_deg <= 90.0, "fitness.fall_tilt_deg", fz.fall_tilt_deg, "10..90 deg")

    _check(g.population >= 2, "mgg.population", g.population, ">= 2")
    _check(g.offspring >= 1, "mgg.offspring", g.offspring, ">= 1")
    _check(g.families >= 1 and 2 * g.families <= g.population, "mgg.families", g.families,
           f"1..population/2 = 1..{g.population // 2}")
    _check(1 <= g.min_postures <= g.max_postures <= g.padded_postures, "mgg.min_postures/max_postures",
           (g.min_postures, g.max_postures), f"1 <= min_postures <= max_postures <= padded_postures ({g.padded_postures})")
    _check(2 <= g.padded_postures <= 16, "mgg.padded_postures", g.padded_postures, "2..16")
    for key in ("crossover_rate", "insertion_rate", "deletion_rate", "replacement_rate", "angle_rate"):
        v = getattr(g, key)
        _check(0.0 <= v <= 1.0, f"mgg.{key}", v, "a rate in [0, 1]")
    _check(g.replacement in ("exchange", "resample"), "mgg.replacement", g.replacement, "'exchange' or 'resample'")
    _check(g.insertion_sigma >= 0, "mgg.insertion_sigma", g.insertion_sigma, ">= 0")
    _check(g.angle_sigma_deg >= 0, "mgg.angle_sigma_deg", g.angle_sigma_deg, ">= 0 deg")
    _check(g.roulette in ("proportional", "shifted"), "mgg.roulette", g.roulette, "'proportional' or 'shifted'")
    _check(g.roulette_eps > 0, "mgg.roulette_eps", g.roulette_eps, "> 0")
    _check(g.reevaluate or not g.accumulate, "mgg.accumulate", g.accumulate,
           "false unless mgg.reevaluate is true (only re-evaluated parents have evaluations to add)")

    _check(0 <= tr.n_transfer <= g.population, "transfer.n_transfer", tr.n_transfer, f"0..mgg.population ({g.population})")
    _check(tr.knowledge in ("paths", "vectors", "harmonic"), "transfer.knowledge", tr.knowledge,
           "'paths', 'vectors' or 'harmonic'")
    _check(tr.source in ("ga", "tripod"), "transfer.source", tr.source, "'ga' or 'tripod'")
    _check(tr.foot_noise >= 0, "transfer.foot_noise", tr.foot_noise, ">= 0")
    _check(4 <= tr.path_samples <= 256, "transfer.path_samples", tr.path_samples, "4..256")
    _check(0 < tr.phase_tolerance_deg <= 180, "transfer.phase_tolerance_deg", tr.phase_tolerance_deg, "(0, 180]")

    _check(e.seeds >= 1, "experiment.seeds", e.seeds, ">= 1")
    _check(e.source_trials >= 1, "experiment.source_trials", e.source_trials, ">= 1")
    _check(e.generations >= 1, "experiment.generations", e.generations, ">= 1")
    _check(e.target_generations >= 1, "experiment.target_generations", e.target_generations, ">= 1")
    _check(e.block >= 1, "experiment.block", e.block, ">= 1")
    _check(e.checkpoint_every >= 1, "experiment.checkpoint_every", e.checkpoint_every, ">= 1")
    _check(e.keep_checkpoints >= 1, "experiment.keep_checkpoints", e.keep_checkpoints, ">= 1")
    _check(e.backend in ("auto", "mjx", "native"), "experiment.backend", e.backend, "'auto', 'mjx' or 'native'")
    _check(e.terrain_seed >= 0, "experiment.terrain_seed", e.terrain_seed, ">= 0")
    _check(e.generalisation_terrains >= 0, "experiment.generalisation_terrains", e.generalisation_terrains, ">= 0")
    _check(0 < e.threshold_frac <= 1, "experiment.threshold_frac", e.threshold_frac, "(0, 1]")
    _check(1 <= e.fidelity_starts <= 256, "experiment.fidelity_starts", e.fidelity_starts, "1..256")
    _check(1 <= e.fidelity_copies <= 256, "experiment.fidelity_copies", e.fidelity_copies, "1..256")
    _check(0 <= e.validation_starts <= 256, "experiment.validation_starts", e.validation_starts, "0..256")
    _check(e.validation_backend in ("native", "run"), "experiment.validation_backend", e.validation_backend,
           "'native' or 'run'")
    _check(1 <= e.validation_candidates <= g.population, "experiment.validation_candidates",
           e.validation_candidates, f"1..mgg.population ({g.population})")
    _check(e.native_threads >= 0, "experiment.native_threads", e.native_threads, ">= 0")
    return c


DEFAULT = Config()
