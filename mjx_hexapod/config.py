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


class ConfigError(ValueError):
    """A config field (or CLI option) holds a value outside what is allowed."""


@dataclasses.dataclass(frozen=True)
class RobotConfig:
    """Body and legs (paper section II, Fig. 1-2, Table I). Lengths in m, masses in kg."""

    body_length: float = 0.30
    body_width: float = 0.16
    body_height: float = 0.04
    body_mass: float = 1.0
    # Fore-aft distance between neighbouring leg mounts (legs at equal spacing).
    leg_spacing: float = 0.12
    l1: float = 0.04  # coxa, hip (joint 1) to joint 2
    l2: float = 0.08  # femur, joint 2 to joint 3
    l3: float = 0.10  # tibia, joint 3 to the foot centre
    segment_mass: float = 0.03
    foot_radius: float = 0.012
    # Table I, degrees: joint 1 swing, joint 2 lift, joint 3 knee.
    joint_range_deg: tuple = ((-45.0, 45.0), (0.0, 60.0), (0.0, 60.0))
    initial_deg: tuple = (0.0, 45.0, 45.0)
    kp: float = 8.0  # position-actuator gain, N m / rad
    joint_damping: float = 0.15
    armature: float = 0.002
    max_torque: float = 3.0
    friction: float = 1.0


@dataclasses.dataclass(frozen=True)
class TerrainConfig:
    """Rough terrain (paper IV.A): blocks 10-20% of the body length in a grid, random yaw."""

    blocks_per_side: int = 20  # 20 x 20 = 400 blocks
    block_size_frac: tuple = (0.10, 0.20)  # of robot.body_length
    block_height: tuple = (0.01, 0.025)  # m
    grid_pitch: float = 0.15  # m between block centres
    representation: str = "boxes"  # "boxes" | "hfield"
    hfield_cell: float = 0.01  # m, only for representation="hfield"
    max_geom_pairs: int = 24
    max_contact_points: int = 32


@dataclasses.dataclass(frozen=True)
class ControlConfig:
    """How a chromosome's cycle of postures becomes joint targets."""

    timestep: float = 0.005
    solver_iterations: int = 1
    ls_iterations: int = 4
    posture_duration: float = 0.2  # s a posture is held / interpolated
    interpolation: str = "linear"  # "linear" | "hold"
    settle_time: float = 0.5  # s standing in the initial posture before walking
    episode_time: float = 4.0  # s of walking that is scored
    record_every: int = 10  # physics steps between recorded frames
    max_speed: float = 0.35  # m/s, bound on walking speed; checks the rough area is large enough


@dataclasses.dataclass(frozen=True)
class FitnessConfig:
    """Eq. (2) weights (Table II) and the value given to failed rollouts."""

    eta_a: float = 1.0
    eta_q: float = 1.0
    eta_d: float = 2.0
    worst: float = -2.0  # below any reachable f (f_a >= 0, f_q >= -1, f_d >= 0)
    max_qvel: float = 200.0  # a rollout faster than this (any dof) has diverged


@dataclasses.dataclass(frozen=True)
class MGGConfig:
    """Minimal Generation Gap (Algorithm 1) and Table II operator rates."""

    population: int = 20
    offspring: int = 10
    families: int = 1  # disjoint parent pairs per generation (1 = the paper)
    min_postures: int = 3
    max_postures: int = 6
    padded_postures: int = 6
    crossover_rate: float = 1.0
    insertion_rate: float = 0.15
    deletion_rate: float = 0.15
    replacement_rate: float = 0.1
    replacement: str = "exchange"  # "exchange" | "resample" (see genome.replacement)
    insertion_sigma: float = 0.25  # std of the Gaussian blend weight around 0.5
    roulette_eps: float = 1e-3


@dataclasses.dataclass(frozen=True)
class TransferConfig:
    """Knowledge transfer (section III.B)."""

    n_transfer: int = 10  # transferred individuals in the target's initial population
    foot_noise: float = 0.005  # m, jitter on foot targets of repeated sources
    path_samples: int = 12  # foot-path samples per cycle in the features
    phase_tolerance_deg: float = 45.0  # legs within this phase form one group


@dataclasses.dataclass(frozen=True)
class ExperimentConfig:
    """What the runner does; the preset sets these."""

    seeds: int = 5
    source_trials: int = 10
    generations: int = 1000
    target_generations: int = 1000
    block: int = 50  # generations per compiled block (progress, metrics, checkpoints)
    checkpoint_every: int = 100  # generations; rounded up to whole blocks
    keep_checkpoints: int = 3
    backend: str = "auto"  # "auto" | "mjx" | "native"
    terrain_seed: int = 0
    generalisation_terrains: int = 5
    threshold_frac: float = 0.9  # of the scratch runs' mean final best
    video: bool = True
    native_threads: int = 0  # 0: os.cpu_count()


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
    """Inverse of :meth:`Config.to_dict`; unknown sections or fields are an error."""
    kwargs = {}
    for name, values in d.items():
        if name not in _SECTION_CLASSES:
            raise ConfigError(f"unknown config section {name!r}; allowed: {sorted(_SECTION_CLASSES)}")
        cls = _SECTION_CLASSES[name]
        known = {f.name for f in dataclasses.fields(cls)}
        unknown = set(values) - known
        if unknown:
            raise ConfigError(f"unknown field(s) {sorted(unknown)} in section {name!r}")
        kwargs[name] = cls(**{k: tuplify(v) for k, v in values.items()})
    return validate(Config(**kwargs))


