"""Shared test helpers: synthetic demonstrations, small task sets of real GRAB pairs, run-directory readers.

Domain data writers live beside it: `taco_fixture` (a TACO-layout dataset), `mano_fixture` (a MANO-shaped
model), `report_factory` (fake run directories for the report)."""

from __future__ import annotations

import contextlib
import csv
import functools
import tempfile
from dataclasses import replace
from pathlib import Path

import numpy as np

from bidexhd.demonstrations.format import Demonstration


def make_demo(num_frames: int = 60, fps: float = 30.0, lift_start: int = 20, seed: int = 0,
              tool_mesh: str = "grab:cubesmall", object_mesh: str = "grab:cup") -> Demonstration:
    """Hands reach two resting objects; from `lift_start` the tool rises 10 cm and moves toward the object."""
    rng = np.random.default_rng(seed)
    t = np.arange(num_frames)
    progress = np.clip((t - lift_start) / max(1, num_frames - lift_start - 10), 0.0, 1.0)[:, None]
    tool = np.array([0.15, 0.0, 0.03]) + progress * np.array([-0.05, 0.0, 0.10])
    obj = np.repeat(np.array([[-0.15, 0.0, 0.05]]), num_frames, axis=0)
    identity = np.repeat(np.array([[1.0, 0.0, 0.0, 0.0]]), num_frames, axis=0)
    tips = np.array([[0.0, 0.03, 0.0], [0.03, 0.0, 0.01], [0.03, 0.0, 0.0], [0.03, 0.0, -0.01]])
    right_wrist = tool + np.array([0.07, 0.0, 0.02])
    left_wrist = obj + np.array([-0.07, 0.0, 0.02])
    meta = {"action": "pour", "tool": "cubesmall", "object": "cup", "tool_mesh": tool_mesh,
            "object_mesh": object_mesh, "fps": fps, "source": "synthetic", "sequence": f"synthetic_{seed}",
            "mirrored": {"left": False, "right": False}, "license": "CC0 (generated in tests)"}
    return Demonstration(
        meta=meta, tool_pos=tool + rng.normal(0, 1e-4, tool.shape), tool_quat=identity.copy(),
        object_pos=obj, object_quat=identity.copy(), left_wrist_pos=left_wrist, left_wrist_quat=identity.copy(),
        right_wrist_pos=right_wrist, right_wrist_quat=identity.copy(),
        left_fingertips=left_wrist[:, None] + tips * np.array([-1, 1, 1]), right_fingertips=right_wrist[:, None] - tips,
    )


def suite_taskset_file(group: tuple[str, str, str], pairs: int, **build_config) -> Path:
    """A task-set file (in a fresh temporary folder) of the first `pairs` pairs of one default-suite group,
    from the real GRAB motions; `build_config` goes to TaskBuildConfig (splits)."""
    from bidexhd.assets.registry import AssetRegistry
    from bidexhd.datasets.task_suite import build_demonstrations, load_suite
    from bidexhd.tasks.builder import build_taskset
    from bidexhd.tasks.config import TaskBuildConfig

    definition = load_suite()
    groups = tuple(replace(g, pairs=g.pairs[:pairs]) for g in definition.groups if g.key == group)
    registry = AssetRegistry()
    demos, failures = build_demonstrations(replace(definition, groups=groups), registry, show_progress=False)
    assert not failures
    config = TaskBuildConfig(groups=[group], **build_config)
    taskset = build_taskset(demos, definition.name, registry, config, show_progress=False)
    return taskset.save(Path(tempfile.mkdtemp(prefix="bidexhd-tasks-")) / "tasks.npz")


KNIFE_GROUP = ("lift", "utensil", "shape")


@functools.cache
def knife_taskset_file(pairs: int) -> Path:
    """The first `pairs` knife pairs of (lift, utensil, shape), all Train: their objects start within 0.1 m of the
    reference, so stage 2 comes early."""
    return suite_taskset_file(KNIFE_GROUP, pairs, min_group_size_for_test=99)


@functools.cache
def knife_taskset(pairs: int):
    from bidexhd.tasks.taskset import TaskSet

    return TaskSet.load(knife_taskset_file(pairs))


def knife_env(num_envs: int = 4, **changes):
    """A `BimanualEnv` over two knife pairs (`knife_taskset_file(2)`), no reset noise, seed 3, `changes` to its
    EnvConfig."""
    from bidexhd.sim.env import BimanualEnv
    from bidexhd.sim.env_config import EnvConfig

    taskset = knife_taskset(2)
    return BimanualEnv(taskset, num_envs, nthread=1, config=EnvConfig(object_noise=0.0, seed=3, **changes),
                       tasks=taskset.tasks)


def hold_actions(env) -> dict:
    """Absolute actions whose joint targets are the current ones: the hands hold their pose."""
    scaled = (2 * (env.targets - env._low) / (env._high - env._low) - 1).clamp(-1, 1)
    return {"left": scaled[:, :22], "right": scaled[:, 22:]}


@contextlib.contextmanager
def fused_and_torch(make_env, **changes):
    """A fused-step and a torch-step env from `make_env(fused_cpu_step=…, **changes)`, closed afterwards."""
    envs = [make_env(fused_cpu_step=fused, **changes) for fused in (True, False)]
    try:
        yield envs
    finally:
        for env in envs:
            env.close()


def read_metrics_rows(run_dir: Path) -> list[dict]:
    """A run directory's metrics.csv, one dict of strings per iteration."""
    with (Path(run_dir) / "metrics.csv").open() as f:
        return list(csv.DictReader(f))


def assert_fused_matches_torch(envs, steps: int, seed: int, generator_seed: int, outputs: int = 1) -> list:
    """Reset a fused and a torch `BimanualEnv` (in that order) alike and step them with the same random actions:
    their first `outputs` step outputs (observations, rewards, terminated, truncated) and `reference_next` must agree
    at every step. Returns the torch env's infos."""
    import torch

    first = [env.reset(seed=seed)[0] for env in envs]
    torch.testing.assert_close(first[0]["left"], first[1]["left"], atol=2e-5, rtol=1e-5)
    np.testing.assert_allclose(envs[0].reference_next, envs[1].reference_next)
    generator, infos = torch.Generator().manual_seed(generator_seed), []
    for step in range(steps):
        actions = {s: torch.rand(envs[0].num_envs, 22, generator=generator) * 2 - 1 for s in ("left", "right")}
        out = [env.step(actions) for env in envs]
        for k in range(outputs):
            for side in ("left", "right"):
                torch.testing.assert_close(out[0][k][side], out[1][k][side], atol=2e-4, rtol=1e-4,
                                           msg=lambda m, t=step, o=k: f"step {t} output {o}: {m}")
        np.testing.assert_allclose(envs[0].reference_next, envs[1].reference_next, atol=1e-6)
        if "episode" in out[1][4]:
            for key, value in out[1][4]["episode"].items():
                torch.testing.assert_close(out[0][4]["episode"][key], value)
        for name in ("step", "reach_step", "stage2"):
            assert torch.equal(getattr(envs[0].stages, name), getattr(envs[1].stages, name)), (step, name)
        infos.append(out[1][4])
    return infos
