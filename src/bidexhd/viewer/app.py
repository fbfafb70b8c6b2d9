"""`Viewer`: one task of a task set in the browser (viser), with the demonstration, references and a rollout.

Scene nodes, each layer a top-level frame that its toggle shows or hides:
    /table, /hands/<body>, /objects/<body>   MuJoCo meshes, bodies posed from the step's qpos (mj_kinematics)
    /demonstration/keypoints, /demonstration/object_paths   human wrists and fingertips at the step's frame;
                                                            the tool's and object's whole demonstrated paths
    /reference_hands/palm_paths              the retargeted reference palms over the episode (residual mode's)
    /grasp/centres, /grasp/x0_object, /grasp/x0_tool   grasp centres on the posed objects; reference poses x̂_0
    /rollout/reference, /rollout/object_paths   the recorded reference targets at the step; the objects' recorded
                                                paths
Controls: timeline slider, play/pause, speed, task picker, one checkbox per layer, and a readout of the step.
"""

from __future__ import annotations

import threading
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

from bidexhd.algorithms.rollout import Recording
from bidexhd.sim.leap_constants import HANDED_OBJECT
from bidexhd.sim.scene import Scene, build_scenes
from bidexhd.sim.wrist_chart import with_charts
from bidexhd.tasks.taskset import TaskSet
from bidexhd.utils.rotations import quat_to_matrix
from bidexhd.viewer.geometry import body_poses, geom_meshes
from bidexhd.viewer.timeline import Timeline, build_timeline

LAYERS = ("table", "hands", "objects", "demonstration", "reference_hands", "grasp", "rollout")
SIDES = ("left", "right")
SIDE_RGB = {"left": (40, 110, 240), "right": (245, 140, 25)}


