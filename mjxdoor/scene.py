"""The world model: one MJCF, written from a few parameters, for MJX and MuJoCo C alike.

``build_mjcf(SceneConfig(...))`` returns the XML of a mobile manipulator (Kinova Gen3 on an
Omo R1-class differential-drive base, a two-finger gripper with a wrist force/torque sensor
and an RGB-D camera, a base LiDAR mount) in front of a hinged door set in a wall.

Frames: the wall is the plane x = 0, the doorway is centred on y = 0, the robot starts at
x < 0 facing +x (see ``door_types`` for ψx, ψy). Only primitive shapes; every contact is an
explicit ``<pair>`` so that MJX's collision cost stays fixed; geoms the LiDAR sees are in
``OBSTACLE_GROUP``.

Physics (``PhysicsConfig``): 15 steps of 13.3 ms per 0.2 s control period, implicit-fast
integration (the stiff velocity servos of arm and base are integrated implicitly), Newton
solver with 4 iterations of 4 line-search steps. The stability check behind these numbers is
``mjxdoor.stability``; with the 0.01 s step and 8 line-search steps of before, MJX made
39.6 k instead of 64.7 k control steps/s at 4,096 worlds on an H100 (docs/BENCHMARKS.md).
"""
from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field

import numpy as np

from mjxdoor import door_model
from mjxdoor import robot_spec as rs
from mjxdoor.door_types import HandleType, OpeningType

OBSTACLE_GROUP = 1
ROBOT_GROUP = 2
DECOR_GROUP = 3
OBSTACLE_GEOMS = ("wall_left", "wall_right", "leaf")
ROBOT_COLLISION_GEOMS = ("base_col", "half_arm_1_col", "half_arm_2_col", "forearm_col",
                         "wrist_2_col", "gripper_col")
"""The robot's shapes that meet the wall and the leaf (through their envelopes, if any); the
gripper meets the walls only (the leaf is its to touch)."""
MAX_CLEARANCE = 0.05
"""Widest safety envelope (m) a scene takes: the robot is 0.66 m wide, the narrowest door
0.75 m."""
ENVELOPE_SUFFIX = "_envelope"
"""Name suffix of the massless, invisible copy of a collision shape grown by the clearance."""
BASE_JOINTS = ("base_x", "base_y", "base_yaw")
ARM_JOINTS = tuple(j.name for j in rs.GEN3_JOINTS)
ARM_BODIES = ("shoulder", "half_arm_1", "half_arm_2", "forearm", "wrist_1", "wrist_2",
              "bracelet")


@dataclass(frozen=True)
class PhysicsConfig:
  """Simulation options, chosen for MJX speed and stability (see module docstring)."""

  timestep: float = 0.2 / 15
  """Physics step (s): 15 per control period of 0.2 s. Coarser steps (1/12 and 1/10 of it)
  let contacts sink and the grasp weld stretch past the stability bounds."""
  iterations: int = 4
  """Newton solver iterations per step (2 lets the weld stretch past its bound)."""
  ls_iterations: int = 4
  """Line-search iterations per solver iteration (8 gives the same trajectories, slower)."""
  integrator: str = "implicitfast"

  def __post_init__(self):
    if not 0.0005 <= self.timestep <= 0.05:
      raise ValueError(f"physics timestep {self.timestep} s outside [0.0005, 0.05]")
    if self.iterations < 1 or self.ls_iterations < 1:
      raise ValueError("solver iterations must be positive")
    if self.integrator not in ("euler", "implicitfast", "rk4"):
      raise ValueError(f"unknown integrator {self.integrator!r}")


