"""The quickstart: the whole pipeline on one sub-task group of the default task suite, sized by a budget.

Stages: build the task set from the GRAB motions, retarget and replay every task to mark infeasible ones,
train an IPPO teacher on one group, distil a K = 5 student for that group's category restricted to that
teacher, evaluate both and the hold-still and replay baselines on the same tasks, write the report. It is the
reproduction plan (bidexhd.reproduce.plan) with two stages in front, so it resumes the same way.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from pathlib import Path

from bidexhd.reproduce.config import Group, ReproduceConfig
from bidexhd.reproduce.plan import Stage, build_plan


@dataclass(frozen=True, kw_only=True)
class QuickstartBudget:
    name: str
    group: Group = ("lift", "vessel", "figure")
    """The group taught and distilled: every object starts outside ε = 0.1 m of its reference (holding still
    meets no stage 1), tracked segments of 19–68 frames, Train and Test New tasks."""
    action_mode: str = "residual"
    """The teacher's EnvConfig.action_mode. Residual: the teacher acts around the reference hands (zero action
    replays them), which on this group is what scores at the quickstart's budget: deterministic Train r2 0.56–0.66
    over its first 200 iterations of 32 steps against 0.10 for the paper's absolute actions with the physics
    assist after 600 of 8 (BENCHMARKS.md, "Quickstart" and session 15)."""
    env_overrides: dict = field(default_factory=lambda: dict(RESIDUAL_RECIPE))
    """More EnvConfig overrides of the teacher (and, but for the action mode, of the baselines)."""
    teacher_rollouts: int = 8
    """Control steps of every env per teacher iteration (TeacherConfig.rollouts)."""
    teacher_init_std: float = 0.2
    """The teacher's initial action std: a small one keeps the residual teacher near the replay it starts from."""
    teacher_assist_share: float = 0.0
    """Share of the teacher's run under the physics assist: none, since the grasps were searched in the true
    physics (with it, residual IPPO on this group fell from Train r2 0.213 to 0.018: BENCHMARKS.md, session 11)."""
    only_group: bool = True
    """Build and validate only the taught group's tasks. Splits are taken within each group, so its tasks and
    splits are the whole suite's; the other 45 tasks would cost ~85 s of replay validation and teach nothing here."""
    pairs: int | None = None
    """Build only the group, from its first `pairs` suite pairs, split half Train (None: all its pairs, split as the
    suite is)."""
    teacher_iterations: int
    teacher_envs: int
    teacher_net: tuple[int, ...]
    student_iterations: int
    student_envs: int
    student_net: tuple[int, ...]
    student_points: int = 512
    eval_episodes: int
    episode_length: int | None = None
    """A fixed EnvConfig.episode_length for short smoke runs (not raised to fit the tasks' segments); None: the
    default 300 control steps, raised where a task needs more."""
    rollouts: int = 3


RESIDUAL_RECIPE = {"reference.grasp_approach": "preshape", "reference.grasp_search.enabled": True,
                   "reference.grasp_search.starts": 8, "reward.scales.action": 2.0}
"""The residual teacher of session 14 (BENCHMARKS.md, "Grasps that hold in the replay"): the pre-shaped approach
and searched grasps in its reference, and a residual-magnitude weight of 2 that keeps it near the replay. The grasps
are chosen over 8 starts, the exact one and 7 with the evaluation's reset noise (session 25: on this group the
replay's Train r2 rises from 0.670 to 0.775, the teacher's from 0.676 (session 24) to 0.802 and 0.639
on two seeds)."""

BUDGETS = {
    # sized on the 2-core development machine (BENCHMARKS.md, "Quickstart"): 11.1 minutes in all on idle cores with
    # an empty reference cache (session 25, the 8-start grasp search of its 6 tasks included). A student iteration of
    # 32 envs × 512 points took 33 s there, 16 envs × 128 points 1.7 s.
    # the teacher: 100 iterations × 64 envs × 32 steps (BENCHMARKS.md, session 15: at 8 steps per iteration the
    # residual teacher walks off its replay; at 32 it stays above it)
    "small": QuickstartBudget(name="small", teacher_iterations=100, teacher_rollouts=32, teacher_envs=64,
                              teacher_net=(256, 256, 128),
                              student_iterations=100, student_envs=16, student_net=(256, 256), student_points=128,
                              eval_episodes=2),
    # seconds: for the end-to-end test; its numbers mean nothing
    "tiny": QuickstartBudget(name="tiny", group=("pour", "vessel", "vessel"), pairs=4, teacher_iterations=2,
                             teacher_envs=2, teacher_net=(16, 16), student_iterations=1, student_envs=2,
                             student_net=(16, 16), student_points=32, eval_episodes=1, episode_length=12,
                             rollouts=1, env_overrides={"reference.grasp_approach": "preshape"}),  # no search: seconds
}


def quickstart_config(budget: QuickstartBudget, taskset: str | Path) -> ReproduceConfig:
    return ReproduceConfig(
        name=f"quickstart-{budget.name}", taskset=str(taskset), groups=(budget.group,),
        teacher_rows=(("ippo", "none"),), teacher_num_envs=budget.teacher_envs,
        teacher_iterations=budget.teacher_iterations, teacher_net=budget.teacher_net,
        teacher_checkpoint_interval=max(1, budget.teacher_iterations // 4), teacher_init_std=budget.teacher_init_std,
        teacher_rollouts=budget.teacher_rollouts,
        teacher_assist_share=budget.teacher_assist_share, student_teacher_algos=("ippo",),
        k_values=(5,), student_num_envs=budget.student_envs, student_iterations=budget.student_iterations,
        student_net=budget.student_net, student_points=budget.student_points,
        student_checkpoint_interval=max(1, budget.student_iterations // 4), bc=False,
        eval_episodes=budget.eval_episodes, rollouts=budget.rollouts,
        env_overrides={"action_mode": budget.action_mode, **budget.env_overrides,
                       **({"episode_length": budget.episode_length, "approach_steps": None} if budget.episode_length
                          else {})})


def quickstart_stages(budget: QuickstartBudget, out: str | Path, suite: str = "grab_default") -> list[Stage]:
    out = Path(out)
    taskset = out / "tasks.npz"
    config = quickstart_config(budget, taskset)
    stages = [Stage("tasks", "tasks", out, {"suite": suite, "group": budget.group, "pairs": budget.pairs,
                                            "only_group": budget.only_group}),
              Stage("validate", "validate", out, {"taskset": str(taskset)})]
    plan = build_plan(config, out, groups=(budget.group,))
    report = plan[-1]
    budget_text = (f"Quickstart budget '{budget.name}': " + report.settings["budget"].split(": ", 1)[1]
                   + " On 2 CPU cores this is a smoke run of the pipeline: expect small r1 and r2.")
    return [*stages, *plan[:-1], replace(report, settings={**report.settings, "budget": budget_text})]
