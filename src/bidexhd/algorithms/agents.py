"""Build the skrl agent of a teacher run (IPPO, MAPPO or centralised PPO) around a `BimanualEnv`."""

from __future__ import annotations

from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import torch
from skrl.agents.torch.ppo import PPO, PPO_CFG
from skrl.memories.torch import RandomMemory
from skrl.multi_agents.torch.base import ExperimentCfg
from skrl.multi_agents.torch.ippo import IPPO, IPPO_CFG
from skrl.multi_agents.torch.mappo import MAPPO, MAPPO_CFG
from skrl.resources.preprocessors.torch import RunningStandardScaler

from bidexhd.algorithms.env_adapters import CentralisedEnv, MultiAgentEnv
from bidexhd.algorithms.kl_schedule import PolicyKLAdaptiveLR, parameter_groups
from bidexhd.algorithms.models import Policy, Value
from bidexhd.algorithms.teacher_config import TeacherConfig
from bidexhd.sim.env import BimanualEnv


@dataclass
class Teacher:
    """A skrl agent and the env view it acts in; `modules` names everything a checkpoint holds."""

    agent: Any
    env: MultiAgentEnv | CentralisedEnv
    multi_agent: bool

    @property
    def modules(self) -> dict[str, dict[str, Any]]:
        """{agent id: {module name: module}}: skrl's checkpoint modules plus the lr scheduler, which skrl leaves
        out; the centralised agent is called "both"."""
        if self.multi_agent:
            modules = {uid: dict(m) for uid, m in self.agent.checkpoint_modules.items()}
            schedulers = self.agent.schedulers
        else:
            modules, schedulers = {"both": dict(self.agent.checkpoint_modules)}, {"both": self.agent.scheduler}
        for uid, scheduler in schedulers.items():
            if scheduler is not None:
                modules[uid]["scheduler"] = scheduler
        return modules

    @contextmanager
    def critic_only(self) -> Iterator[None]:
        """Updates inside this block train the critics alone (`TeacherConfig.critic_warmup_iterations`): the
        policies' parameters get no gradient, so the optimizers skip them, and the KL-adaptive step size is not
        stepped (the frozen policies' KL is 0, which would raise it to max_lr for the first policy update)."""
        agent = self.agent
        policies = list(agent.policies.values()) if self.multi_agent else [agent.policy]
        name = "schedulers" if self.multi_agent else "scheduler"
        saved = getattr(agent, name)
        setattr(agent, name, {uid: None for uid in saved} if self.multi_agent else None)
        for policy in policies:
            policy.requires_grad_(False)
        try:
            yield
        finally:
            for policy in policies:
                policy.requires_grad_(True)
            setattr(agent, name, saved)


def _common_cfg(config: TeacherConfig, experiment: ExperimentCfg) -> dict[str, Any]:
    scheduler = {"learning_rate_scheduler": PolicyKLAdaptiveLR,
                 "learning_rate_scheduler_kwargs": {"kl_threshold": config.desired_kl, "min_lr": config.min_lr,
                                                    "max_lr": config.max_lr}} if config.kl_adaptive else {}
    return dict(rollouts=config.rollouts, learning_epochs=config.learning_epochs, mini_batches=config.mini_batches,
                discount_factor=config.discount, gae_lambda=config.gae_lambda, learning_rate=config.learning_rate,
                grad_norm_clip=config.grad_norm_clip, ratio_clip=config.ratio_clip, value_clip=config.value_clip,
                entropy_loss_scale=config.entropy_loss_scale, value_loss_scale=config.value_loss_scale,
                time_limit_bootstrap=config.time_limit_bootstrap, experiment=experiment, **scheduler)


def _scaler(config: TeacherConfig, space, device) -> dict[str, Any]:
    return {"size": space, "device": device} if config.normalize_observations else {}


Builder = Callable[[TeacherConfig, BimanualEnv, dict[str, Any], bool], Teacher]


def build_teacher(config: TeacherConfig, env: BimanualEnv, log_dir: str | Path | None = None,
                  write_interval: int = 0, memory: bool = True) -> Teacher:
    """The agent for `config.algo`, initialised (skrl `init`). skrl writes its own TensorBoard scalars under
    `log_dir/skrl` every `write_interval` steps (0: not at all); skrl's checkpointing stays off (ours replaces it)."""
    experiment = ExperimentCfg(directory=str(log_dir or "."), experiment_name="skrl", write_interval=write_interval,
                               checkpoint_interval=0)
    return TEACHER_ALGORITHMS[config.algo](config, env, _common_cfg(config, experiment), memory)