class Viewer:
    def __init__(self, taskset: TaskSet, taskset_path: str | Path, task_id: str, *, recording: Recording | None = None,
                 host: str = "127.0.0.1", port: int = 8080, reference_hands: bool = True):
        import viser

        self.taskset, self.taskset_path, self.recording = taskset, str(taskset_path), recording
        self.show_reference_hands = reference_hands
        if recording is not None:
            recording.check_taskset(taskset, taskset_path)
        task = taskset.task(task_id)  # a missing id fails before the server starts
        self.server = viser.ViserServer(host=host, port=port, verbose=False)
        self.server.scene.set_up_direction("+z")
        self._stop = threading.Event()
        self._build_gui([t.task_id for t in taskset.tasks], task.task_id)
        self.load_task(task.task_id)
        self._player = threading.Thread(target=self._play_loop, daemon=True)
        self._player.start()

    @property
    def url(self) -> str:
        return f"http://{self.server.get_host()}:{self.server.get_port()}"

    # ---- task content -------------------------------------------------------------------------------
    def load_task(self, task_id: str) -> None:
        """Show another task; the recording stays only if it was recorded on it."""
        task = self.taskset.task(task_id)
        recording = self.recording if self.recording and self.recording.manifest["task_id"] == task_id else None
        config = recording.scene_config() if recording else None
        self.task = task
        self.scene: Scene = build_scenes(self.taskset, config, [task])[0]
        if recording is not None:  # its qpos are angles about the hinge axes the env ran on
            self.scene = replace(self.scene, model=with_charts(self.scene.model, recording.wrist_chart()))
        self.timeline: Timeline = build_timeline(self.scene, task, recording)
        for layer in LAYERS:
            self.server.scene.remove_by_name(f"/{layer}")
        self.layers = {layer: self.server.scene.add_frame(f"/{layer}", show_axes=False) for layer in LAYERS}
        self._add_bodies()
        self._add_demonstration()
        self._add_references()
        self._add_rollout_paths()
        for layer, box in self.toggles.items():
            self.layers[layer].visible = box.value
        self._aim_camera()
        self.slider.max = self.timeline.steps - 1
        self.slider.value = 0
        self.set_step(0)

    def _aim_camera(self) -> None:
        """From behind the hands and above, at the middle of the objects' start and reference positions."""
        trajectory = self.task.trajectory
        centre = np.mean([trajectory[f"{role}_pos"][self.task.reference] for role in ("object", "tool")], axis=0)
        self.server.initial_camera.look_at = centre
        self.server.initial_camera.position = centre + np.array([0.0, -0.75, 0.6])

    def _add_bodies(self) -> None:
        model = self.scene.model
        objects = {self.scene.left.object_body_id, self.scene.right.object_body_id}
        self.body_nodes = {}
        for mesh in geom_meshes(model):
            layer = "table" if mesh.body == 0 else "objects" if mesh.body in objects else "hands"
            parent = f"/{layer}" if mesh.body == 0 else f"/{layer}/{model.body(mesh.body).name}"
            if mesh.body and mesh.body not in self.body_nodes:
                self.body_nodes[mesh.body] = self.server.scene.add_frame(parent, show_axes=False)
            self.server.scene.add_mesh_simple(f"{parent}/{mesh.name}", mesh.vertices, mesh.faces, color=mesh.rgb)

    def _add_demonstration(self) -> None:
        trajectory = self.task.trajectory
        paths = [trajectory["object_pos"], trajectory["tool_pos"]]
        self.server.scene.add_line_segments("/demonstration/object_paths", _segments(paths),
                                            colors=_segment_colours(paths), thickness=0.004)
        self.keypoints = self.server.scene.add_point_cloud("/demonstration/keypoints", self._keypoints(0),
                                                           colors=(220, 30, 60), point_size=0.012,
                                                           point_shape="circle")

    def _keypoints(self, frame: int) -> np.ndarray:
        trajectory = self.task.trajectory
        return np.concatenate([np.concatenate([trajectory[f"{side}_wrist_pos"][frame][None],
                                               trajectory[f"{side}_fingertips"][frame]]) for side in SIDES])

    def _add_references(self) -> None:
        trajectory, reference = self.task.trajectory, self.task.reference
        for side in SIDES:
            role = HANDED_OBJECT[side]
            self.server.scene.add_frame(f"/grasp/x0_{role}", axes_length=0.06, axes_radius=0.003,
                                        position=trajectory[f"{role}_pos"][reference],
                                        wxyz=trajectory[f"{role}_quat"][reference])
        self.centres = self.server.scene.add_point_cloud("/grasp/centres", np.zeros((2, 3)), colors=(30, 200, 90),
                                                         point_size=0.016, point_shape="diamond")
        palms = self._reference_palm_paths() if self.show_reference_hands else []
        if palms:
            self.server.scene.add_line_segments("/reference_hands/palm_paths", _segments(palms),
                                                colors=_segment_colours(palms), thickness=0.003)

    def _reference_palm_paths(self) -> list[np.ndarray]:
        """The residual reference's palm positions per side over a whole episode; [] when the task has none."""
        from bidexhd.sim.env_config import EnvConfig
        from bidexhd.sim.reference_hands import reference_hands

        config = EnvConfig(scene=self.scene.config)  # the env's default clock, which its reference plays at
        reference = reference_hands(self.taskset, self.task, self.scene, f=config.tracking_frequency(self.task.fps))
        if not reference.valid:
            return []
        rows = np.concatenate([reference.stage1, reference.track])
        scene = replace(self.scene, model=with_charts(self.scene.model, reference.wrist_chart))  # its hinge axes
        paths = []
        for s, side in enumerate(SIDES):
            index = scene.sides[side]
            qpos = np.repeat(scene.initial_qpos[None], len(rows), 0)
            qpos[:, index.qpos_adr] = rows[:, s]
            paths.append(np.stack([_site_position(scene, q, index.palm_site_id) for q in qpos[::2]]))
        return paths

    def _add_rollout_paths(self) -> None:
        recording = self.timeline.recording
        self.rollout_reference = None
        if recording is None:
            return
        qpos = self.timeline.qpos
        paths = [qpos[:, adr:adr + 3] for adr in (self.scene.left.object_qpos_adr, self.scene.right.object_qpos_adr)]
        self.server.scene.add_line_segments("/rollout/object_paths", _segments(paths),
                                            colors=_segment_colours(paths), thickness=0.006)
        self.rollout_reference = self.server.scene.add_point_cloud(
            "/rollout/reference", recording.arrays["reference_pos"][0, 0], colors=(250, 220, 0), point_size=0.02,
            point_shape="sparkle")

    # ---- the timeline -------------------------------------------------------------------------------
    def set_step(self, step: int) -> None:
        """Pose everything at timeline step `step` (what the slider does)."""
        step = int(np.clip(step, 0, self.timeline.steps - 1))
        positions, quats = body_poses(self.scene.model, self.timeline.qpos[step])
        with self.server.atomic():
            for body, node in self.body_nodes.items():
                node.position, node.wxyz = positions[body], quats[body]
            self.keypoints.points = self._keypoints(int(self.timeline.demo_frame[step])).astype(np.float32)
            self.centres.points = self._grasp_centres(positions, quats).astype(np.float32)
            if self.rollout_reference is not None:
                self.rollout_reference.points = self.timeline.recording.arrays["reference_pos"][0, step].astype(
                    np.float32)
        self.readout.content = self.timeline.readout(step)
        self.step = step

    def _grasp_centres(self, positions: np.ndarray, quats: np.ndarray) -> np.ndarray:
        centres = []
        for side in SIDES:
            body = self.scene.sides[side].object_body_id
            local = self.task.centres[f"{HANDED_OBJECT[side]}_grasp_centre"]
            centres.append(positions[body] + quat_to_matrix(quats[body]) @ local)
        return np.stack(centres)

    def _build_gui(self, task_ids: list[str], task_id: str) -> None:
        gui = self.server.gui
        self.task_picker = gui.add_dropdown("Task", task_ids, initial_value=task_id)
        self.slider = gui.add_slider("Step", min=0, max=1, step=1, initial_value=0)
        self.playing = gui.add_checkbox("Play", initial_value=False)
        self.speed = gui.add_slider("Speed", min=0.1, max=4.0, step=0.1, initial_value=1.0)
        with gui.add_folder("Layers"):
            self.toggles = {layer: gui.add_checkbox(layer.replace("_", " "), initial_value=True) for layer in LAYERS}
        self.readout = gui.add_markdown("")
        self.slider.on_update(lambda _: self.set_step(self.slider.value))
        self.task_picker.on_update(lambda _: self.load_task(self.task_picker.value))
        for layer, box in self.toggles.items():
            box.on_update(lambda _, layer=layer, box=box: setattr(self.layers[layer], "visible", box.value))

    def _play_loop(self) -> None:
        while not self._stop.is_set():
            if self.playing.value and self.timeline.steps > 1:
                self.slider.value = (self.slider.value + 1) % self.timeline.steps  # on_update poses the scene
                time.sleep(1.0 / (self.timeline.fps * self.speed.value))
            else:
                time.sleep(0.05)

    def stop(self) -> None:
        self._stop.set()
        self.server.stop()


