"""The bimanual MuJoCo scene: structure, contacts, resting objects, palm frames, batching signature."""

from __future__ import annotations

from dataclasses import replace

import mujoco
import numpy as np
import pytest
from mujoco import rollout

from bidexhd.datasets.task_suite import build_demonstrations, load_suite
from bidexhd.demonstrations.hand_frame import hand_frame_from_keypoints
from bidexhd.sim import leap_constants as leap
from bidexhd.sim.leap_hand import SIDE_BIT, palm_frame
from bidexhd.sim.scene import PALM_DOWN, SceneConfig, build_scene, build_scenes
from bidexhd.tasks.builder import build_taskset
from bidexhd.tasks.config import TaskBuildConfig
from bidexhd.utils.rotations import quat_to_matrix

ITERS = 1000
GROUPS = [("pour", "vessel", "vessel"), ("lift", "utensil", "shape")]


@pytest.fixture(scope="module")
def taskset(registry):
    definition = load_suite()
    groups = tuple(replace(g, pairs=g.pairs[:2]) for g in definition.groups if g.key in GROUPS)
    demos, failures = build_demonstrations(replace(definition, groups=groups), registry, show_progress=False)
    assert not failures
    return build_taskset(demos, definition.name, registry, TaskBuildConfig(groups=GROUPS), show_progress=False)


@pytest.fixture(scope="module")
def scenes(taskset):
    return {(emb, col): build_scene(taskset.assets[taskset.tasks[0].tool_mesh],
                                    taskset.assets[taskset.tasks[0].object_mesh],
                                    SceneConfig(embodiment=emb, hand_colliders=col))
            for emb in ("floating", "arm") for col in ("primitive", "mesh")}


def side_of_geom(model: mujoco.MjModel) -> list[str | None]:
    names = [model.body(model.geom_bodyid[g]).name for g in range(model.ngeom)]
    return [next((s for s, p in leap.PREFIX.items() if n.startswith(p)), None) for n in names]


@pytest.mark.parametrize("embodiment", ["floating", "arm"])
def test_actuators_order_and_ranges(scenes, embodiment):
    scene = scenes[(embodiment, "primitive")]
    model = scene.model
    assert model.nu == 2 * leap.SIDE_DOF
    first = leap.WRIST_JOINTS if embodiment == "floating" else tuple(f"arm_joint{i}" for i in range(1, 7))
    for side, index in scene.sides.items():
        assert index.actuator_ids.shape == (leap.SIDE_DOF,) and index.ctrl_range.shape == (leap.SIDE_DOF, 2)
        joints = [model.joint(model.actuator_trnid[a, 0]).name for a in index.actuator_ids]
        assert joints == [f"{leap.PREFIX[side]}{j}" for j in (*first, *leap.HAND_JOINTS)]
        jnt_ids = model.actuator_trnid[index.actuator_ids, 0]
        np.testing.assert_allclose(index.ctrl_range, model.jnt_range[jnt_ids])
        np.testing.assert_array_equal(index.qpos_adr, model.jnt_qposadr[jnt_ids])
        np.testing.assert_allclose(index.ctrl_range[6], [-0.314, 2.23])  # if_mcp
        np.testing.assert_allclose(index.ctrl_range[-1], [-1.34, 1.88])  # th_ipl
        assert model.body_gravcomp[model.jnt_bodyid[jnt_ids]].min() == 1.0
    assert scene.left.actuator_ids[0] == 0 and scene.right.actuator_ids[0] == leap.SIDE_DOF


@pytest.mark.parametrize("colliders", ["primitive", "mesh"])
def test_no_hand_self_contacts(scenes, colliders):
    scene = scenes[("floating", colliders)]
    model, data = scene.model, mujoco.MjData(scene.model)
    sides = side_of_geom(model)
    rng = np.random.default_rng(0)
    contacts = 0
    for step in range(150):
        if step % 10 == 0:
            for index in scene.sides.values():
                hand = index.actuator_ids[6:]
                data.ctrl[hand] = rng.uniform(*model.actuator_ctrlrange[hand].T)
        mujoco.mj_step(model, data)
        for c in data.contact[: data.ncon]:
            s1, s2 = sides[c.geom1], sides[c.geom2]
            assert s1 is None or s1 != s2, (model.geom(c.geom1).name, model.geom(c.geom2).name)
        contacts += data.ncon
    assert contacts > 0  # the objects rest on the table throughout


