"""The protocol as a list of stages, each done once: train → evaluate for every run, then the report.

A stage that finished leaves a done-marker (`OUT/done/<stage>.json`); running the plan again skips marked
stages and resumes an unmarked training stage from its run directory's latest checkpoint, so an interrupted
reproduction (Ctrl-C, a crash, a reboot) picks up where it stopped. Stages run in order; students come after
the teachers they distil.
"""

from __future__ import annotations

import json
import os
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from bidexhd.reproduce.config import Group, ReproduceConfig

KINDS = ("teacher", "student", "bc", "evaluate", "baseline", "report")


@dataclass(frozen=True)
class Stage:
    name: str
    """Unique, path-like: "teacher/pour_vessel_vessel-ippo-none"."""
    kind: str
    """teacher | student | bc | evaluate | baseline | report."""
    run_dir: Path
    """Where the stage writes (a run directory, or the report folder)."""
    settings: dict[str, Any] = field(default_factory=dict)
    """Config values of a training stage; {"episodes"} of an evaluation; {"runs", ...} of the report."""


def resolve_groups(config: ReproduceConfig) -> tuple[Group, ...]:
    if config.groups is not None:
        return config.groups
    from bidexhd.tasks.taskset import TaskSet

    taskset = TaskSet.load(config.taskset)
    return tuple(g for g in taskset.groups() if taskset.select(g, "train"))


def teacher_assist(config: ReproduceConfig) -> dict[str, Any]:
    """The physics-assist overrides of a teacher run: help over `teacher_assist_share` of its control steps."""
    if config.teacher_assist_share <= 0:
        return {}
    steps = round(config.teacher_assist_share * config.teacher_iterations * config.teacher_rollouts)
    return {"assist.gravity": 0.0, "assist.friction": 3.0, "assist.steps": max(1, steps)}


def build_plan(config: ReproduceConfig, out: str | Path, groups: tuple[Group, ...] | None = None) -> list[Stage]:
    out = Path(out)
    groups = groups if groups is not None else resolve_groups(config)
    if not groups:
        raise ValueError(f"{config.taskset}: no sub-task group with Train tasks to run")
    common = {"taskset": config.taskset, "seed": config.seed, "nthread": config.nthread, "device": config.device}
    stages: list[Stage] = []
    teacher_dirs: dict[tuple[Group, str], Path] = {}
    for group in groups:
        for algo, ablation in config.teacher_rows:
            name = f"{'_'.join(group)}-{algo}-{ablation}"
            run_dir = out / "teachers" / name
            stages.append(Stage(f"teacher/{name}", "teacher", run_dir, {
                **common, "group": group, "algo": algo, "ablation": ablation, "num_envs": config.teacher_num_envs,
                "iterations": config.teacher_iterations, "hidden_sizes": config.teacher_net,
                "checkpoint_interval": config.teacher_checkpoint_interval,
                "env_overrides": {**teacher_assist(config), **config.env_overrides},
                "optimizer": config.teacher_optimizer, "init_std": config.teacher_init_std,
                "rollouts": config.teacher_rollouts}))
            stages.append(_evaluation(f"teacher/{name}", run_dir, config))
            if ablation == "none":
                teacher_dirs[group, algo] = run_dir
    student = {**common, "num_envs": config.student_num_envs, "iterations": config.student_iterations,
               "hidden_sizes": config.student_net, "checkpoint_interval": config.student_checkpoint_interval,
               "num_points": config.student_points}
    for category in sorted({g[0] for g in groups}):
        members = [g for g in groups if g[0] == category]
        for teacher_algo in config.student_teacher_algos:
            for k in config.k_values if teacher_algo == "ippo" else (5,):
                name = f"{category}-{teacher_algo}-k{k}"
                run_dir = out / "students" / name
                stages.append(Stage(f"student/{name}", "student", run_dir, {
                    **student, "category": category, "k_future": k,
                    "teachers": tuple(str(teacher_dirs[g, teacher_algo]) for g in members)}))
                stages.append(_evaluation(f"student/{name}", run_dir, config))
        if config.bc:
            run_dir = out / "bc" / category
            stages.append(Stage(f"bc/{category}", "bc", run_dir, {
                **student, "category": category, "groups": tuple(members), "env_overrides": config.env_overrides}))
            stages.append(_evaluation(f"bc/{category}", run_dir, config))
    for baseline in config.baselines:
        stages.append(Stage(f"baseline/{baseline}", "baseline", out / "baselines" / baseline, {
            "baseline": baseline, "taskset": config.taskset, "group": groups[0] if len(groups) == 1 else None,
            "episodes": config.eval_episodes, "nthread": config.nthread, "seed": config.seed,
            "env_overrides": {k: v for k, v in config.env_overrides.items() if k != "action_mode"}}))
    runs = [str(s.run_dir) for s in stages if s.kind in ("teacher", "student", "bc")]
    runs += [str(s.run_dir / "evaluation.json") for s in stages if s.kind == "baseline"]
    stages.append(Stage("report", "report", out / "report", {"runs": runs, "rollouts": config.rollouts,
                                                            "budget": budget_sentence(config, groups)}))
    return stages