def _segments(paths: list[np.ndarray]) -> np.ndarray:
    """Consecutive points of each path as (N, 2, 3) line segments."""
    return np.concatenate([np.stack([p[:-1], p[1:]], axis=1) for p in paths if len(p) > 1]).astype(np.float32)


def _segment_colours(paths: list[np.ndarray]) -> np.ndarray:
    """Per segment and end (N, 2, 3): left side's paths blue, right side's orange (paths come left, right)."""
    colours = [np.full((len(p) - 1, 2, 3), SIDE_RGB[side]) for p, side in zip(paths, SIDES, strict=True) if len(p) > 1]
    return np.concatenate(colours).astype(np.uint8)


def _site_position(scene: Scene, qpos: np.ndarray, site: int) -> np.ndarray:
    import mujoco

    data = mujoco.MjData(scene.model)
    data.qpos[:] = qpos
    mujoco.mj_kinematics(scene.model, data)
    return data.site_xpos[site].copy()


def start_viewer(taskset_path: str | Path, task_id: str, **options) -> Viewer:
    """Load the task set, check the port is free (viser would silently take the next one), start the viewer."""
    from bidexhd.viewer.ports import require_free_port

    require_free_port(options.get("host", "127.0.0.1"), options.get("port", 8080))
    taskset = TaskSet.load(taskset_path)
    if task_id not in {t.task_id for t in taskset.tasks}:
        raise ValueError(f"no task '{task_id}' in task set {taskset_path}")
    return Viewer(taskset, taskset_path, task_id, **options)

