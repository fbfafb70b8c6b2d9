"""Stopping a training run cleanly: Ctrl-C or SIGTERM asks the loop to stop at the end of the iteration.

Stopping only at iteration boundaries means the final checkpoint is never taken half-way through an update
(weights of one step, optimiser moments of another) and a resumed run continues exactly where it left off.
A second signal raises KeyboardInterrupt at once, for a step that hangs. SIGTERM is what batch schedulers
send before pre-empting a job; SIGINT is set explicitly because shells start background jobs with it
ignored. Handlers can only be installed from the main thread; elsewhere `StopRequest` never triggers.
"""

from __future__ import annotations

import signal
import threading

SIGNALS = (signal.SIGINT, signal.SIGTERM)


class StopRequest:
    def __init__(self) -> None:
        self.requested = False
        self._previous: dict = {}

    def _handle(self, signum, frame) -> None:
        if self.requested:
            raise KeyboardInterrupt
        self.requested = True

    def __enter__(self) -> StopRequest:
        if threading.current_thread() is threading.main_thread():
            self._previous = {s: signal.signal(s, self._handle) for s in SIGNALS}
        return self

    def __exit__(self, *exc) -> None:
        for s, handler in self._previous.items():
            signal.signal(s, handler)
