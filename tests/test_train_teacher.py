"""Teacher training on a tiny task set: every algorithm runs, checkpoints resume exactly, stops are clean."""

from __future__ import annotations

import functools
import json
import os
import signal
from pathlib import Path

import pytest
import torch

from bidexhd.algorithms.agents import TEACHER_ALGORITHMS
from bidexhd.algorithms.checkpoint import latest_checkpoint
from bidexhd.algorithms.teacher_config import ALGOS, TeacherConfig
from bidexhd.algorithms.train_teacher import resume_config, train_teacher
from bidexhd.cli.main import build_parser, main
from bidexhd.sim.env import BimanualEnv
from bidexhd.utils.overrides import parse_override
from factories import read_metrics_rows, suite_taskset_file

GROUP = ("pour", "vessel", "vessel")


@functools.cache
def tiny_taskset_file() -> Path:
    """Four pour pairs: two Train tasks, the others Test (comb or new, as their tools and objects fall)."""
    return suite_taskset_file(GROUP, 4, min_group_size_for_test=4, train_fraction=0.5)


def tiny_config(**changes) -> TeacherConfig:
    base = dict(taskset=str(tiny_taskset_file()), group=GROUP, num_envs=2, nthread=1, iterations=2,
                checkpoint_interval=1, hidden_sizes=(16, 16), mini_batches=2, learning_epochs=2,
                env_overrides={"episode_length": 12, "approach_steps": None})
    return TeacherConfig(**{**base, **changes})


def test_every_algorithm_of_the_config_has_a_builder():
    assert set(TEACHER_ALGORITHMS) == set(ALGOS)


@pytest.mark.parametrize("algo", list(TEACHER_ALGORITHMS))
def test_each_algorithm_writes_checkpoints_metrics_and_config(algo, tmp_path):
    result = train_teacher(tiny_config(algo=algo), tmp_path, show_progress=False)
    assert not result.interrupted and result.iteration == 2 and result.env_steps == 2 * 2 * 8
    assert sorted(p.name for p in (tmp_path / "checkpoints").glob("*.pt")) == ["iter_0000001.pt", "iter_0000002.pt"]
    payload = torch.load(result.checkpoint, weights_only=True)
    agents = ["both"] if algo == "ppo" else ["left", "right"]
    assert sorted(payload["modules"]) == agents
    for uid in agents:
        assert {"policy", "value", "optimizer", "observation_preprocessor", "scheduler"} <= set(payload["modules"][uid])
    if algo == "mappo":  # the critic reads the shared state (both observations)
        assert "state_preprocessor" in payload["modules"]["left"]
    first = torch.load(tmp_path / "checkpoints" / "iter_0000001.pt", weights_only=True)["modules"][agents[0]]
    last = payload["modules"][agents[0]]
    assert not torch.equal(first["policy"]["mean.weight"], last["policy"]["mean.weight"])  # it learns
    assert last["optimizer"]["state"] and last["observation_preprocessor"]["current_count"] > 1
    rows = read_metrics_rows(tmp_path)
    assert [r["iteration"] for r in rows] == ["1", "2"] and rows[-1]["env_steps"] == "32"
    assert {"r1@0.05", "r2@0.075", "r2@0.1", "mean_reward", "env_fps", "blowups"} <= set(rows[0])
    resolved = json.loads((tmp_path / "config.json").read_text())
    assert resolved["teacher"]["algo"] == algo and resolved["env"]["episode_length"] == 12
    assert list((tmp_path / "tensorboard").iterdir()) and list((tmp_path / "skrl").iterdir())


def test_resume_restores_the_saved_state_and_continues(tmp_path):
    config = tiny_config(iterations=2)
    train_teacher(config, tmp_path, show_progress=False)
    saved = torch.load(latest_checkpoint(tmp_path), weights_only=True)
    # resuming with nothing left to do loads the checkpoint and writes it straight back: the state round-trips
    again = train_teacher(resume_config(tmp_path), tmp_path, resume=True, show_progress=False)
    reloaded = torch.load(again.checkpoint, weights_only=True)
    for key in ("iteration", "env_steps", "stats", "config"):
        assert reloaded[key] == saved[key]
    assert torch.equal(reloaded["rng"]["torch"], saved["rng"]["torch"])
    assert reloaded["rng"]["python"] == saved["rng"]["python"]
    assert torch.equal(reloaded["rng"]["numpy"]["keys"], saved["rng"]["numpy"]["keys"])
    for uid, modules in saved["modules"].items():
        for name in ("policy", "value", "observation_preprocessor"):
            for k, v in modules[name].items():
                assert torch.equal(reloaded["modules"][uid][name][k], v), (uid, name, k)
        for index, moments in modules["optimizer"]["state"].items():
            for k, v in moments.items():
                assert torch.equal(reloaded["modules"][uid]["optimizer"]["state"][index][k], v)
        assert reloaded["modules"][uid]["scheduler"] == modules["scheduler"]
    # and it continues: one more iteration, appended to the same metrics.csv (rows past the checkpoint, as a
    # crash after the last checkpoint leaves them, are dropped)
    with (tmp_path / "metrics.csv").open("a") as f:
        f.write("3,48,1.0,0,,,,,,,0,1,1,0\n")
    more = train_teacher(resume_config(tmp_path, iterations=3), tmp_path, resume=True, show_progress=False)
    assert more.iteration == 3 and more.env_steps == 3 * 2 * 8
    assert [r["iteration"] for r in read_metrics_rows(tmp_path)] == ["1", "2", "3"]


