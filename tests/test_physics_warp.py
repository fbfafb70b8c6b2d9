"""MuJoCo Warp backend on Warp's CPU device: the batched scene, CPU-vs-Warp agreement, resets, buffer overflow.

Warp compiles its kernels on first use (about 1.5 min on 2 cores, then cached in ~/.cache/warp), so every
test that steps Warp is marked slow and they share one module-scoped environment where they can.
"""

from __future__ import annotations

import functools
import json
from dataclasses import replace
from pathlib import Path

import mujoco
import numpy as np
import pytest
import torch

from bidexhd.sim.env import BimanualEnv
from bidexhd.sim.env_config import EnvConfig
from bidexhd.sim.physics_assist import AssistConfig
from bidexhd.sim.scene import build_scenes
from bidexhd.sim.scene_batched import build_batched_scene
from bidexhd.sim.warp_config import WarpConfig
from bidexhd.tasks.taskset import TaskSet
from factories import suite_taskset_file

GROUP = ("inspect", "shape", "figure")
NUM_ENVS = 3  # two tasks: world 2 runs task 0 again (row = world mod rows)
CONFIG = EnvConfig(object_noise=0.0)  # worlds 0 and 2 start identically, and contacts begin on cue
FREE_STEPS, CONTACT_STEPS = 24, 36
"""`reach_actions`: the hands touch nothing for the first 24 steps (the objects only rest on the table), then
press on and grasp their objects. Tolerances are 2-8x what this rollout measured (float32 MuJoCo Warp vs
float64 MuJoCo, Warp's CPU device; numbers in docs/simulation.md)."""
FREE_TOL = {"joint": 1e-5, "object": 1e-3, "reward": 3e-3, "contacts": 0.05}
# measured: 2.5e-6 (scaled joints), 1.4e-4 m, 5.8e-4, 1.4 %
CONTACT_TOL = {"joint_p95": 0.15, "joint_median": 1e-3, "object": 0.04, "reward_mean": 0.05, "contacts": 0.2}
# measured: joint p95 0.065, median 1e-4 (scaled to [-1, 1]; the max, 0.85, is one finger slipping
# differently), object 0.018 m, mean reward 0.021, contact totals 3.6-9.8 % apart


@functools.cache
def tiny_taskset_file() -> Path:
    """Two inspect tasks whose objects have different meshes and piece counts (duck: 3 pieces, apple: 2)."""
    return suite_taskset_file(GROUP, 2, min_group_size_for_test=99)


@pytest.fixture(scope="module")
def taskset() -> TaskSet:
    return TaskSet.load(tiny_taskset_file())


def reach_actions(steps: int, num_envs: int) -> list[dict[str, torch.Tensor]]:
    """Both palms move over their objects and down onto them (wrist slides ±0.5 m over [-1, 1]), then the
    fingers close: the rollout has hand-object and object-table contacts, not just free motion."""
    ramp = torch.clamp(torch.arange(steps, dtype=torch.float32) / (0.6 * steps), 0.0, 1.0)[:, None, None]
    close = torch.clamp(torch.arange(steps, dtype=torch.float32) / steps * 3 - 1.5, 0.0, 1.0)[:, None, None]
    wrist = torch.tensor([0.2, 0.4, -0.36, 0.0, 0.0, 0.0])
    left = torch.cat([ramp * wrist, close * 0.6 * torch.ones(16)], dim=2).expand(steps, num_envs, 22)
    right = torch.cat([ramp * wrist * torch.tensor([-1.0, 1, 1, 1, 1, 1]), close * 0.6 * torch.ones(16)], dim=2)
    return [{"left": left[k], "right": right[k].expand(num_envs, 22)} for k in range(steps)]