def test_contact_bits_allow_the_pairs_that_matter(scenes):
    model = scenes[("floating", "primitive")].model

    def collides(a: str, b: str) -> bool:
        ga, gb = model.geom(a).id, model.geom(b).id
        contype, conaffinity = model.geom_contype, model.geom_conaffinity
        return bool(contype[ga] & conaffinity[gb] or contype[gb] & conaffinity[ga])

    assert collides("rh_if_tip_capsule", "tool_piece0") and collides("lh_th_tip_capsule", "object_piece0")
    assert collides("rh_palm_collision_1", "table") and collides("rh_if_tip_capsule", "lh_if_tip_capsule")
    assert collides("tool_piece0", "object_piece0") and collides("tool_piece0", "table")
    assert not collides("rh_if_tip_capsule", "rh_th_tip_capsule") and not collides("rh_if_tip", "tool_piece0")
    assert not collides("tool_visual", "table")
    assert SIDE_BIT["left"] != SIDE_BIT["right"]


@pytest.mark.parametrize("embodiment", ["floating", "arm"])
def test_objects_rest_on_the_table(taskset, embodiment):
    for task in taskset.tasks[:: max(1, len(taskset.tasks) // 3)]:
        tool, obj = taskset.assets[task.tool_mesh], taskset.assets[task.object_mesh]
        scene = build_scene(tool, obj, SceneConfig(embodiment=embodiment))
        model, data = scene.model, mujoco.MjData(scene.model)
        mujoco.mj_forward(model, data)
        for index, asset in ((scene.right, tool), (scene.left, obj)):
            lowest = data.xpos[index.object_body_id][2] + asset.lowest_z(np.array([1.0, 0, 0, 0]))
            assert lowest == pytest.approx(scene.table_height, abs=1e-6)
        start = data.xpos[[scene.left.object_body_id, scene.right.object_body_id]].copy()
        for _ in range(round(1.0 / model.opt.timestep)):
            mujoco.mj_step(model, data)
        drift = np.linalg.norm(data.xpos[[scene.left.object_body_id, scene.right.object_body_id]] - start, axis=1)
        assert drift.max() < 0.01, (task.task_id, drift)
        assert np.abs(data.qvel).max() < 0.05


@pytest.mark.parametrize("embodiment", ["floating", "arm"])
def test_palm_frame_convention(scenes, embodiment):
    scene = scenes[(embodiment, "primitive")]
    model, data = scene.model, mujoco.MjData(scene.model)
    mujoco.mj_forward(model, data)
    for side, index in scene.sides.items():
        rot = data.site_xmat[index.palm_site_id].reshape(3, 3)
        np.testing.assert_allclose(rot, PALM_DOWN, atol=1e-6)  # fingers +y, palm down at q = 0
        palm = data.site_xpos[index.palm_site_id]
        tips = data.site_xpos[index.tip_site_ids]
        fingers = tips[1:].mean(0) - palm
        assert fingers @ rot[:, 0] / np.linalg.norm(fingers) > 0.95  # x toward the fingertips
        # The frame follows the keypoint rule, recomputed from the composite model's bodies.
        p = leap.PREFIX[side]
        knuckles = [data.xpos[model.body(f"{p}{b}").id] for b in leap.KNUCKLE_BODIES]
        wrist = 2 * palm - knuckles[1]
        np.testing.assert_allclose(quat_to_matrix(hand_frame_from_keypoints(wrist, *knuckles, side)), rot, atol=1e-6)
        # z out of the palm: flexing the fingers moves the tips along +z of the palm frame.
        bent = mujoco.MjData(model)
        bent.qpos[index.qpos_adr[[6, 10, 14, 18]]] = 1.2  # index, middle, ring MCP and thumb CMC
        mujoco.mj_kinematics(model, bent)
        moved = (bent.site_xpos[index.tip_site_ids] - tips) @ rot[:, 2]
        assert (moved > 0.02).all(), moved
        # Chirality: the palm frame's y points from index to ring on the right hand, ring to index on the left.
        across = (knuckles[2] - knuckles[0]) @ rot[:, 1]
        assert across > 0 if side == "right" else across < 0


def test_palm_constants_match_the_calibration():
    for side in leap.SIDES:
        frame = palm_frame(side)
        np.testing.assert_allclose(frame.pos, leap.PALM_CENTRE[side], atol=1e-4)
        np.testing.assert_allclose(np.abs(frame.quat), [1, 0, 0, 0], atol=1e-6)


def test_floating_start_pose(scenes):
    scene = scenes[("floating", "primitive")]
    data = mujoco.MjData(scene.model)
    mujoco.mj_forward(scene.model, data)
    for side, sign in (("left", -1), ("right", 1)):
        palm = data.site_xpos[scene.sides[side].palm_site_id]
        np.testing.assert_allclose(palm, [sign * 0.3, 0.3, scene.table_height + 0.25], atol=1e-9)


def test_sensors_match_the_state(scenes):
    scene = scenes[("arm", "primitive")]
    model, data = scene.model, mujoco.MjData(scene.model)
    data.qpos[:] = scene.initial_qpos
    data.qvel[:] = np.random.default_rng(1).normal(scale=0.1, size=model.nv)
    mujoco.mj_forward(model, data)
    s = lambda name: data.sensordata[scene.sensor_slices[name]]  # noqa: E731
    assert model.nsensordata == sum(sl.stop - sl.start for sl in scene.sensor_slices.values()) == 64
    for side, index in scene.sides.items():
        np.testing.assert_allclose(s(f"{side}_palm_pos"), data.site_xpos[index.palm_site_id])
        for k in range(4):
            np.testing.assert_allclose(s(f"{side}_tip{k}_pos"), data.site_xpos[index.tip_site_ids[k]])
        q, v = index.object_qpos_adr, index.object_dof_adr
        np.testing.assert_allclose(s(f"{side}_obj_pos"), data.qpos[q: q + 3])
        np.testing.assert_allclose(s(f"{side}_obj_quat"), data.qpos[q + 3: q + 7])
        np.testing.assert_allclose(s(f"{side}_obj_angvel"), data.qvel[v + 3: v + 6], atol=1e-12)


def test_same_signature_across_tasks_and_rollout(taskset):
    pairs = sorted({(t.tool_mesh, t.object_mesh) for t in taskset.tasks})[:3]
    scenes = [build_scene(taskset.assets[a], taskset.assets[b]) for a, b in pairs]
    first = scenes[0]
    assert len({s.model.ngeom for s in scenes}) > 1  # really different objects
    for scene in scenes[1:]:
        assert scene.size_signature == first.size_signature
        assert scene.sensor_slices == first.sensor_slices
        np.testing.assert_array_equal(scene.initial_qpos[: 2 * leap.SIDE_DOF], 0.0)
        for side in leap.SIDES:
            a, b = scene.sides[side], first.sides[side]
            for key, value in vars(a).items():
                np.testing.assert_array_equal(value, vars(b)[key], err_msg=key)
    models = [s.model for s in scenes]
    state = np.stack([_state(s) for s in scenes])
    control = np.zeros((len(models), 5, models[0].nu))
    states, sensors = rollout.rollout(models, [mujoco.MjData(models[0])], state, control)
    assert states.shape[:2] == (len(models), 5) and sensors.shape == (len(models), 5, first.model.nsensordata)


def _state(scene) -> np.ndarray:
    data = mujoco.MjData(scene.model)
    spec = mujoco.mjtState.mjSTATE_FULLPHYSICS
    out = np.zeros(mujoco.mj_stateSize(scene.model, spec))
    mujoco.mj_getState(scene.model, data, out, spec)
    return out


def test_object_mass_and_inertia(taskset, scenes):
    scene = scenes[("floating", "primitive")]
    task = taskset.tasks[0]
    for index, mesh in ((scene.right, task.tool_mesh), (scene.left, task.object_mesh)):
        assert scene.model.body_mass[index.object_body_id] == pytest.approx(taskset.assets[mesh].mass)
        inertia = scene.model.body_inertia[index.object_body_id]
        assert (inertia > 0).all() and inertia.max() < 2 * (inertia.sum() - inertia.max())


def test_build_scenes_shares_models_per_pair(taskset):
    scenes = build_scenes(taskset)
    assert len(scenes) == len(taskset.tasks)
    for task, scene in zip(taskset.tasks, scenes, strict=True):
        assert (scene.tool_mesh, scene.object_mesh) == (task.tool_mesh, task.object_mesh)
    assert len({id(s) for s in scenes}) == len({(t.tool_mesh, t.object_mesh) for t in taskset.tasks})


def test_primitive_and_mesh_colliders_touch_the_table_alike(scenes):
    """Lower both palms onto the table: both collider sets stop the hand at about the same height."""
    heights, kinds = {}, {}
    for colliders in ("primitive", "mesh"):
        scene = scenes[("floating", colliders)]
        model, data = scene.model, mujoco.MjData(scene.model)
        for index in scene.sides.values():
            data.ctrl[index.actuator_ids[2]] = -0.3  # wrist z: 5 cm below the table top
        for _ in range(200):
            mujoco.mj_step(model, data)
        heights[colliders] = data.site_xpos[scene.right.palm_site_id][2] - scene.table_height
        hand = [c for c in data.contact[: data.ncon] if model.geom(c.geom2).name.startswith("rh_")
                or model.geom(c.geom1).name.startswith("rh_")]
        assert hand, colliders
        kinds[colliders] = {model.geom_type[g] for c in hand for g in (c.geom1, c.geom2)} - {mujoco.mjtGeom.mjGEOM_BOX}
    assert mujoco.mjtGeom.mjGEOM_MESH in kinds["mesh"]
    assert abs(heights["primitive"] - heights["mesh"]) < 0.01, heights
    assert 0.0 < heights["primitive"] < 0.08


def test_arm_reaches_above_the_objects_palm_down(scenes):
    """Damped least-squares IK on the 6 arm joints: palm down, fingers forward, 10-30 cm above the table
    over each object's start position (the straight-arm mounting reaches down to about 8 cm so)."""
    scene = scenes[("arm", "primitive")]
    model, data = scene.model, mujoco.MjData(scene.model)
    jac_pos, jac_rot = np.zeros((3, model.nv)), np.zeros((3, model.nv))
    for index in scene.sides.values():
        qpos, dofs = index.qpos_adr[:6], index.dof_adr[:6]
        low, high = index.ctrl_range[:6].T
        start = scene.initial_qpos[index.object_qpos_adr: index.object_qpos_adr + 3]
        for height in (0.1, 0.2, 0.3):
            data.qpos[:] = scene.initial_qpos
            target = np.array([start[0], start[1], scene.table_height + height])
            for _ in range(200):
                mujoco.mj_kinematics(model, data)
                mujoco.mj_comPos(model, data)
                rot = data.site_xmat[index.palm_site_id].reshape(3, 3)
                error = np.concatenate([target - data.site_xpos[index.palm_site_id],
                                        0.5 * np.cross(rot.T, PALM_DOWN.T).sum(0)])
                mujoco.mj_jacSite(model, data, jac_pos, jac_rot, index.palm_site_id)
                jac = np.vstack([jac_pos[:, dofs], jac_rot[:, dofs]])
                step = jac.T @ np.linalg.solve(jac @ jac.T + 1e-3 * np.eye(6), error)
                data.qpos[qpos] = np.clip(data.qpos[qpos] + step, low, high)
            assert np.linalg.norm(error[:3]) < 0.005 and np.linalg.norm(error[3:]) < 0.01, (index.name, height, error)