def test_a_cpu_budget_stops_the_run_with_a_checkpoint_and_a_resume_may_raise_it(tmp_path):
    spent = train_teacher(tiny_config(iterations=50, checkpoint_interval=0, cpu_budget_minutes=1e-9), tmp_path,
                          show_progress=False)
    assert not spent.interrupted and spent.iteration == 1  # the budget is checked after each iteration
    assert spent.checkpoint == latest_checkpoint(tmp_path)
    cpu_s = torch.load(spent.checkpoint, weights_only=True)["cpu_s"]
    assert cpu_s > 0 and float(read_metrics_rows(tmp_path)[-1]["cpu_s"]) == pytest.approx(cpu_s, rel=0.5)
    raised = train_teacher(resume_config(tmp_path, iterations=3, cpu_budget_minutes=1e3), tmp_path, resume=True,
                           show_progress=False)
    assert raised.iteration == 3
    assert torch.load(raised.checkpoint, weights_only=True)["cpu_s"] > cpu_s  # summed over the resume


def test_resume_refuses_another_configuration_and_fresh_runs_refuse_old_directories(tmp_path):
    train_teacher(tiny_config(iterations=1), tmp_path, show_progress=False)
    with pytest.raises(ValueError, match="already holds checkpoints"):
        train_teacher(tiny_config(iterations=1), tmp_path, show_progress=False)
    with pytest.raises(ValueError, match="algo"):
        train_teacher(tiny_config(algo="ppo", iterations=2), tmp_path, resume=True, show_progress=False)


def test_ctrl_c_saves_a_checkpoint_of_the_last_finished_iteration(tmp_path, monkeypatch):
    step, calls = BimanualEnv.step, []

    def interrupted_step(self, actions):
        calls.append(1)
        if len(calls) == 12:  # in the middle of iteration 2
            raise KeyboardInterrupt
        return step(self, actions)

    monkeypatch.setattr(BimanualEnv, "step", interrupted_step)
    result = train_teacher(tiny_config(iterations=5, checkpoint_interval=0), tmp_path, show_progress=False)
    assert result.interrupted and result.iteration == 1
    assert latest_checkpoint(tmp_path).name == "iter_0000001.pt"
    assert torch.load(result.checkpoint, weights_only=True)["iteration"] == 1


def test_sigint_finishes_the_iteration_then_saves(tmp_path, monkeypatch):
    step, calls = BimanualEnv.step, []

    def signalled_step(self, actions):
        calls.append(1)
        if len(calls) == 10:  # iteration 2 of 5
            os.kill(os.getpid(), signal.SIGINT)
        return step(self, actions)

    monkeypatch.setattr(BimanualEnv, "step", signalled_step)
    result = train_teacher(tiny_config(iterations=5, checkpoint_interval=0), tmp_path, show_progress=False)
    assert result.interrupted and result.iteration == 2 and len(calls) == 16
    assert latest_checkpoint(tmp_path).name == "iter_0000002.pt"
    assert [r["iteration"] for r in read_metrics_rows(tmp_path)] == ["1", "2"]


def test_a_physics_blow_up_is_counted_and_the_run_goes_on(tmp_path, monkeypatch):
    step, calls = BimanualEnv.step, []

    def blowing_step(self, actions):
        calls.append(1)
        if len(calls) == 3:
            self.physics.state[0, self.physics.qvel_slice] = float("nan")
        return step(self, actions)

    monkeypatch.setattr(BimanualEnv, "step", blowing_step)
    result = train_teacher(tiny_config(), tmp_path, show_progress=False)
    assert result.iteration == 2 and sum(int(r["blowups"]) for r in read_metrics_rows(tmp_path)) == 1
    weights = torch.load(result.checkpoint, weights_only=True)["modules"]["left"]["policy"]
    assert all(torch.isfinite(v).all() for v in weights.values())