@dataclass(frozen=True)
class SceneConfig:
  """What varies between scenes. Everything else comes from ``robot_spec``."""

  width: float = 1.0
  """Door opening width (m), hinge jamb to latch jamb; the leaf is this less two gaps."""
  opening: OpeningType = OpeningType.PUSH_CCW
  handle: HandleType = HandleType.LEVER
  base_pose: tuple[float, float, float] = (-1.0, 0.0, 0.0)
  """Robot start pose (x, y, yaw) in the world, stored as the ``start`` keyframe."""
  arm_qpos: tuple[float, ...] = rs.HOME_QPOS
  """Arm start posture, stored in the ``start`` keyframe."""
  handle_height: float = rs.HANDLE_HEIGHT
  door: door_model.DoorDynamics = door_model.FIXED
  """The leaf's mass, the hinge, the closer, the handle spring (``mjxdoor.door_model``). The
  closer's torque is not in the MJCF: whoever steps the model applies
  ``door_model.hinge_torque`` (the simulated robot and the MJX environment both do)."""
  latched: bool = True
  """Whether the latch equality (hinge held at 0) starts active."""
  grasped: bool = False
  """Whether the gripper–handle weld starts active."""
  finger_joints: bool = True
  """Model the two fingers as driven slide joints (off in the RL env: the weld grasps)."""
  hand_contacts: bool = False
  """Let the gripper touch the handle's grip and the leaf (``TOUCH_PAIR_PREFIX`` pairs), so
  the wrist sensor feels a reach; off in the RL env, which starts with the hand welded."""
  clearance: float = 0.0
  """Safety envelope (m) of the robot against the wall and the leaf: each link and the base
  meets them through a copy of its shape grown by this much (``ENVELOPE_SUFFIX``), so that
  coming this close is a contact, and so a collision. 0: touching is, as on the real robot.
  Training may judge more strictly than the benchmarks, so that a policy keeps room for what
  the other simulator (or the robot) does differently. Self-collision keeps the true shapes.
  (A pair's ``margin`` cannot do this: MJX's box and capsule–box collisions report only
  penetrating contacts.)"""
  physics: PhysicsConfig = field(default_factory=PhysicsConfig)

  def __post_init__(self):
    object.__setattr__(self, "opening", OpeningType.parse(self.opening))
    if not 0.0 <= self.clearance <= MAX_CLEARANCE:
      raise ValueError(f"clearance {self.clearance} m outside [0, {MAX_CLEARANCE}] (a safety "
                       "envelope of a few centimetres at most)")
    object.__setattr__(self, "handle", HandleType.parse(self.handle))
    rs.check_door_width(self.width)
    if not 0.6 <= self.handle_height <= 1.3:
      raise ValueError(f"handle height {self.handle_height} m outside [0.6, 1.3]")
    if not isinstance(self.door, door_model.DoorDynamics):
      raise ValueError(f"door must be a door_model.DoorDynamics, got {self.door!r}")
    if len(self.base_pose) != 3 or len(self.arm_qpos) != rs.ARM_DOF:
      raise ValueError("base_pose needs (x, y, yaw) and arm_qpos 7 joint angles")

  def replace(self, **changes) -> "SceneConfig":
    return dataclasses.replace(self, **changes)


def _f(*values: float) -> str:
  return " ".join(f"{v:.6g}" for v in values)


