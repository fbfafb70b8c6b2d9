"""skrl's TensorBoard scalars (RUN_DIR/skrl) across a resume: the crashed run's steps past the checkpoint shown once.

skrl opens a new events file in the same folder on every start, so after a resume the steps between the
checkpoint and the crash would appear twice (once from each run). TensorBoard's answer is a "session start"
event at the resume step: readers drop every earlier event at or past that step (torch's SummaryWriter writes it
for `purge_step`). skrl's own writer cannot write one, so a resumed agent gets a writer that starts its file with
it and otherwise does what skrl's does (the same `add_scalar` keywords).
"""

from __future__ import annotations

import time

from tensorboard.compat.proto.event_pb2 import Event, SessionLog
from tensorboard.compat.proto.summary_pb2 import Summary
from tensorboard.summary.writer.event_file_writer import EventFileWriter


class ResumedSkrlWriter:
    """skrl's writer interface (add_scalar, flush, close) on an events file that opens with a purge at `purge_step`."""

    def __init__(self, log_dir: str, purge_step: int):
        self._events = EventFileWriter(log_dir)
        self._events.add_event(Event(step=purge_step, session_log=SessionLog(status=SessionLog.START)))

    def add_scalar(self, *, tag: str, value: float, timestep: int) -> None:
        event = Event(summary=Summary(value=[Summary.Value(tag=tag, simple_value=value)]), step=timestep,
                      wall_time=time.time())
        self._events.add_event(event)

    def flush(self) -> None:
        self._events.flush()

    def close(self) -> None:
        self._events.close()


def resume_skrl_writer(agent, purge_step: int) -> None:
    """Swap a resumed skrl agent's TensorBoard writer (if it writes one) for a ResumedSkrlWriter."""
    writer = getattr(agent, "writer", None)
    if writer is None:
        return
    writer.close()
    agent.writer = ResumedSkrlWriter(agent.experiment_dir, purge_step)
