"""The bimanual scene (paper App. B): two LEAP hands, floating or on RM65 arms, a table, a tool and an object.

World frame: x to the robot's right, y away from the robot bases (bases at y = 0, x = ±base_separation/2),
z up; table top at `table_height`. The right hand (`rh_`) handles the tool, the left (`lh_`) the object.
Model order: left robot, right robot, object, tool, so every scene has the same joints, actuators, sites
and sensors at the same addresses whatever its assets; only the objects' geoms and meshes differ. That
is what lets `mujoco.rollout` step worlds of different tasks together.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

import mujoco
import numpy as np

from bidexhd.sim import leap_constants as leap
from bidexhd.sim import rm65
from bidexhd.sim.leap_hand import hand_spec, mount_pose, palm_frame
from bidexhd.sim.objects import add_free_object, resting_height
from bidexhd.sim.scene_config import SceneConfig
from bidexhd.sim.scene_parts import SideIndex, add_sensors, add_stage, side_index
from bidexhd.tasks.object_assets import ObjectAsset
from bidexhd.tasks.taskset import Task, TaskSet
from bidexhd.utils.rotations import quat_to_matrix

PALM_DOWN = np.array([[0.0, 1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, -1.0]])
"""Palm frame at q = 0 on both sides: fingers (x) along world +y, palm normal (z) down, y = z × x = +x."""


@dataclass
class Scene:
    model: mujoco.MjModel
    config: SceneConfig
    left: SideIndex
    right: SideIndex
    sensor_slices: dict[str, slice]
    initial_qpos: np.ndarray
    table_height: float
    tool_mesh: str = ""
    object_mesh: str = ""
    size_signature: tuple[int, ...] = field(default=())

    @property
    def sides(self) -> dict[str, SideIndex]:
        return {"left": self.left, "right": self.right}


def robot_spec(config: SceneConfig) -> mujoco.MjSpec:
    """The scene without its tool, object and sensors: options, table, lights, camera and both robots."""
    if config.embodiment not in ("floating", "arm"):
        raise ValueError(f"embodiment must be 'floating' or 'arm', not {config.embodiment!r}")
    spec = mujoco.MjSpec()
    spec.modelname = "bidexhd"
    spec.compiler.autolimits = True
    spec.compiler.degree = False  # MjSpec defaults to degrees
    option = spec.option
    option.timestep, option.impratio = config.timestep, config.impratio
    option.iterations, option.ls_iterations = config.iterations, config.ls_iterations
    option.integrator = getattr(mujoco.mjtIntegrator, f"mjINT_{config.integrator.upper()}")
    option.cone = getattr(mujoco.mjtCone, f"mjCONE_{config.cone.upper()}")
    add_stage(spec, config)
    for side in leap.SIDES:
        _add_robot(spec, side, config)
    return spec


def object_start(config: SceneConfig, name: str, asset: ObjectAsset) -> np.ndarray:
    """Start position of the "object" (left) or "tool" (right) body, resting on the table."""
    sign = 1.0 if name == "tool" else -1.0
    return np.array([sign * config.object_separation / 2, config.object_distance,
                     resting_height(asset, config.table_height)])


def scene_from_model(model: mujoco.MjModel, config: SceneConfig, tool_mesh: str = "", object_mesh: str = "") -> Scene:
    """Index a compiled scene model (robots first, then object and tool, then the sensors)."""
    adr, dim = model.sensor_adr, model.sensor_dim
    sensor_slices = {model.sensor(i).name: slice(int(adr[i]), int(adr[i] + dim[i])) for i in range(model.nsensor)}
    return Scene(model=model, config=config, left=side_index(model, "left"), right=side_index(model, "right"),
                 sensor_slices=sensor_slices, initial_qpos=model.qpos0.copy(), table_height=config.table_height,
                 tool_mesh=tool_mesh, object_mesh=object_mesh,
                 size_signature=(model.nq, model.nv, model.nu, model.na, model.nsensordata))


def build_scene(tool: ObjectAsset, obj: ObjectAsset, config: SceneConfig | None = None) -> Scene:
    config = config or SceneConfig()
    spec = robot_spec(config)
    for name, asset in (("object", obj), ("tool", tool)):
        add_free_object(spec, name, asset, object_start(config, name, asset), config.object_friction,
                        config.object_condim)
    add_sensors(spec)
    return scene_from_model(spec.compile(), config, tool.mesh_id, obj.mesh_id)


def _add_robot(spec: mujoco.MjSpec, side: str, config: SceneConfig) -> None:
    prefix, sign = leap.PREFIX[side], (1.0 if side == "right" else -1.0)
    if config.embodiment == "floating":
        hx, hy, hz = config.hand_start
        mount = _add_floating_wrist(spec, prefix, np.array([sign * hx, hy, config.table_height + hz]))
        pos, quat = mount_pose(side, PALM_DOWN, np.zeros(3))
        joints = [f"{prefix}{j}" for j in leap.WRIST_JOINTS]
        kp = (leap.WRIST_SLIDE_KP,) * 3 + (leap.WRIST_HINGE_KP,) * 3
        kv = (leap.WRIST_SLIDE_KV,) * 3 + (leap.WRIST_HINGE_KV,) * 3
        force = (None,) * 6
    else:
        base = np.array([sign * config.base_separation / 2, 0.0, config.table_height + config.arm_base_height])
        mount = rm65.add_arm(spec, side, prefix, base)
        rot = rm65.flange_rotation_at_zero().T @ PALM_DOWN  # palm site orientation in the flange frame
        frame = palm_frame(side)
        rot_root = rot @ quat_to_matrix(frame.quat).T
        palm_pos = np.array([0.0, 0.0, rm65.FLANGE_GAP]) + rot_root @ (frame.pos - frame.wrist)
        pos, quat = mount_pose(side, rot, palm_pos)
        joints = [f"{prefix}{j}" for j in rm65.ARM_JOINTS]
        kp, kv, force = rm65.ARM_KP, rm65.ARM_KV, rm65.EFFORT
    spec.attach(hand_spec(side, config.hand_colliders, spec.option), prefix=prefix,
                frame=mount.add_frame(pos=pos, quat=quat))
    hand = [f"{prefix}{j}" for j in leap.HAND_JOINTS]
    kp = (*kp, *(leap.HAND_KP,) * leap.HAND_DOF)
    kv = (*kv, *(leap.HAND_KV,) * leap.HAND_DOF)
    force = (*force, *(leap.HAND_FORCE_LIMIT,) * leap.HAND_DOF)
    for k, joint in enumerate([*joints, *hand]):
        actuator = spec.add_actuator(name=f"{joint}_act", target=joint, trntype=mujoco.mjtTrn.mjTRN_JOINT)
        actuator.set_to_position(kp=kp[k], kv=kv[k])
        actuator.ctrlrange = spec.joint(joint).range
        actuator.ctrllimited = mujoco.mjtLimited.mjLIMITED_TRUE
        if force[k] is not None:
            actuator.forcerange = [-force[k], force[k]]
            actuator.forcelimited = mujoco.mjtLimited.mjLIMITED_TRUE


def _add_floating_wrist(spec: mujoco.MjSpec, prefix: str, pos: np.ndarray) -> mujoco.MjsBody:
    """World-aligned body at the start palm centre, so slides move the palm and hinges turn about it."""
    inertia = leap.WRIST_MASS * 0.02**2
    body = spec.worldbody.add_body(name=f"{prefix}wrist", pos=pos, mass=leap.WRIST_MASS,
                                   inertia=[inertia] * 3, explicitinertial=True, gravcomp=1.0)
    for k, name in enumerate(leap.WRIST_JOINTS):
        axis = np.eye(3)[k % 3]
        if k < 3:
            body.add_joint(name=f"{prefix}{name}", type=mujoco.mjtJoint.mjJNT_SLIDE, axis=axis,
                           range=[-leap.WRIST_SLIDE_RANGE, leap.WRIST_SLIDE_RANGE],
                           damping=[leap.WRIST_SLIDE_DAMPING, 0, 0])
        else:
            body.add_joint(name=f"{prefix}{name}", type=mujoco.mjtJoint.mjJNT_HINGE, axis=axis,
                           range=[-leap.WRIST_HINGE_RANGE, leap.WRIST_HINGE_RANGE],
                           damping=[leap.WRIST_HINGE_DAMPING, 0, 0], armature=leap.WRIST_HINGE_ARMATURE)
    return body


def build_scenes(taskset: TaskSet, config: SceneConfig | None = None,
                 tasks: Sequence[Task] | None = None) -> list[Scene]:
    """One scene per task (default: every task of the set), in order; tasks with the same (tool, object)
    meshes share one scene."""
    config = config or SceneConfig()
    cache: dict[tuple[str, str], Scene] = {}
    scenes = []
    for task in taskset.tasks if tasks is None else tasks:
        key = (task.tool_mesh, task.object_mesh)
        if key not in cache:
            cache[key] = build_scene(taskset.assets[key[0]], taskset.assets[key[1]], config)
        scenes.append(cache[key])
    return scenes