def door_layout(width, psi_x, psi_y, handle_height: float = rs.HANDLE_HEIGHT,
                areal_density=rs.DOOR_AREAL_DENSITY):
  """Width-dependent placements, in one place for the MJCF and the batched MJX model.

  Returns a dict of positions: ``hinge`` (door body in the world), ``leaf_pos`` and
  ``leaf_half`` (leaf box in the door body), ``handle_pos`` (handle body in the door body),
  ``wall_left``/``wall_right`` (wall centres in the world), ``leaf_mass`` and
  ``leaf_inertia`` (about the leaf's centre). ``psi_x``, ``psi_y`` are the opening type's
  signs (see ``door_types``). Only arithmetic: works on floats and on jax arrays alike.
  """
  px, py = psi_x, psi_y
  t = rs.DOOR_THICKNESS
  leaf_width = width - 2 * rs.DOOR_GAP
  hinge = (px * t / 2, py * width / 2, 0.0)
  leaf_pos = (-px * t / 2, -py * width / 2, rs.DOOR_HEIGHT / 2)
  leaf_half = (t / 2, leaf_width / 2, rs.DOOR_HEIGHT / 2)
  # The handle sits on the robot-side face (world x = −t/2 when closed), backset from the
  # free edge, so it lies 'width − gap − backset' from the hinge along −ψy.
  handle_pos = (-px * t / 2 - t / 2, -py * (width - rs.DOOR_GAP - rs.HANDLE_BACKSET),
                handle_height)
  half_len = rs.WALL_LENGTH / 2
  wall_left = (0.0, width / 2 + half_len, rs.WALL_HEIGHT / 2)
  wall_right = (0.0, -(width / 2 + half_len), rs.WALL_HEIGHT / 2)
  leaf_mass = door_model.leaf_mass(width, areal_density)
  h = rs.DOOR_HEIGHT
  leaf_inertia = (leaf_mass / 12 * (leaf_width ** 2 + h ** 2), leaf_mass / 12 * (t ** 2 + h ** 2),
                  leaf_mass / 12 * (t ** 2 + leaf_width ** 2))
  return dict(hinge=hinge, leaf_pos=leaf_pos, leaf_half=leaf_half, handle_pos=handle_pos,
              wall_left=wall_left, wall_right=wall_right, leaf_mass=leaf_mass,
              leaf_inertia=leaf_inertia)


def grasp_point_in_handle(handle: HandleType, psi_y):
  """Where the fingers hold the handle, in the handle body's frame (x into the door)."""
  s = psi_y
  if handle is HandleType.LEVER:
    return (-rs.HANDLE_STANDOFF, s * rs.LEVER_GRASP, 0.0)
  if handle is HandleType.KNOB:
    return (-rs.HANDLE_STANDOFF, 0.0, 0.0)
  return (-rs.HANDLE_STANDOFF, s * 0.12, 0.0)


def _handle_xml(cfg: SceneConfig) -> str:
  s = cfg.opening.psi_y
  so = rs.HANDLE_STANDOFF
  g = grasp_point_in_handle(cfg.handle, cfg.opening.psi_y)
  handle_pos = door_layout(cfg.width, cfg.opening.psi_x, s, cfg.handle_height)["handle_pos"]
  site = f'<site name="grasp_target" pos="{_f(*g)}" size="0.01" group="{DECOR_GROUP}"/>'
  common = f'contype="0" conaffinity="0" group="{ROBOT_GROUP - 2}" material="metal"'
  rosette = f'<geom name="rosette" type="box" size="0.01 0.03 0.03" pos="-0.01 0 0" {common}/>'
  if cfg.handle is HandleType.LEVER:
    # Pressing the lever's free end down turns it about −ψy·x (see door_types for ψy).
    return f"""
        <body name="handle" pos="{_f(*handle_pos)}">
          {rosette}
          <joint name="handle_joint" type="hinge" axis="{_f(-s, 0, 0)}" range="0 {rs.LEVER_RANGE:.6g}"
                 stiffness="{cfg.door.handle_spring:.6g}" damping="0.05" armature="0.001"/>
          <geom name="handle_stem" type="capsule" fromto="-0.01 0 0 {-so:.6g} 0 0" size="0.009" {common} mass="0.1"/>
          <geom name="handle_grip" type="capsule" fromto="{_f(-so, 0, 0, -so, s * rs.LEVER_LENGTH, 0)}" size="0.011" {common} mass="0.15"/>
          {site}
        </body>"""
  if cfg.handle is HandleType.KNOB:
    return f"""
        <body name="handle" pos="{_f(*handle_pos)}">
          {rosette}
          <joint name="handle_joint" type="hinge" axis="-1 0 0" range="{-rs.KNOB_RANGE:.6g} {rs.KNOB_RANGE:.6g}"
                 stiffness="{cfg.door.handle_spring:.6g}" damping="0.05" armature="0.001"/>
          <geom name="handle_stem" type="capsule" fromto="-0.01 0 0 {-so + 0.02:.6g} 0 0" size="0.01" {common} mass="0.1"/>
          <geom name="handle_grip" type="sphere" pos="{-so:.6g} 0 0" size="0.03" {common} mass="0.15"/>
          {site}
        </body>"""
  return f"""
        <body name="handle" pos="{_f(*handle_pos)}">
          <geom name="handle_post_a" type="capsule" fromto="{_f(0, 0, 0, -so, 0, 0)}" size="0.012" {common} mass="0.1"/>
          <geom name="handle_post_b" type="capsule" fromto="{_f(0, s * 0.24, 0, -so, s * 0.24, 0)}" size="0.012" {common} mass="0.1"/>
          <geom name="handle_grip" type="capsule" fromto="{_f(-so, 0, 0, -so, s * 0.24, 0)}" size="0.014" {common} mass="0.2"/>
          {site}
        </body>"""


