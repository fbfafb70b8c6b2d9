"""One rank of `test_distributed.py`'s run, started by torchrun: a teacher training with gradients recorded.

    torchrun --nproc-per-node 2 tests/distributed_worker.py CONFIG.json RUN_DIR OUT_DIR

It writes OUT_DIR/rank<R>.pt: the rank's final modules, every gradient skrl's all-reduce saw (before and
after it), whether each optimiser step applied exactly the all-reduced gradients, and the checkpoints the rank
wrote. skrl may only be imported after `init_distributed`, so every import of it happens inside `main`.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import torch

from bidexhd.algorithms.distributed import init_distributed


def main(config_file: str, run_dir: str, out_dir: str) -> None:
    rank = init_distributed("cpu")
    from skrl.models.torch.base import Model

    from bidexhd.algorithms import train_teacher as loop
    from bidexhd.algorithms.teacher_config import TeacherConfig

    all_reduce, build_teacher, save_checkpoint = Model.reduce_parameters, loop.build_teacher, loop.save_checkpoint
    reductions, applied, saves, teachers = [], [], [], []
    reduced_grads: dict[int, torch.Tensor] = {}  # by id of the parameter: the gradient its all-reduce returned

    def recorded_all_reduce(model) -> None:
        local = [p.grad.detach().clone() for p in model.parameters() if p.grad is not None]
        all_reduce(model)
        reduced = [p.grad.detach().clone() for p in model.parameters() if p.grad is not None]
        reduced_grads.update({id(p): p.grad.detach().clone() for p in model.parameters() if p.grad is not None})
        reductions.append({"local": local, "reduced": reduced})

    def check_applied(optimizer, args, kwargs) -> None:
        grads = [p for group in optimizer.param_groups for p in group["params"] if p.grad is not None]
        applied.append(bool(grads) and all(torch.equal(p.grad, reduced_grads[id(p)]) for p in grads))

    def build_and_watch(*args, **kwargs):
        teacher = build_teacher(*args, **kwargs)
        for modules in teacher.modules.values():
            modules["optimizer"].register_step_pre_hook(check_applied)
        teachers.append(teacher)
        return teacher

    def recorded_save(path, *args, **kwargs):
        saves.append(Path(path).name)
        return save_checkpoint(path, *args, **kwargs)

    Model.reduce_parameters = recorded_all_reduce
    loop.build_teacher, loop.save_checkpoint = build_and_watch, recorded_save
    config = TeacherConfig.from_dict(json.loads(Path(config_file).read_text()))
    loop.train_teacher(config, run_dir, show_progress=False)
    modules = {uid: {name: module.state_dict() for name, module in named.items()}
               for uid, named in teachers[0].modules.items()}
    torch.save({"rank": rank.rank, "world_size": rank.world_size, "modules": modules, "reductions": reductions,
                "applied": applied, "saves": saves}, Path(out_dir) / f"rank{rank.rank}.pt")


if __name__ == "__main__":
    main(*sys.argv[1:])