def test_batched_scene_keeps_the_cpu_layout_and_marks_absent_pieces(taskset):
    batched = build_batched_scene(taskset, tasks=taskset.tasks)
    cpu = build_scenes(taskset, tasks=taskset.tasks)
    assert batched.scene.sensor_slices == cpu[0].sensor_slices
    for side in ("left", "right"):
        assert np.array_equal(batched.scene.sides[side].qpos_adr, cpu[0].sides[side].qpos_adr)
        assert batched.scene.sides[side].object_qpos_adr == cpu[0].sides[side].object_qpos_adr
    # each row starts where its own CPU scene does (objects resting at their own heights)
    assert np.allclose(batched.initial_qpos, np.stack([s.initial_qpos for s in cpu]), atol=1e-9)
    pieces = [len(taskset.assets[t.object_mesh].convex_pieces) for t in taskset.tasks]
    assert pieces == [3, 2]
    assert batched.absent_geoms.sum(1).tolist() == [0, 1]
    model = batched.scene.model
    object_mass = [m.body_mass[m.body("object").id] for m in batched.row_models]
    assert object_mass[0] != object_mass[1]
    assert all(m.ngeom == model.ngeom and m.nmesh == model.nmesh for m in batched.row_models)


@pytest.mark.slow
def test_device_model_holds_one_row_per_task(taskset):
    from bidexhd.sim.physics_warp import per_world_model

    batched = build_batched_scene(taskset, tasks=taskset.tasks)
    model = per_world_model(batched)
    dataid = model.geom_dataid.numpy()
    assert dataid.shape == (2, batched.scene.model.ngeom)
    assert (dataid[batched.absent_geoms] == -1).all() and (dataid[~batched.absent_geoms] >= -1).all()
    body = batched.scene.model.body("object").id
    masses = model.body_mass.numpy()[:, body]
    assert np.allclose(masses, [m.body_mass[body] for m in batched.row_models])


@pytest.fixture(scope="module")
def warp_env(taskset):
    env = BimanualEnv(taskset, NUM_ENVS, backend="warp", config=CONFIG, tasks=taskset.tasks)
    yield env
    env.close()


def cpu_contact_counts(env: BimanualEnv) -> list[int]:
    counts = []
    for world, model in enumerate(env.physics.models):
        data = mujoco.MjData(model)
        mujoco.mj_setState(model, data, env.physics.state[world], mujoco.mjtState.mjSTATE_FULLPHYSICS)
        mujoco.mj_forward(model, data)
        counts.append(data.ncon)
    return counts


@pytest.mark.slow
def test_cpu_and_warp_rollouts_agree(taskset, warp_env):
    cpu = BimanualEnv(taskset, NUM_ENVS, config=CONFIG, tasks=taskset.tasks, nthread=1)
    obs_cpu, _ = cpu.reset(seed=0)
    obs_warp, _ = warp_env.reset(seed=0)
    assert torch.allclose(obs_cpu["left"], obs_warp["left"], atol=1e-5)
    joints, objects, rewards, contacts = [], [], [], []
    for actions in reach_actions(FREE_STEPS + CONTACT_STEPS, NUM_ENVS):
        _, reward_cpu, term_cpu, _, _ = cpu.step(actions)
        _, reward_warp, term_warp, _, _ = warp_env.step(actions)
        assert not term_cpu["left"].any() and not term_warp["left"].any()
        q_cpu, q_warp = cpu.quantities(), warp_env.quantities()
        assert torch.equal(warp_env.physics.qpos[0], warp_env.physics.qpos[2])  # same row, same start
        joints.append((q_cpu["joint_pos_scaled"] - q_warp["joint_pos_scaled"]).abs())
        objects.append(torch.linalg.vector_norm(q_cpu["obj_pos"] - q_warp["obj_pos"], dim=1))
        rewards.append(torch.cat([(reward_cpu[s] - reward_warp[s]).abs() for s in ("left", "right")]))
        contacts.append([cpu_contact_counts(cpu), warp_env.physics.contact_counts().tolist()])
    cpu.close()
    joints, objects, rewards = torch.stack(joints), torch.stack(objects), torch.stack(rewards)
    contacts = np.array(contacts)  # (steps, engine, world)

    def contact_gap(steps: slice) -> float:
        totals = contacts[steps].sum(0)
        return float((np.abs(totals[0] - totals[1]) / totals[0]).max())

    free, touch = slice(0, FREE_STEPS), slice(FREE_STEPS, None)
    assert joints[free].max() < FREE_TOL["joint"] and objects[free].max() < FREE_TOL["object"]
    assert rewards[free].max() < FREE_TOL["reward"] and contact_gap(free) < FREE_TOL["contacts"]
    assert contacts[touch, 0].sum(1).mean() > 1.5 * contacts[free, 0].sum(1).mean()  # the hands do touch (2x)
    assert joints[touch].flatten().quantile(0.95) < CONTACT_TOL["joint_p95"]
    assert joints[touch].median() < CONTACT_TOL["joint_median"]
    assert objects[touch].max() < CONTACT_TOL["object"] and rewards[touch].mean() < CONTACT_TOL["reward_mean"]
    assert contact_gap(touch) < CONTACT_TOL["contacts"]


