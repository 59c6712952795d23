"""The hexapod as MJCF (paper section II, Table I) on either terrain.

``make_model`` writes the MJCF from the config, so every length, mass and
gain is a config field. Only the feet and five small body spheres collide,
and only with the ground, keeping MJX's fixed contact slots few
(``shared/MJX-NOTES.md``).

Collider ``k`` (``constants.COLLIDERS``) has contype bit 0 (the ground) and
bit ``k + 1`` (its own proxy block of the MJX window terrain,
:mod:`mjx_hexapod.terrain`), so in the window model collider ``k`` meets the
floor and proxy ``k`` only.
"""

from __future__ import annotations

import mujoco
import numpy as np

from mjx_hexapod import constants, kinematics, terrain
from mjx_hexapod.config import DEFAULT, Config, ConfigError

TERRAINS = ("flat", "rough")
_GROUND = 'contype="0" conaffinity="1" condim="3"'
_VISUAL = 'contype="0" conaffinity="0"'


def standing_height(config: Config = DEFAULT) -> float:
    """Torso height above flat ground with the feet at the Table I initial posture."""
    feet = np.asarray(kinematics.forward_kinematics(kinematics.initial_posture(config), config))
    return float(-feet[:, 2].max() + config.robot.foot_radius)


def _fmt(v) -> str:
    return " ".join(f"{x:.6g}" for x in np.atleast_1d(v))


def _collider(k: int) -> str:
    return f'contype="{1 | (2 << k)}" conaffinity="0" condim="3"'


def _leg_xml(i: int, config: Config) -> str:
    r = config.robot
    mount = kinematics.leg_mounts(config)[i]
    yaw = kinematics.leg_yaws()[i]
    sgn = kinematics.swing_signs()[i]
    (lo1, hi1), (lo2, hi2), (lo3, hi3) = r.joint_range_deg
    n = i + 1
    seg = f'{_VISUAL} mass="{r.segment_mass:.6g}" rgba="0.25 0.45 0.8 1"'
    return f"""
      <body name="leg{n}_hip" pos="{_fmt(mount)}" euler="0 0 {np.rad2deg(yaw):.6g}">
        <joint name="leg{n}_j1" axis="0 0 {sgn:g}" range="{lo1:g} {hi1:g}"/>
        <geom type="capsule" fromto="0 0 0 {r.l1:.6g} 0 0" size="0.008" {seg}/>
        <body name="leg{n}_femur" pos="{r.l1:.6g} 0 0">
          <joint name="leg{n}_j2" axis="0 1 0" range="{lo2:g} {hi2:g}"/>
          <geom type="capsule" fromto="0 0 0 {r.l2:.6g} 0 0" size="0.007" {seg}/>
          <body name="leg{n}_tibia" pos="{r.l2:.6g} 0 0">
            <joint name="leg{n}_j3" axis="0 1 0" range="{lo3:g} {hi3:g}"/>
            <geom type="capsule" fromto="0 0 0 {r.l3:.6g} 0 0" size="0.006" {seg}/>
            <geom name="foot{n}_geom" type="sphere" pos="{r.l3:.6g} 0 0" size="{r.foot_radius:.6g}"
                  mass="{r.foot_mass:.6g}" {_collider(i)} priority="1" friction="{r.friction:.6g} 0.01 0.001" rgba="0.9 0.3 0.2 1"/>
            <site name="foot{n}" pos="{r.l3:.6g} 0 0" size="0.004"/>
          </body>
        </body>
      </body>"""


def _box(name: str, pos, half, yaw_deg: float, extra: str) -> str:
    return (f'<geom name="{name}" type="box" pos="{_fmt(pos)}" size="{_fmt(half)}" euler="0 0 {yaw_deg:.6g}" '
            f'rgba="0.55 0.5 0.45 1" {extra}/>')


def _terrain_xml(kind: str, seed: int, config: Config, window: bool) -> tuple[str, str]:
    """(asset xml, worldbody xml) of the ground."""
    t = config.terrain
    half = terrain.area_half_width(config) * t.tiles
    floor = f'<geom name="floor" type="plane" size="{half * 2:.4g} {half * 2:.4g} 0.1" material="grid" {_GROUND}/>'
    if kind == "flat":
        return "", floor
    if t.representation == "boxes" and window:
        proxies = [_box(name, (0, 0, -1.0), (0.01, 0.01, 0.01), 0.0, f'contype="0" conaffinity="{2 << k}" condim="3"')
                   for k, name in enumerate(constants.PROXY_GEOMS)]
        return "", floor + "\n    " + "\n    ".join(proxies)
    blocks = terrain.tiled(terrain.make_blocks(seed, config), config)
    if t.representation == "boxes":
        geoms = [_box(f"block{k}", (cx, cy, hs[2]), hs, np.rad2deg(yaw), _GROUND)
                 for k, ((cx, cy), hs, yaw) in enumerate(zip(blocks.centres, blocks.half_sizes, blocks.yaws))]
        return "", floor + "\n    " + "\n    ".join(geoms)
    heights, hw = terrain.height_map(blocks, half + t.grid_pitch, t.hfield_cell)
    top = max(float(heights.max()), 1e-3)
    nrow, ncol = heights.shape
    data = _fmt((heights / top).ravel())
    asset = (f'<hfield name="rough" nrow="{nrow}" ncol="{ncol}" size="{hw:.6g} {hw:.6g} {top:.6g} 0.01" '
             f'elevation="{data}"/>')
    field = f'<geom name="rough" type="hfield" hfield="rough" rgba="0.55 0.5 0.45 1" {_GROUND}/>'
    return asset, floor + "\n    " + field


