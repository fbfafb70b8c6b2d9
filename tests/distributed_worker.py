"""One rank of `test_distributed.py`'s runs, started by torchrun: a teacher or student training, recorded,
or the collectives of `DistributedContext` on their own.

    torchrun --nproc-per-node 2 tests/distributed_worker.py teacher|student CONFIG.json RUN_DIR OUT_DIR
    torchrun --nproc-per-node 2 tests/distributed_worker.py collectives OUT_DIR

A training writes OUT_DIR/rank<R>.pt: the rank's final modules, the gradients before and after every gradient
all-reduce (skrl's for teachers, ours for students), whether each optimiser step applied exactly the
all-reduced gradients, and the checkpoints the rank wrote. skrl may only be imported after
`init_distributed`, so every import that reaches it happens inside `train`.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import torch
from torch.optim.optimizer import register_optimizer_step_pre_hook

from bidexhd.algorithms.distributed import DistributedContext, init_distributed


def collectives(rank: DistributedContext, out_dir: str) -> None:
    """Each collective with rank-dependent inputs; rank r contributes r (or r + 1)."""
    r = rank.rank
    linear = torch.nn.Linear(3, 2)
    with torch.no_grad():
        linear.weight.fill_(r)
    rank.broadcast_module(linear)
    linear.weight.grad = torch.full_like(linear.weight, float(r))
    rank.average_gradients(linear)
    try:
        rank.check_same("the iteration to start from", r)
        disagreement = ""
    except RuntimeError as error:
        disagreement = str(error)
    rank.check_same("the seed", 5)  # agreeing ranks pass
    torch.save({"summed": rank.summed({"a": r + 1, "terms": {"left": 2.0 * r}}),
                "averaged": rank.averaged({"a": r + 1}), "gathered": rank.gathered([f"episode of rank {r}"]),
                "rows": rank.all_rows(torch.full((2, 3), r)), "any": [rank.any_rank(r == 1), rank.any_rank(False)],
                "weight": linear.weight.detach(), "grad": linear.weight.grad, "disagreement": disagreement},
               Path(out_dir) / f"rank{r}.pt")


def train(rank: DistributedContext, kind: str, config_file: str, run_dir: str, out_dir: str) -> None:
    from skrl.models.torch.base import Model

    from bidexhd.algorithms import dagger, runner
    from bidexhd.algorithms import train_teacher as teacher_loop
    from bidexhd.algorithms.student_config import StudentConfig
    from bidexhd.algorithms.teacher_config import TeacherConfig
    from bidexhd.algorithms.train_student import train_student

    skrl_reduce, our_average = Model.reduce_parameters, DistributedContext.average_gradients
    build_teacher, checkpoint_modules, save_checkpoint = (teacher_loop.build_teacher, dagger.checkpoint_modules,
                                                          runner.save_checkpoint)
    reductions, applied, saves, watched = [], [], [], []
    reduced_grads: dict[int, torch.Tensor] = {}  # by id of the parameter: the gradient its all-reduce returned

    def grads(module) -> list[torch.Tensor]:
        return [p.grad.detach().clone() for p in module.parameters() if p.grad is not None]

    def recorded(module, reduce) -> None:
        local = grads(module)
        reduce()
        reductions.append({"local": local, "reduced": grads(module)})
        reduced_grads.update({id(p): p.grad.detach().clone() for p in module.parameters() if p.grad is not None})

    def check_applied(optimizer, args, kwargs) -> None:
        stepped = [p for group in optimizer.param_groups for p in group["params"] if p.grad is not None]
        applied.append(bool(stepped) and all(torch.equal(p.grad, reduced_grads[id(p)]) for p in stepped))

    def watched_teacher(*args, **kwargs):
        teacher = build_teacher(*args, **kwargs)
        watched.append(teacher.modules)
        return teacher

    def watched_students(*args, **kwargs):
        watched.append(checkpoint_modules(*args, **kwargs))
        return watched[-1]

    def recorded_save(path, *args, **kwargs):
        saves.append(Path(path).name)
        return save_checkpoint(path, *args, **kwargs)

    Model.reduce_parameters = lambda model: recorded(model, lambda: skrl_reduce(model))
    DistributedContext.average_gradients = lambda ctx, module: recorded(module, lambda: our_average(ctx, module))
    register_optimizer_step_pre_hook(check_applied)
    teacher_loop.build_teacher, dagger.checkpoint_modules = watched_teacher, watched_students
    runner.save_checkpoint = recorded_save
    config = json.loads(Path(config_file).read_text())
    if kind == "teacher":
        teacher_loop.train_teacher(TeacherConfig.from_dict(config), run_dir, show_progress=False)
    else:
        train_student(StudentConfig.from_dict(config), run_dir, show_progress=False)
    modules = {uid: {name: module.state_dict() for name, module in named.items()} for uid, named in watched[0].items()}
    torch.save({"rank": rank.rank, "world_size": rank.world_size, "modules": modules, "reductions": reductions,
                "applied": applied, "saves": saves}, Path(out_dir) / f"rank{rank.rank}.pt")


if __name__ == "__main__":
    rank = init_distributed("cpu")
    if sys.argv[1] == "collectives":
        collectives(rank, *sys.argv[2:])
    else:
        train(rank, *sys.argv[1:])
