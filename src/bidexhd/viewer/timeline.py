"""What the viewer shows at each timeline step of one task: robot qpos, demonstration frame, readout values.

With a recording, a step is a recorded control step of its first episode: the robot and objects at the recorded
qpos, the demonstration at the frame being tracked (stage 2) or played up to the reference frame at the
demonstration's rate (stage 1). Without one, a step is a demonstration frame and the robot rests at the scene's
initial pose.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from bidexhd.algorithms.rollout import Recording
from bidexhd.sim.scene import Scene
from bidexhd.tasks.taskset import Task


@dataclass(frozen=True)
class Timeline:
    qpos: np.ndarray
    """(T, nq) robot and objects per step."""
    demo_frame: np.ndarray
    """(T,) int: the demonstration frame shown at each step."""
    fps: float
    """Steps per second of real time."""
    recording: Recording | None
    """The recording the steps come from, if any."""

    @property
    def steps(self) -> int:
        return len(self.qpos)

    def readout(self, step: int) -> str:
        """Markdown: stage, r1/r2 state per threshold and each reward term per side at `step`."""
        if self.recording is None:
            return f"demonstration frame {self.demo_frame[step]} (no rollout loaded)"
        a, m = self.recording.arrays, self.recording.manifest
        stage = 2 if a["stage2"][0, step] else 1
        lines = [f"**{m['policy']}** · step {step} / {self.steps - 1} · **stage {stage}**"
                 + (f" (tracking index {a['tracking_index'][0, step]})" if stage == 2 else "")]
        for k, eps in enumerate(m["thresholds"]):
            lines.append(f"ε {eps:g}: r1 {'met' if a['r1'][0, step, k] else 'not yet'}, "
                         f"tracked indices hit {a['r2_hits'][0, step, k]}")
        final = m["episode_metrics"][0]
        if final:
            lines.append("episode: " + ", ".join(f"{k} {v:.2f}" for k, v in final.items()))
        for term in self.recording.reward_terms:
            left, right = a[f"reward.{term}"][0, step]
            lines.append(f"`{term}` left {left:.3f} · right {right:.3f}")
        return "  \n".join(lines)


def build_timeline(scene: Scene, task: Task, recording: Recording | None) -> Timeline:
    if recording is None:
        frames = np.arange(task.num_frames)
        return Timeline(np.repeat(scene.initial_qpos[None], len(frames), 0), frames, task.fps, None)
    length = int(recording.arrays["lengths"][0])
    fps = float(recording.manifest["fps"])
    approach = np.minimum(np.round(np.arange(length) * task.fps / fps).astype(int), task.reference)
    tracked = task.reference + recording.arrays["tracking_index"][0, :length]
    frames = np.where(recording.arrays["stage2"][0, :length], tracked, approach)
    return Timeline(recording.arrays["qpos"][0, :length], np.minimum(frames, task.num_frames - 1), fps, recording)