def _arm_xml(cfg: SceneConfig) -> str:
  """The Gen3 chain, nested body by body, closing with the gripper."""
  opened: list[str] = []
  joints = rs.GEN3_JOINTS
  for i, j in enumerate(joints):
    body = ARM_BODIES[i]
    nxt = joints[i + 1].parent_to_child_xyz if i + 1 < len(joints) else (0, 0, rs.TOOL_OFFSET_Z)
    rng = (f'limited="true" range="{-j.limit:.6g} {j.limit:.6g}"' if j.limit is not None
           else 'limited="false"')
    name = f"{body}_col"
    opened.append(f"""
      <body name="{body}" pos="{_f(*j.parent_to_child_xyz)}" euler="{_f(j.parent_to_child_roll, 0, 0)}" gravcomp="1">
        <joint name="{j.name}" axis="0 0 1" {rng} armature="{rs.ARM_ARMATURE}" damping="{rs.ARM_JOINT_DAMPING}"/>
        <geom name="{name}" type="capsule" fromto="0 0 0 {_f(*nxt)}" size="{j.capsule_radius}"
              mass="{j.link_mass}" group="{ROBOT_GROUP}" material="arm" contype="0" conaffinity="0"/>
        {_envelope(name, "capsule", f'fromto="0 0 0 {_f(*nxt)}"', (j.capsule_radius,), cfg.clearance) if name in ROBOT_COLLISION_GEOMS else ""}""")
  # Bracelet -> gripper: the F/T sensor sits on the flange, the gripper in front of it.
  fingers = _fingers_xml(cfg)
  gripper = f"""
      <body name="gripper" pos="0 0 {rs.TOOL_OFFSET_Z}" euler="{rs.TOOL_ROLL:.6g} 0 0" gravcomp="1">
        <site name="ft" pos="0 0 0" size="0.01" group="{DECOR_GROUP}"/>
        <site name="ee" pos="0 0 {rs.GRASP_DEPTH}" quat="{_f(*rs.EE_FROM_TOOL_QUAT)}" size="0.01" group="{DECOR_GROUP}"/>
        <geom name="ft_disk" type="cylinder" fromto="0 0 0 0 0 0.03" size="0.04" mass="{rs.FT_SENSOR_MASS}"
              group="{ROBOT_GROUP}" material="dark" contype="0" conaffinity="0"/>
        <geom name="gripper_col" type="box" pos="0 0 0.075" size="0.03 {rs.GRIPPER_HALF_WIDTH} 0.045"
              mass="{rs.GRIPPER_MASS}" group="{ROBOT_GROUP}" material="dark" contype="0" conaffinity="0"/>
        {_envelope("gripper_col", "box", 'pos="0 0 0.075"', (0.03, rs.GRIPPER_HALF_WIDTH, 0.045), cfg.clearance)}
        <geom name="camera_body" type="box" pos="0 0.065 0.03" size="0.06 0.013 0.013" mass="0.01"
              group="{ROBOT_GROUP}" material="dark" contype="0" conaffinity="0"/>
        <camera name="wrist_rgbd" pos="0 0.065 0.045" xyaxes="-1 0 0 0 1 0" fovy="58"/>
        {fingers}
      </body>"""
  return "".join(opened) + gripper + "\n      </body>" * len(joints)