def override(config: Config, dotted: Mapping[str, Any]) -> Config:
    """Return ``config`` with ``{"mgg.population": 30, ...}`` applied and validated."""
    d = config.to_dict()
    for key, value in dotted.items():
        section, _, field = key.partition(".")
        if section not in d or field not in d[section]:
            raise ConfigError(f"unknown config field {key!r}")
        d[section][field] = value
    return from_dict(d)


def field_types() -> dict[str, type]:
    """``{"section.field": python type}`` for every field (used by the CLI)."""
    out = {}
    for name, cls in _SECTION_CLASSES.items():
        for f in dataclasses.fields(cls):
            out[f"{name}.{f.name}"] = type(f.default)
    return out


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
                "segment_mass", "foot_radius", "kp", "max_torque", "friction"):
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

    _check(1 <= t.blocks_per_side <= 60, "terrain.blocks_per_side", t.blocks_per_side, "1..60")
    lo, hi = (t.block_size_frac + (None, None))[:2]
    _check(len(t.block_size_frac) == 2 and 0 < lo <= hi <= 1, "terrain.block_size_frac", t.block_size_frac,
           "[lo, hi] with 0 < lo <= hi <= 1")
    _check(len(t.block_height) == 2 and 0 < t.block_height[0] <= t.block_height[1] <= 0.2,
           "terrain.block_height", t.block_height, "[lo, hi] with 0 < lo <= hi <= 0.2 m")
    _check(t.grid_pitch >= hi * r.body_length * math.sqrt(2), "terrain.grid_pitch", t.grid_pitch,
           f">= {hi * r.body_length * math.sqrt(2):.4f} m (largest block diagonal), so blocks never overlap")
    _check(t.representation in ("boxes", "hfield"), "terrain.representation", t.representation, "'boxes' or 'hfield'")
    _check(0.002 <= t.hfield_cell <= 0.05, "terrain.hfield_cell", t.hfield_cell, "0.002..0.05 m")
    _check(t.max_geom_pairs >= 6, "terrain.max_geom_pairs", t.max_geom_pairs, ">= 6 (one per foot)")
    _check(t.max_contact_points >= 6, "terrain.max_contact_points", t.max_contact_points, ">= 6")

    _check(1e-4 <= k.timestep <= 0.02, "control.timestep", k.timestep, "1e-4..0.02 s")
    _check(1 <= k.solver_iterations <= 100, "control.solver_iterations", k.solver_iterations, "1..100")
    _check(1 <= k.ls_iterations <= 100, "control.ls_iterations", k.ls_iterations, "1..100")
    _check(k.posture_duration >= k.timestep, "control.posture_duration", k.posture_duration,
           f">= control.timestep ({k.timestep})")
    _check(k.interpolation in ("linear", "hold"), "control.interpolation", k.interpolation, "'linear' or 'hold'")
    _check(k.settle_time >= 0, "control.settle_time", k.settle_time, ">= 0")
    _check(k.episode_time >= k.timestep * k.record_every, "control.episode_time", k.episode_time,
           ">= one recorded frame")
    _check(1 <= k.record_every <= 1000, "control.record_every", k.record_every, "1..1000")
    _check(k.max_speed > 0, "control.max_speed", k.max_speed, "> 0")
    half_area = (t.blocks_per_side / 2) * t.grid_pitch
    _check(k.max_speed * k.episode_time <= half_area, "control.episode_time", k.episode_time,
           f"<= {half_area / k.max_speed:.2f} s: at control.max_speed={k.max_speed} m/s the robot must not "
           f"reach the edge of the rough area ({half_area:.2f} m from the centre)")

    for key in ("eta_a", "eta_q", "eta_d"):
        _check(getattr(fz, key) >= 0, f"fitness.{key}", getattr(fz, key), ">= 0")
    _check(fz.worst < -fz.eta_q, "fitness.worst", fz.worst, f"< -fitness.eta_q = {-fz.eta_q} (below any valid f)")
    _check(fz.max_qvel > 0, "fitness.max_qvel", fz.max_qvel, "> 0")

    _check(g.population >= 2, "mgg.population", g.population, ">= 2")
    _check(g.offspring >= 1, "mgg.offspring", g.offspring, ">= 1")
    _check(g.families >= 1 and 2 * g.families <= g.population, "mgg.families", g.families,
           f"1..population/2 = 1..{g.population // 2}")
    _check(1 <= g.min_postures <= g.max_postures <= g.padded_postures, "mgg.min_postures/max_postures",
           (g.min_postures, g.max_postures), f"1 <= min_postures <= max_postures <= padded_postures ({g.padded_postures})")
    _check(2 <= g.padded_postures <= 16, "mgg.padded_postures", g.padded_postures, "2..16")
    for key in ("crossover_rate", "insertion_rate", "deletion_rate", "replacement_rate"):
        v = getattr(g, key)
        _check(0.0 <= v <= 1.0, f"mgg.{key}", v, "a rate in [0, 1]")
    _check(g.replacement in ("exchange", "resample"), "mgg.replacement", g.replacement, "'exchange' or 'resample'")
    _check(g.insertion_sigma >= 0, "mgg.insertion_sigma", g.insertion_sigma, ">= 0")
    _check(g.roulette_eps > 0, "mgg.roulette_eps", g.roulette_eps, "> 0")

    _check(0 <= tr.n_transfer <= g.population, "transfer.n_transfer", tr.n_transfer, f"0..mgg.population ({g.population})")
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
    _check(e.native_threads >= 0, "experiment.native_threads", e.native_threads, ">= 0")
    return c


DEFAULT = Config()