def _centralised_ppo(config: TeacherConfig, env: BimanualEnv, common: dict[str, Any], memory: bool) -> Teacher:
    """One PPO learner on both hands' observations side by side and the summed reward."""
    device = torch.device(config.device)
    sizes, act, std = config.hidden_sizes, config.activation, config.init_std
    normalize = RunningStandardScaler if config.normalize_observations else None
    view = CentralisedEnv(env)
    models = {"policy": Policy(view.observation_space, view.action_space, sizes, act, std, device),
              "value": Value(view.observation_space, sizes, act, device=device)}
    cfg = PPO_CFG(**common, observation_preprocessor=normalize,
                  observation_preprocessor_kwargs=_scaler(config, view.observation_space, device))
    agent = PPO(models=models, memory=RandomMemory(memory_size=config.rollouts, num_envs=env.num_envs,
                                                   device=device) if memory else None,
                observation_space=view.observation_space, action_space=view.action_space, device=device, cfg=cfg)
    agent.init()
    agent.optimizer, agent.scheduler = _rebuilt_optimizer(config, agent.optimizer, cfg.learning_rate_scheduler[0],
                                                          cfg.learning_rate_scheduler_kwargs[0], agent.policy)
    agent.checkpoint_modules["optimizer"] = agent.optimizer
    return Teacher(agent, view, multi_agent=False)


def _per_hand(shared: bool) -> Builder:
    """IPPO (each hand's critic on its own observation) or, `shared`, MAPPO (critics on both observations)."""

    def build(config: TeacherConfig, env: BimanualEnv, common: dict[str, Any], memory: bool) -> Teacher:
        device = torch.device(config.device)
        sizes, act, std = config.hidden_sizes, config.activation, config.init_std
        normalize = RunningStandardScaler if config.normalize_observations else None
        view = MultiAgentEnv(env, shared_state=shared)
        models = {}
        for uid in view.possible_agents:
            obs_space, state_space = view.observation_spaces[uid], view.state_spaces[uid]
            value = (Value(state_space, sizes, act, input_key="states", device=device) if shared
                     else Value(obs_space, sizes, act, device=device))
            models[uid] = {"policy": Policy(obs_space, view.action_spaces[uid], sizes, act, std, device),
                           "value": value}
        preprocessors = dict(observation_preprocessor=normalize,
                             observation_preprocessor_kwargs=_scaler(config, view.observation_spaces["left"], device))
        if shared:  # MAPPO's critic reads the state: normalise it too
            preprocessors.update(state_preprocessor=normalize,
                                 state_preprocessor_kwargs=_scaler(config, view.state_spaces["left"], device))
        # skrl's expand() reads an empty dict as a per-agent mapping missing its agents: give kwargs per agent
        kwargs = {name: {uid: value for uid in view.possible_agents}
                  for name, value in {**common, **preprocessors}.items() if isinstance(value, dict)}
        for name in ("observation_preprocessor_kwargs", "state_preprocessor_kwargs", "value_preprocessor_kwargs",
                     "learning_rate_scheduler_kwargs"):
            kwargs.setdefault(name, {uid: {} for uid in view.possible_agents})
        cls, cfg_cls = (MAPPO, MAPPO_CFG) if shared else (IPPO, IPPO_CFG)
        memories = ({uid: RandomMemory(memory_size=config.rollouts, num_envs=env.num_envs, device=device)
                     for uid in view.possible_agents} if memory else None)
        agent = cls(possible_agents=view.possible_agents, models=models, memories=memories,
                    observation_spaces=view.observation_spaces, state_spaces=view.state_spaces,
                    action_spaces=view.action_spaces, device=device,
                    cfg=cfg_cls(**{**common, **preprocessors, **kwargs}))
        agent.init()
        for uid in view.possible_agents:
            agent.optimizers[uid], agent.schedulers[uid] = _rebuilt_optimizer(
                config, agent.optimizers[uid], agent.cfg.learning_rate_scheduler[uid][0],
                agent.cfg.learning_rate_scheduler_kwargs[uid][0], agent.policies[uid])
            agent.checkpoint_modules[uid]["optimizer"] = agent.optimizers[uid]
        return Teacher(agent, view, multi_agent=True)

    return build


TEACHER_ALGORITHMS: dict[str, Builder] = {"ippo": _per_hand(shared=False), "ppo": _centralised_ppo,
                                          "mappo": _per_hand(shared=True)}
"""`TeacherConfig.algo` -> the builder of its skrl agent: a new algorithm is an entry here and a name in
`teacher_config.Algo`."""


def _rebuilt_optimizer(config: TeacherConfig, adam: torch.optim.Optimizer, scheduler_class, scheduler_kwargs: dict,
                       policy: torch.nn.Module):
    """skrl always builds a torch.optim.Adam with torch's per-tensor loop. The same parameters and step size in the
    configured optimizer: Adam, or the paper's AdamW (appendix, IPPO hyper-parameters; torch's default weight decay
    0.01), with `fused_optimizer` its single-kernel update, the critic in a group of its own when it has its own
    step size (`critic_learning_rate`), and the scheduler rebuilt on it."""
    group = adam.param_groups[0]
    kind = torch.optim.AdamW if config.optimizer == "adamw" else torch.optim.Adam
    groups = parameter_groups([p for g in adam.param_groups for p in g["params"]], policy, config.critic_learning_rate)
    rebuilt = kind(groups, lr=group["lr"], betas=group["betas"], eps=group["eps"], fused=config.fused_optimizer or None)
    return rebuilt, (scheduler_class(rebuilt, **scheduler_kwargs) if scheduler_class is not None else None)