def _fingers_xml(cfg: SceneConfig) -> str:
  half = rs.GRIPPER_STROKE / 2
  parts = []
  for side, sign in (("left", 1), ("right", -1)):
    joint = (f'<joint name="finger_{side}" type="slide" axis="0 {sign} 0" range="0 {half:.6g}" '
             f'damping="5" armature="0.01"/>' if cfg.finger_joints else "")
    start = 0.008 if cfg.finger_joints else 0.0  # closed on the handle when fixed
    parts.append(f"""
        <body name="finger_{side}" pos="0 {sign * start:.6g} 0.12" gravcomp="1">
          {joint}
          <geom name="finger_{side}_geom" type="box" pos="0 {sign * 0.008:.6g} 0.015" size="0.012 0.006 0.025"
                mass="0.02" group="{ROBOT_GROUP}" material="finger" contype="0" conaffinity="0"/>
        </body>""")
  return "".join(parts)


def _envelope(name: str, shape: str, placement: str, size: tuple[float, ...],
              clearance: float) -> str:
  """The envelope of collision shape ``name`` (a box's half-sizes or a capsule's radius grown
  by ``clearance``), or nothing without a clearance."""
  if clearance <= 0:
    return ""
  grown = _f(*(v + clearance for v in size))
  return (f'<geom name="{name}{ENVELOPE_SUFFIX}" type="{shape}" {placement} size="{grown}" '
          f'mass="0" rgba="0 0 0 0" group="{DECOR_GROUP}" contype="0" conaffinity="0"/>')


def _contact_pairs(clearance: float = 0.0) -> str:
  near = (lambda g: g + ENVELOPE_SUFFIX) if clearance > 0 else (lambda g: g)
  pairs = [(near(r), o) for r in ROBOT_COLLISION_GEOMS[:-1] for o in OBSTACLE_GEOMS]
  pairs += [(near("gripper_col"), "wall_left"), (near("gripper_col"), "wall_right")]
  # Self-collision: the distal links against the base and its column.
  pairs += [("forearm_col", "base_col"), ("wrist_2_col", "base_col"), ("gripper_col", "base_col")]
  return "\n    ".join(f'<pair geom1="{a}" geom2="{b}" condim="3" friction="0.6 0.6 0.005"/>'
                         for a, b in pairs)


def num_contact_pairs() -> int:
  return _contact_pairs().count("<pair")


TOUCH_PAIR_PREFIX = "touch_"
"""Names of the hand's intended contacts: felt by the wrist sensor, never a collision."""


def _touch_pairs() -> str:
  pairs = [("gripper_col", "handle_grip"), ("gripper_col", "leaf")]
  return "\n    ".join(
      f'<pair name="{TOUCH_PAIR_PREFIX}{b}" geom1="{a}" geom2="{b}" condim="3" friction="0.8 0.8 0.005"/>'
      for a, b in pairs)