@pytest.mark.parametrize(("ablation", "switch"), [("no-stage1", "use_stage1"), ("no-gc", "use_grasp_centre"),
                                                  ("no-bonus", "use_bonus")])
def test_ablations_switch_the_env_reward(ablation, switch):
    reward = TeacherConfig(ablation=ablation).env_config().reward
    assert getattr(reward, switch) is False
    others = {"use_stage1", "use_grasp_centre", "use_bonus"} - {switch}
    assert all(getattr(reward, name) for name in others)
    assert all(getattr(TeacherConfig().env_config().reward, name) for name in others | {switch})


def test_env_overrides_and_their_errors():
    config = TeacherConfig(env_overrides=dict(map(parse_override, ["episode_length=50", "reward.gate=or",
                                                                   "include_targets=false"])), seed=7)
    env = config.env_config()
    assert (env.episode_length, env.reward.gate, env.include_targets, env.seed) == (50, "or", False, 7)
    with pytest.raises(ValueError, match="no such field"):
        TeacherConfig(env_overrides={"reward.nope": 1}).env_config()
    for key, allowed in (("action_mode", "'absolute', 'delta', 'residual'"), ("reference.grasp_approach", "'human'")):
        with pytest.raises(ValueError, match=f"'{key}': 'sideways' is not one of {allowed}"):
            TeacherConfig(env_overrides={key: "sideways"}).env_config()
    assert TeacherConfig(env_overrides={"reference.grasp_approach": "preshape"}).env_config().reference.grasp_approach \
        == "preshape"
    paper_names = TeacherConfig(env_overrides={"reward.w_1": 0.25, "reward.w_4": 2}).env_config().reward.scales
    assert (paper_names.appro, paper_names.lift, paper_names.track) == (0.25, 1.0, 2.0)
    with pytest.raises(ValueError, match="algo"):
        TeacherConfig(algo="sac")


def test_cli_trains_and_resumes(tmp_path, capsys):
    out = tmp_path / "run"
    args = ["train", "teacher", "--taskset", str(tiny_taskset_file()), "--group", "(pour, vessel, vessel)",
            "--num-envs", "2", "--nthread", "1", "--iterations", "1", "--net", "8,8", "--ablation", "no-bonus",
            "--env", "episode_length=12", "--env", "approach_steps=none", "--out", str(out), "--no-progress", "--json"]
    assert main(args) == 0
    summary = json.loads(capsys.readouterr().out)
    assert summary["iteration"] == 1 and Path(summary["checkpoint"]).exists()
    assert json.loads((out / "config.json").read_text())["env"]["reward"]["use_bonus"] is False
    assert main([*args[:8], "--iterations", "2", "--out", str(out), "--resume", "--no-progress"]) == 0
    assert "resuming" in capsys.readouterr().out and latest_checkpoint(out).name == "iter_0000002.pt"
    with pytest.raises(SystemExit):
        build_parser().parse_args(["train", "teacher", "--help"])
    assert "--ablation" in capsys.readouterr().out


@pytest.mark.parametrize("algo", ["ippo", "ppo"])
def test_adamw_optimiser_trains_checkpoints_and_resumes(algo, tmp_path):
    """The paper's AdamW (reproduce --config paper): skrl builds Adam, build_teacher swaps in AdamW and its
    KL-adaptive scheduler; weight decay shows in the saved optimiser state, and a resume keeps it."""
    from bidexhd.algorithms.agents import build_teacher

    config = tiny_config(algo=algo, optimizer="adamw")
    env = BimanualEnv(TaskSet_load(), 2, nthread=1, config=config.env_config(),
                      tasks=TaskSet_load().select(GROUP, "train"))
    try:
        agent = build_teacher(config, env, memory=False).agent
        optimizers = [agent.optimizer] if algo == "ppo" else list(agent.optimizers.values())
        schedulers = [agent.scheduler] if algo == "ppo" else list(agent.schedulers.values())
        assert all(type(o) is torch.optim.AdamW for o in optimizers)
        assert all(s.optimizer is o for s, o in zip(schedulers, optimizers, strict=True))
    finally:
        env.close()
    result = train_teacher(config, tmp_path, show_progress=False)
    uid = "both" if algo == "ppo" else "left"
    saved = torch.load(result.checkpoint, weights_only=True)["modules"][uid]["optimizer"]
    assert saved["param_groups"][0]["weight_decay"] == 0.01 and saved["state"]
    resumed = train_teacher(resume_config(tmp_path, iterations=3), tmp_path, resume=True, show_progress=False)
    assert resumed.iteration == 3
    assert torch.load(resumed.checkpoint, weights_only=True)["modules"][uid]["optimizer"]["param_groups"][0][
        "weight_decay"] == 0.01
    with pytest.raises(ValueError, match="optimizer"):
        tiny_config(optimizer="sgd")