def _evaluation(trained: str, run_dir: Path, config: ReproduceConfig) -> Stage:
    return Stage(f"evaluate/{trained}", "evaluate", run_dir, {"episodes": config.eval_episodes,
                                                             "nthread": config.nthread})


def budget_sentence(config: ReproduceConfig, groups: tuple[Group, ...]) -> str:
    students = "students and BC" if config.bc else "students"
    return (f"Budget ('{config.name}' configuration): {len(groups)} sub-task group(s); teachers "
            f"{config.teacher_iterations} iterations × {config.teacher_num_envs} envs × {config.teacher_rollouts} "
            f"steps, net {list(config.teacher_net)}; {students} {config.student_iterations} iterations × "
            f"{config.student_num_envs} envs, {config.student_points} points per cloud; evaluation "
            f"{config.eval_episodes} episode(s) per task; seed {config.seed}.")


def marker(out: str | Path, stage: Stage) -> Path:
    return Path(out) / "done" / f"{stage.name.replace('/', '__')}.json"


def is_done(out: str | Path, stage: Stage) -> bool:
    return marker(out, stage).exists()


def mark_done(out: str | Path, stage: Stage, wall_s: float) -> None:
    path = marker(out, stage)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.tmp{os.getpid()}")
    tmp.write_text(json.dumps({"stage": stage.name, "run_dir": str(stage.run_dir), "wall_s": wall_s,
                               "finished": time.strftime("%Y-%m-%dT%H:%M:%S%z")}, indent=2))
    os.replace(tmp, path)  # a marker is there whole or not at all


Runner = Callable[[Stage, bool], bool]
"""Runs one stage (show_progress as second argument); returns False when it was interrupted (not done)."""


def run_plan(stages: list[Stage], out: str | Path, runners: dict[str, Runner], *, show_progress: bool = True,
             first_index: int = 1, total: int | None = None) -> bool:
    """Run every stage without a done-marker, in order; True when all are done, False after an interruption.
    Stage i prints "[i/total] name"; quickstart numbers its own stages before these with `first_index`."""
    total = total or first_index - 1 + len(stages)
    for index, stage in enumerate(stages, start=first_index):
        if is_done(out, stage):
            print(f"[{index}/{total}] {stage.name}: done already ({marker(out, stage)})")
            continue
        print(f"[{index}/{total}] {stage.name} → {stage.run_dir}", flush=True)
        began = time.perf_counter()
        if not runners[stage.kind](stage, show_progress):
            print(f"interrupted in {stage.name}: run the same command again to resume")
            return False
        mark_done(out, stage, time.perf_counter() - began)
    return True


def check_same_config(out: str | Path, config: ReproduceConfig) -> None:
    """Record the configuration in OUT/reproduce.json; refuse to resume OUT under a different one."""
    path = Path(out) / "reproduce.json"
    ours = config.to_dict()
    if path.exists():
        theirs = json.loads(path.read_text())
        different = sorted(k for k in ours if ours[k] != theirs.get(k))
        if different:
            raise ValueError(f"{path}: {out} was started with another configuration (fields {', '.join(different)}); "
                             "choose another --out")
        return
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(ours, indent=2))