def build_mjcf(cfg: SceneConfig = SceneConfig()) -> str:
  """MJCF of the whole scene for ``cfg``."""
  lay = door_layout(cfg.width, cfg.opening.psi_x, cfg.opening.psi_y, cfg.handle_height,
                    cfg.door.areal_density)
  p = cfg.physics
  rot = cfg.opening.rotation_sign
  h = rs.DOOR_HEIGHT
  leaf_mass = lay["leaf_mass"]
  x0, y0, yaw0 = cfg.base_pose
  key_qpos = [x0, y0, yaw0, *cfg.arm_qpos]
  if cfg.finger_joints:
    key_qpos += [0.008, 0.008]
  key_qpos += [0.0]  # door hinge
  if cfg.handle is not HandleType.BAR:
    key_qpos += [0.0]
  arm_acts = "\n    ".join(
      f'<velocity name="act_{j.name}" joint="{j.name}" kv="'
      f'{rs.ARM_VELOCITY_GAIN_LARGE if j.max_torque > 10 else rs.ARM_VELOCITY_GAIN_SMALL}" '
      f'ctrlrange="{-j.max_velocity:.6g} {j.max_velocity:.6g}" forcerange="{-j.max_torque:.6g} {j.max_torque:.6g}"/>'
      for j in rs.GEN3_JOINTS)
  finger_act = finger_eq = ""
  if cfg.finger_joints:
    finger_act = (f'<position name="act_gripper" joint="finger_left" kp="400" '
                  f'ctrlrange="0 {rs.GRIPPER_STROKE / 2:.6g}" forcerange="{-rs.GRIPPER_FORCE:.6g} {rs.GRIPPER_FORCE:.6g}"/>')
    finger_eq = '<joint name="finger_mimic" joint1="finger_right" joint2="finger_left" polycoef="0 1 0 0 0"/>'
  grasp_anchor = (0.0, 0.0, rs.GRASP_DEPTH)
  base_centre = ((rs.BASE_LENGTH_FRONT - rs.BASE_LENGTH_REAR) / 2, 0, (rs.BASE_TOP + rs.BASE_BOTTOM) / 2)
  base_half = ((rs.BASE_LENGTH_FRONT + rs.BASE_LENGTH_REAR) / 2, rs.ROBOT_WIDTH / 2,
               (rs.BASE_TOP - rs.BASE_BOTTOM) / 2)
  integrator = {"euler": "Euler", "rk4": "RK4", "implicitfast": "implicitfast"}[p.integrator]
  return f"""<mujoco model="mjxdoor_{cfg.opening.value}_{cfg.handle.value}">
  <compiler angle="radian" autolimits="true"/>
  <option timestep="{p.timestep!r}" integrator="{integrator}" solver="Newton" cone="pyramidal"
          iterations="{p.iterations}" ls_iterations="{p.ls_iterations}">
    <flag eulerdamp="disable"/>
  </option>
  <size memory="4M"/>
  <visual><global offwidth="1280" offheight="960"/><quality shadowsize="2048"/></visual>
  <asset>
    <texture name="sky" type="skybox" builtin="gradient" rgb1="0.75 0.8 0.9" rgb2="0.3 0.35 0.45" width="256" height="256"/>
    <texture name="floor_tex" type="2d" builtin="checker" rgb1="0.62 0.6 0.56" rgb2="0.52 0.5 0.47" width="256" height="256"/>
    <material name="floor" texture="floor_tex" texrepeat="8 8"/>
    <material name="wall" rgba="0.86 0.84 0.8 1"/>
    <material name="leaf" rgba="0.55 0.36 0.2 1"/>
    <material name="metal" rgba="0.75 0.75 0.78 1" specular="0.8" shininess="0.8"/>
    <material name="arm" rgba="0.7 0.72 0.75 1"/>
    <material name="dark" rgba="0.15 0.15 0.17 1"/>
    <material name="finger" rgba="0.25 0.25 0.28 1"/>
    <material name="base" rgba="0.2 0.3 0.45 1"/>
  </asset>
  <default>
    <geom contype="0" conaffinity="0" solref="0.02 1" solimp="0.9 0.95 0.001"/>
    <equality solref="0.02 1"/>
  </default>
  <worldbody>
    <light name="sun" pos="-2 -1 4" dir="0.4 0.2 -1" directional="true" diffuse="0.7 0.7 0.7"/>
    <light name="room" pos="-1.5 0 2.6" dir="0.5 0 -1" diffuse="0.4 0.4 0.4"/>
    <geom name="floor" type="plane" size="8 8 0.1" material="floor" group="{DECOR_GROUP}"/>
    <geom name="wall_left" type="box" pos="{_f(*lay['wall_left'])}" size="{_f(rs.WALL_THICKNESS / 2, rs.WALL_LENGTH / 2, rs.WALL_HEIGHT / 2)}"
          material="wall" group="{OBSTACLE_GROUP}"/>
    <geom name="wall_right" type="box" pos="{_f(*lay['wall_right'])}" size="{_f(rs.WALL_THICKNESS / 2, rs.WALL_LENGTH / 2, rs.WALL_HEIGHT / 2)}"
          material="wall" group="{OBSTACLE_GROUP}"/>
    <geom name="header" type="box" pos="0 0 {(h + rs.WALL_HEIGHT) / 2 + 0.005:.6g}" size="{_f(rs.WALL_THICKNESS / 2, cfg.width / 2 + 0.01, (rs.WALL_HEIGHT - h) / 2 - 0.005)}"
          material="wall" group="{DECOR_GROUP}"/>
    <body name="base" pos="0 0 0">
      <joint name="base_x" type="slide" axis="1 0 0" damping="1"/>
      <joint name="base_y" type="slide" axis="0 1 0" damping="1"/>
      <joint name="base_yaw" type="hinge" axis="0 0 1" damping="1"/>
      <inertial pos="-0.12 0 0.18" mass="{rs.BASE_MASS}" diaginertia="{_f(1.2, 1.5, rs.BASE_YAW_INERTIA)}"/>
      <geom name="base_col" type="box" pos="{_f(*base_centre)}" size="{_f(*base_half)}"
            material="base" group="{ROBOT_GROUP}" mass="0"/>
      {_envelope("base_col", "box", f'pos="{_f(*base_centre)}"', base_half, cfg.clearance)}
      <geom name="wheel_left" type="cylinder" pos="0 {rs.WHEEL_TRACK / 2:.6g} {rs.WHEEL_RADIUS}" euler="1.5708 0 0"
            size="{rs.WHEEL_RADIUS} 0.03" material="dark" group="{DECOR_GROUP}" mass="0"/>
      <geom name="wheel_right" type="cylinder" pos="0 {-rs.WHEEL_TRACK / 2:.6g} {rs.WHEEL_RADIUS}" euler="1.5708 0 0"
            size="{rs.WHEEL_RADIUS} 0.03" material="dark" group="{DECOR_GROUP}" mass="0"/>
      <geom name="caster_left" type="sphere" pos="-0.33 0.15 0.04" size="0.04" material="dark" group="{DECOR_GROUP}" mass="0"/>
      <geom name="caster_right" type="sphere" pos="-0.33 -0.15 0.04" size="0.04" material="dark" group="{DECOR_GROUP}" mass="0"/>
      <geom name="column" type="cylinder" fromto="{_f(rs.COLUMN_X, 0, rs.BASE_TOP, rs.COLUMN_X, 0, rs.ARM_MOUNT_XYZ[2])}"
            size="{rs.COLUMN_RADIUS}" material="dark" group="{ROBOT_GROUP}" mass="0"/>
      <geom name="mount_plate" type="box" pos="{_f((rs.COLUMN_X + rs.ARM_MOUNT_XYZ[0]) / 2, 0, rs.ARM_MOUNT_XYZ[2] - 0.01)}"
            size="{_f((rs.ARM_MOUNT_XYZ[0] - rs.COLUMN_X) / 2 + 0.06, 0.07, 0.01)}" material="dark" group="{ROBOT_GROUP}" mass="0"/>
      <geom name="lidar_puck" type="cylinder" pos="{_f(*rs.LIDAR_XYZ)}" size="0.035 0.02" material="dark" group="{DECOR_GROUP}" mass="0"/>
      <site name="lidar" pos="{_f(*rs.LIDAR_XYZ)}" size="0.01" group="{DECOR_GROUP}"/>
      <body name="arm_base" pos="{_f(*rs.ARM_MOUNT_XYZ)}">
        <geom name="arm_base_geom" type="cylinder" fromto="0 0 0 0 0 0.12" size="0.05" mass="{rs.ARM_BASE_MASS}"
              material="arm" group="{ROBOT_GROUP}"/>
        {_arm_xml(cfg)}
      </body>
    </body>
    <body name="door" pos="{_f(*lay['hinge'])}">
      <joint name="door_hinge" type="hinge" axis="0 0 {rot}" range="{_f(*rs.HINGE_RANGE)}"
             damping="{cfg.door.hinge_damping:.6g}" frictionloss="{max(cfg.door.hinge_friction, 1e-3):.6g}"
             armature="0.05"/>
      <inertial pos="{_f(*lay['leaf_pos'])}" mass="{leaf_mass:.6g}" diaginertia="{_f(*lay['leaf_inertia'])}"/>
      <geom name="leaf" type="box" pos="{_f(*lay['leaf_pos'])}" size="{_f(*lay['leaf_half'])}"
            material="leaf" group="{OBSTACLE_GROUP}" mass="0"/>
      {_handle_xml(cfg)}
    </body>
  </worldbody>
  <contact>
    {_contact_pairs(cfg.clearance)}
    {_touch_pairs() if cfg.hand_contacts else ""}
  </contact>
  <equality>
    <joint name="latch" joint1="door_hinge" polycoef="0 0 0 0 0" active="{str(cfg.latched).lower()}"/>
    <weld name="grasp" body1="handle" body2="gripper" anchor="{_f(*grasp_anchor)}" active="{str(cfg.grasped).lower()}" solref="0.01 1"/>
    {finger_eq}
  </equality>
  <actuator>
    {arm_acts}
    <velocity name="act_base_x" joint="base_x" kv="{rs.BASE_VELOCITY_GAIN}" ctrlrange="{-rs.BASE_MAX_V} {rs.BASE_MAX_V}" forcerange="{-rs.BASE_MAX_FORCE} {rs.BASE_MAX_FORCE}"/>
    <velocity name="act_base_y" joint="base_y" kv="{rs.BASE_VELOCITY_GAIN}" ctrlrange="{-rs.BASE_MAX_V} {rs.BASE_MAX_V}" forcerange="{-rs.BASE_MAX_FORCE} {rs.BASE_MAX_FORCE}"/>
    <velocity name="act_base_yaw" joint="base_yaw" kv="{rs.BASE_YAW_GAIN}" ctrlrange="{-rs.BASE_MAX_OMEGA} {rs.BASE_MAX_OMEGA}" forcerange="{-rs.BASE_MAX_TORQUE} {rs.BASE_MAX_TORQUE}"/>
    {finger_act}
  </actuator>
  <sensor>
    <force name="wrist_force" site="ft"/>
    <torque name="wrist_torque" site="ft"/>
  </sensor>
  <keyframe>
    <key name="start" qpos="{_f(*key_qpos)}"/>
  </keyframe>
</mujoco>
"""