@pytest.mark.slow
def test_blow_up_resets_only_that_world(warp_env):
    warp_env.reset(seed=0)
    zero = {s: torch.zeros(NUM_ENVS, 22) for s in warp_env.agents}
    for _ in range(3):
        warp_env.step(zero)
    kept = warp_env.physics.qpos[0].clone()
    warp_env.physics.qvel[1] = torch.nan
    blowups = warp_env.blowups
    _, _, terminated, _, info = warp_env.step(zero)
    assert info["blowups"] == 1 and warp_env.blowups == blowups + 1
    assert terminated["left"][:, 0].tolist() == [False, True, False]
    assert torch.isfinite(warp_env.physics.qvel).all()
    assert torch.allclose(warp_env.physics.qpos[1, :44], torch.as_tensor(warp_env._initial_qpos[1, :44],
                                                                          dtype=torch.float32))
    assert not torch.allclose(warp_env.physics.qpos[0], kept)  # world 0 went on stepping


@pytest.mark.slow
def test_graph_replay_equals_eager_launches(taskset, warp_env):
    eager = BimanualEnv(taskset, NUM_ENVS, config=replace(CONFIG, backend="warp", warp=WarpConfig(graph=False)),
                        tasks=taskset.tasks)
    assert eager.physics._graph is None and warp_env.physics._graph is not None
    eager.reset(seed=1)
    warp_env.reset(seed=1)
    for actions in reach_actions(30, NUM_ENVS)[::3]:
        assert torch.equal(eager.step(actions)[0]["left"], warp_env.step(actions)[0]["left"])
    assert torch.equal(eager.physics.qpos, warp_env.physics.qpos)
    eager.close()


@pytest.mark.slow
def test_too_small_contact_buffer_raises_a_clear_error(taskset):
    config = EnvConfig(backend="warp", warp=WarpConfig(nconmax=1, njmax=8))
    env = BimanualEnv(taskset, 2, config=config, tasks=taskset.tasks)
    env.reset(seed=0)
    with pytest.raises(RuntimeError, match=r"nconmax=1, njmax=8.*EnvConfig.warp"):
        env.step({s: torch.zeros(2, 22) for s in env.agents})
    env.close()