def start_height(terrain_name: str, config: Config = DEFAULT) -> float:
    """Torso height at the start: standing height, above the highest block on rough ground."""
    return standing_height(config) + (config.terrain.block_height[1] + 0.01 if terrain_name == "rough" else 0.005)


def mjcf(terrain_name: str = "flat", seed: int = 0, config: Config = DEFAULT, window: bool = False) -> str:
    """The MJCF text of the hexapod on ``terrain_name`` ("flat" | "rough").

    ``window=True`` gives the MJX model of rough box terrain: the floor and
    one proxy box per collider instead of the blocks (see :mod:`terrain`).
    """
    if terrain_name not in TERRAINS:
        raise ConfigError(f"terrain={terrain_name!r} is not allowed: one of {TERRAINS}")
    r, k, t = config.robot, config.control, config.terrain
    asset, ground = _terrain_xml(terrain_name, seed, config, window)
    z0 = start_height(terrain_name, config)
    hx, hy, hz = r.body_length / 2, r.body_width / 2, r.body_height / 2
    spheres = [(hx * 0.9, hy * 0.8), (hx * 0.9, -hy * 0.8), (-hx * 0.9, hy * 0.8), (-hx * 0.9, -hy * 0.8), (0.0, 0.0)]
    body_spheres = "\n      ".join(
        f'<geom name="belly{j}" type="sphere" pos="{x:.5g} {y:.5g} {-hz:.5g}" size="{hz:.5g}" mass="0" '
        f'{_collider(constants.N_LEGS + j)}/>'
        for j, (x, y) in enumerate(spheres)
    )
    legs = "".join(_leg_xml(i, config) for i in range(constants.N_LEGS))
    actuators = "\n    ".join(
        f'<position name="{j}_act" joint="{j}" kp="{r.kp:.6g}" ctrllimited="true" '
        f'ctrlrange="{lo:.6g} {hi:.6g}" forcelimited="true" forcerange="{-r.max_torque:.6g} {r.max_torque:.6g}"/>'
        for j, lo, hi in zip(constants.JOINT_NAMES, *kinematics.joint_limits(config))
    )
    sensors = "\n    ".join(f'<framepos name="{s}_pos" objtype="site" objname="{s}"/>' for s in constants.FOOT_SITES)
    custom = ""
    if terrain_name == "rough" and t.representation == "boxes" and not window:
        custom = (f'<custom><numeric name="max_geom_pairs" data="{t.max_geom_pairs}"/>'
                  f'<numeric name="max_contact_points" data="{t.max_contact_points}"/></custom>')
    return f"""<mujoco model="hexapod_{terrain_name}">
  <compiler angle="degree" autolimits="true"/>
  <option timestep="{k.timestep:.6g}" iterations="{k.solver_iterations}" ls_iterations="{k.ls_iterations}"
          solver="Newton" integrator="implicitfast" cone="pyramidal"/>
  <size memory="64M"/>
  {custom}
  <default>
    <joint damping="{r.joint_damping:.6g}" armature="{r.armature:.6g}"/>
    <geom solref="{_fmt(r.contact_solref)}" solimp="0.9 0.95 0.001"/>
  </default>
  <visual><headlight ambient="0.4 0.4 0.4" diffuse="0.6 0.6 0.6"/><global offwidth="640" offheight="480"/></visual>
  <asset>
    <texture name="grid" type="2d" builtin="checker" rgb1="0.85 0.85 0.85" rgb2="0.7 0.7 0.7" width="256" height="256"/>
    <material name="grid" texture="grid" texrepeat="8 8" reflectance="0"/>
    {asset}
  </asset>
  <worldbody>
    <light pos="0 0 3" dir="0 0 -1" directional="true"/>
    {ground}
    <body name="{constants.TORSO}" pos="0 0 {z0:.6g}">
      <freejoint name="root"/>
      <camera name="{constants.TRACK_CAMERA}" mode="trackcom" pos="-0.6 -0.6 0.5" xyaxes="0.707 -0.707 0 0.35 0.35 0.87"/>
      <geom name="torso_geom" type="box" size="{hx:.5g} {hy:.5g} {hz:.5g}" mass="{r.body_mass:.6g}" {_VISUAL} rgba="0.3 0.3 0.35 1"/>
      {body_spheres}{legs}
    </body>
  </worldbody>
  <keyframe>
    <key name="stand" qpos="0 0 {z0:.6g} 1 0 0 0 {_fmt(kinematics.initial_posture(config))}"
         ctrl="{_fmt(kinematics.initial_posture(config))}"/>
  </keyframe>
  <actuator>
    {actuators}
  </actuator>
  <sensor>
    {sensors}
  </sensor>
</mujoco>
"""


def make_model(terrain: str = "flat", seed: int = 0, config: Config | None = None,
               window: bool = False) -> mujoco.MjModel:
    """The ``mujoco.MjModel`` that both backends simulate.

    Args:
      terrain: "flat" (source task) or "rough" (target task, 400 blocks, tiled).
      seed: terrain seed (ignored for "flat").
      config: a :class:`~mjx_hexapod.config.Config`; default settings if None.
      window: the MJX window model of rough box terrain (proxies, no blocks).
    Returns:
      A freshly compiled model. Its keyframe 0 ("stand") is the start state;
      ``qpos0`` stays the joints' zero (MuJoCo measures hinge angles from it).
    """
    config = DEFAULT if config is None else config
    return mujoco.MjModel.from_xml_string(mjcf(terrain, int(seed) if terrain == "rough" else 0, config, window))


def initial_qpos(model: mujoco.MjModel, config: Config = DEFAULT) -> np.ndarray:
    """The start state's ``qpos``: torso above the ground, legs in the Table I posture."""
    return model.key_qpos[0].copy()