def load_model(cfg: SceneConfig = SceneConfig()):
  """Compile the scene in MuJoCo C (``mujoco.MjModel``)."""
  import mujoco
  return mujoco.MjModel.from_xml_string(build_mjcf(cfg))


@dataclass(frozen=True)
class JointIndex:
  """Where the robot's and the door's joints sit in a compiled model: qpos and dof
  addresses of the base and arm joints, their servo actuator ids, the hinge's qpos address.
  One resolution for the MJX environment and the MuJoCo C robot."""

  base_qpos: np.ndarray
  base_dof: np.ndarray
  arm_qpos: np.ndarray
  arm_dof: np.ndarray
  base_act: np.ndarray
  arm_act: np.ndarray
  hinge_joint: int
  hinge_qpos: int

  @classmethod
  def of(cls, m) -> "JointIndex":
    jnt = lambda n: m.joint(n).id
    qpos = lambda names: np.array([m.jnt_qposadr[jnt(n)] for n in names])
    dof = lambda names: np.array([m.jnt_dofadr[jnt(n)] for n in names])
    act = lambda names: np.array([m.actuator(f"act_{n}").id for n in names])
    hinge = jnt("door_hinge")
    return cls(base_qpos=qpos(BASE_JOINTS), base_dof=dof(BASE_JOINTS), arm_qpos=qpos(ARM_JOINTS),
               arm_dof=dof(ARM_JOINTS), base_act=act(BASE_JOINTS), arm_act=act(ARM_JOINTS),
               hinge_joint=int(hinge), hinge_qpos=int(m.jnt_qposadr[hinge]))