@pytest.mark.slow
def test_bench_and_train_commands_run_on_warp(tmp_path, capsys):
    from bidexhd.cli.main import main

    taskset = str(tiny_taskset_file())
    assert main(["bench", "env", "--backend", "warp", "--taskset", taskset, "--num-envs", "2", "--steps", "2",
                 "--repeats", "1", "--json"]) == 0
    result = json.loads(capsys.readouterr().out)
    assert result["backend"] == "warp" and result["results"][0]["num_envs"] == 2
    assert result["results"][0]["env_steps_per_s"] > 0
    run_dir = tmp_path / "run"
    assert main(["train", "teacher", "--backend", "warp", "--taskset", taskset, "--group", "(inspect, shape, figure)",
                 "--num-envs", "2", "--iterations", "1", "--net", "tiny", "--env", "episode_length=12",
                 "--env", "approach_steps=none", "--out", str(run_dir), "--no-progress"]) == 0
    config = json.loads((run_dir / "config.json").read_text())
    assert config["teacher"]["env_overrides"]["backend"] == "warp" and config["env"]["backend"] == "warp"
    assert (run_dir / "metrics.csv").read_text().count("\n") == 2


@pytest.mark.slow
def test_residual_mode_gives_the_same_targets_and_reference_observations_on_warp(taskset):
    """The residual action mode on the Warp backend: same reference targets and reference observations as on
    the CPU backend while both envs are in stage 1 (the reference clock there is the step count alone)."""
    config = replace(CONFIG, action_mode="residual")
    envs = [BimanualEnv(taskset, NUM_ENVS, backend=backend, config=config, tasks=taskset.tasks, nthread=1)
            for backend in ("cpu", "warp")]
    try:
        first = [env.reset(seed=0)[0] for env in envs]
        torch.testing.assert_close(first[0]["left"][:, -44:], first[1]["left"][:, -44:].cpu())
        generator = torch.Generator().manual_seed(0)
        start = envs[1].reference_next.copy()
        for _ in range(FREE_STEPS):
            actions = {s: torch.rand(NUM_ENVS, 22, generator=generator) * 2 - 1 for s in ("left", "right")}
            out = [env.step(actions) for env in envs]
            assert not any(env.stages.stage2.any() for env in envs)
            torch.testing.assert_close(envs[0].targets, envs[1].targets)
            np.testing.assert_allclose(envs[0].reference_next, envs[1].reference_next)
            torch.testing.assert_close(out[0][0]["right"][:, -44:], out[1][0]["right"][:, -44:].cpu(), atol=1e-5,
                                       rtol=1e-5)
        assert np.abs(envs[1].reference_next - start).max() > 0.01  # the reference really moves
    finally:
        for env in envs:
            env.close()


@pytest.mark.slow
def test_object_controller_applies_the_same_forces_on_warp(taskset):
    """The virtual object controller (AssistConfig.object_stiffness) on the Warp backend: from the same starts on the
    tracked path, both backends apply the same generalised forces, and only to the objects' free joints."""
    config = replace(CONFIG, track_start_share=1.0,
                     assist=AssistConfig(object_stiffness=200.0, object_steps=1000))
    envs = [BimanualEnv(taskset, NUM_ENVS, backend=backend, config=config, tasks=taskset.tasks, nthread=1)
            for backend in ("cpu", "warp")]
    try:
        for env in envs:
            env.reset(seed=0)
        torch.testing.assert_close(envs[0].stages.step, envs[1].stages.step.cpu())
        tracking = envs[0].stages.stage2.numpy()
        assert tracking.any()  # a task without a reference hand trajectory never starts on the path
        actions = {s: torch.zeros(NUM_ENVS, 22) for s in ("left", "right")}
        for env in envs:
            env.step(actions)
        # the first step's forces come from the identical starts (later ones from float32 vs float64 contacts)
        cpu, warp = envs[0].physics._qfrc, envs[1].physics.qfrc_applied.cpu().numpy()
        np.testing.assert_allclose(warp, cpu, rtol=1e-4, atol=1e-5)
        objects = [s.object_dof_adr + k for s in (envs[0].scene.left, envs[0].scene.right) for k in range(6)]
        assert (np.abs(cpu[np.ix_(tracking, objects)]).sum(1) > 0).all()
        assert not cpu[~tracking].any() and not np.delete(cpu, objects, axis=1).any()
    finally:
        for env in envs:
            env.close()