def TaskSet_load():
    from bidexhd.tasks.taskset import TaskSet

    return TaskSet.load(tiny_taskset_file())


def test_fused_optimizer_is_the_loop_update_in_one_kernel():
    """`fused_optimizer` swaps skrl's per-tensor Adam for torch's fused one: the same parameters and step size, the
    flag visible in the state a checkpoint saves, and after identical gradients the same parameters up to rounding."""
    from bidexhd.algorithms.agents import build_teacher

    env = BimanualEnv(TaskSet_load(), 2, nthread=1, config=tiny_config().env_config(),
                      tasks=TaskSet_load().select(GROUP, "train"))
    try:
        fused, loop = (build_teacher(tiny_config(algo="ippo", fused_optimizer=flag), env, memory=False).agent
                       for flag in (True, False))
    finally:
        env.close()
    for uid in ("left", "right"):
        a, b = fused.optimizers[uid], loop.optimizers[uid]
        assert a.state_dict()["param_groups"][0]["fused"] is True and not b.param_groups[0]["fused"]
        assert fused.schedulers[uid].optimizer is a
        params_a = [p for g in a.param_groups for p in g["params"]]
        params_b = [p for g in b.param_groups for p in g["params"]]
        assert len(params_a) == len(params_b) and a.param_groups[0]["lr"] == b.param_groups[0]["lr"]
        with torch.no_grad():
            for pa, pb in zip(params_a, params_b, strict=True):
                pa.copy_(pb)
        start = [p.detach().clone() for p in params_a]
        generator = torch.Generator().manual_seed(0)
        for _ in range(3):
            for pa, pb in zip(params_a, params_b, strict=True):
                pa.grad = torch.randn(pa.shape, generator=generator)
                pb.grad = pa.grad.clone()
            a.step()
            b.step()
        apart = max(float((pa - pb).detach().abs().max()) for pa, pb in zip(params_a, params_b, strict=True))
        moved = min(float((pa - s).detach().abs().max()) for pa, s in zip(params_a, start, strict=True))
        assert apart < 1e-6 and moved > 1e-4


@pytest.mark.parametrize("algo", ["ippo", "ppo"])
def test_critic_warmup_trains_the_critics_alone_then_everything(algo, tmp_path):
    train_teacher(tiny_config(algo=algo, iterations=3, critic_warmup_iterations=2), tmp_path, show_progress=False)
    uid = "both" if algo == "ppo" else "left"
    checkpoints = [tmp_path / "checkpoints" / f"iter_000000{i}.pt" for i in (1, 2, 3)]
    first, second, third = (torch.load(c, weights_only=True)["modules"][uid] for c in checkpoints)
    for name, tensor in second["policy"].items():  # the second update still warms up: the policy does not move
        assert torch.equal(tensor, first["policy"][name]), name
    assert not torch.equal(first["value"]["value.weight"], second["value"]["value.weight"])  # the critic does
    assert second["scheduler"]["_last_lr"] == [TeacherConfig().learning_rate]  # the adaptive step size waited
    assert not torch.equal(second["policy"]["mean.weight"], third["policy"]["mean.weight"])
    assert not torch.equal(second["policy"]["log_std"], third["policy"]["log_std"])


def test_a_critic_learning_rate_keeps_the_critic_out_of_the_kl_schedule(tmp_path):
    # a KL threshold no update stays under: every epoch divides the policies' step size by 1.5
    config = tiny_config(critic_learning_rate=1e-3, desired_kl=1e-12, min_lr=1e-9)
    train_teacher(config, tmp_path, show_progress=False)
    modules = torch.load(latest_checkpoint(tmp_path), weights_only=True)["modules"]["left"]
    policy_group, critic_group = modules["optimizer"]["param_groups"]
    assert len(policy_group["params"]) == len(modules["policy"])  # the policy's tensors, log-std included
    assert len(critic_group["params"]) == len(modules["value"])
    epochs = config.iterations * config.learning_epochs
    assert policy_group["lr"] == pytest.approx(config.learning_rate / 1.5 ** epochs)
    assert critic_group["lr"] == 1e-3 and critic_group["fixed_lr"]
    assert torch.load(latest_checkpoint(tmp_path), weights_only=True)["config"]["critic_learning_rate"] == 1e-3
