"""The training assist: weaker gravity and more friction at first, the true physics after `steps` control steps."""

from __future__ import annotations

import functools

import numpy as np
import pytest
import torch

from bidexhd.algorithms.evaluate_baseline import baseline_env_config
from bidexhd.sim.env import BimanualEnv
from bidexhd.sim.env_config import EnvConfig, apply_overrides, without_training_aids
from bidexhd.sim.physics_assist import AssistConfig
from bidexhd.tasks.taskset import TaskSet
from factories import knife_taskset_file


@functools.cache
def taskset() -> TaskSet:
    """Two knife pairs of (lift, utensil, shape): all Train."""
    return TaskSet.load(knife_taskset_file(2))


def test_scales_go_linearly_to_the_true_physics():
    assist = AssistConfig(gravity=0.0, friction=3.0, steps=10)
    assert assist.scales(0) == (0.0, 3.0)
    assert assist.scales(5) == pytest.approx((0.5, 2.0))
    assert assist.scales(10) == assist.scales(10_000) == (1.0, 1.0)
    assert AssistConfig(gravity=0.0, steps=0).scales(0) == (1.0, 1.0)  # steps 0: off
    for bad in ({"gravity": -0.1}, {"gravity": 1.5}, {"friction": 0.5}, {"steps": -1}):
        with pytest.raises(ValueError, match="AssistConfig"):
            AssistConfig(**bad)


def test_overrides_reach_the_assist_and_evaluation_configs_drop_it():
    config = apply_overrides(EnvConfig(), {"assist.gravity": "0", "assist.friction": "3", "assist.steps": "40"})
    assert config.assist == AssistConfig(gravity=0.0, friction=3.0, steps=40)
    assert not without_training_aids(config).assist.active
    assert config.assist.active  # the copy, not the original, loses it
    assert not baseline_env_config("replay", base=config).assist.active


def test_env_runs_the_assisted_physics_then_the_true_one():
    config = EnvConfig(object_noise=0.0, assist=AssistConfig(gravity=0.0, friction=3.0, steps=4))
    env = BimanualEnv(taskset(), 2, nthread=1, config=config, tasks=taskset().tasks)
    try:
        model = env.physics.models[0]
        gravity, friction = model.opt.gravity.copy(), model.geom_friction.copy()
        env.reset(seed=0)
        zero = {s: torch.zeros(2, 22) for s in env.possible_agents}
        env.step(zero)
        assert env.assist_scales == (0.0, 3.0)
        np.testing.assert_allclose(model.opt.gravity, 0.0)
        np.testing.assert_allclose(model.geom_friction, 3.0 * friction)
        for _ in range(4):
            env.step(zero)
        assert env.assist_scales == (1.0, 1.0)
        np.testing.assert_allclose(model.opt.gravity, gravity)
        np.testing.assert_allclose(model.geom_friction, friction)
    finally:
        env.close()


def test_objects_lifted_without_gravity_stay_up_and_fall_with_it():
    """The assist changes the stepped physics, not only the model fields: with the hands held still (zero delta
    actions), an object released 5 cm above its start floats at gravity 0 and falls under the true gravity."""
    heights = {}
    for gravity in (0.0, 1.0):
        config = EnvConfig(action_mode="delta", object_noise=0.0,
                           assist=AssistConfig(gravity=gravity, steps=1_000_000))
        env = BimanualEnv(taskset(), 1, nthread=1, config=config, tasks=taskset().tasks[:1])
        try:
            env.reset(seed=0)
            qpos = env.physics.qpos.copy()
            adr = env.scene.left.object_qpos_adr
            qpos[:, adr + 2] += 0.05
            env.physics.set_state(np.arange(1), qpos)
            zero = {s: torch.zeros(1, 22) for s in env.possible_agents}
            for _ in range(10):
                env.step(zero)
            heights[gravity] = env.physics.qpos[0, adr + 2] - qpos[0, adr + 2]
        finally:
            env.close()
    assert abs(heights[0.0]) < 0.005 and heights[1.0] < -0.02, heights


def test_students_are_evaluated_without_their_teachers_training_aids():
    """A student checkpoint carries its teacher's config, assist and reference-state starts included: evaluation
    must drop both, as it does for the teacher itself."""
    from bidexhd.algorithms.evaluate_student import student_env_config
    from bidexhd.algorithms.teacher_config import TeacherConfig

    teacher = TeacherConfig(taskset="x.npz", env_overrides={"action_mode": "residual", "reference_start_share": 0.5,
                                                            "assist.gravity": 0.0, "assist.steps": 100})
    assert teacher.env_config().assist.active
    config = student_env_config({"teacher_config": teacher.to_dict()}, seed=3)
    assert not config.assist.active and config.reference_start_share == 0.0
    assert (config.action_mode, config.seed) == ("residual", 3)
