"""One plan in flight: whether it must stop (goal canceled, node shutting down) and its action feedback."""

from __future__ import annotations

import math
import threading
import time
from typing import Callable

#: Phases that alternate within one: the roadmap query's turns are part of the search, so a switch between them
#: waits for the feedback period like any other progress (they would otherwise flip the feedback at every turn).
_SAME_PHASE = {"roadmap": "search"}


class Job:
    """A request being planned. `monitor` is the search's progress callback: False stops the search.

    stopping: the node's shutdown flag. goal_handle: the action goal (None for a service call).
    feedback_type: the action's Feedback class. rate_hz: most feedback messages per second; a change of phase is
    sent at once.
    """

    def __init__(self, stopping: threading.Event, goal_handle=None, feedback_type=None, rate_hz: float = 5.0,
                 clock: Callable[[], float] = time.monotonic):
        self.stopping = stopping
        self.goal_handle = goal_handle
        self.feedback_type = feedback_type
        self.period = 1.0 / rate_hz if rate_hz > 0 else math.inf
        self.clock = clock
        self.started = clock()
        self.phase = "search"
        self.progress = None          # the search's last Progress
        self._last_sent = -math.inf
        self._sent_phase = None
        self._lock = threading.Lock()

    def stop_reason(self) -> str | None:
        """Return why the plan must stop now, or None."""
        if self.stopping.is_set():
            return "the node is shutting down"
        if self.goal_handle is not None and self.goal_handle.is_cancel_requested:
            return "the goal was canceled"
        return None

    def should_stop(self) -> bool:
        return self.stop_reason() is not None

    def monitor(self, progress) -> bool:
        """Take the search's progress; return False when the plan must stop."""
        self.progress = progress
        if self.should_stop():
            return False
        self._feedback(force=False)
        return True

    def set_phase(self, phase: str) -> None:
        """Enter a phase of the node's own ("ik", "search", "timing"); the feedback says so at once."""
        self.phase = phase
        self._feedback(force=True)

    def _current_phase(self) -> str:
        if self.phase == "search" and self.progress is not None and getattr(self.progress, "phase", None):
            return self.progress.phase
        return self.phase

    def _feedback(self, force: bool) -> None:
        if self.goal_handle is None or self.feedback_type is None:
            return
        now = self.clock()
        phase = self._current_phase()
        same = _SAME_PHASE.get(phase, phase) == _SAME_PHASE.get(self._sent_phase, self._sent_phase)
        if not force and same and now - self._last_sent < self.period:
            return
        with self._lock:
            self._last_sent, self._sent_phase = now, phase
            p = self.progress
            msg = self.feedback_type()
            msg.elapsed = now - self.started
            msg.phase = phase
            if p is not None:
                msg.expansions = int(p.expansions)
                msg.bound = float(p.bound)
                msg.direction = str(p.direction)
                msg.matrix = str(p.matrix)
            else:
                msg.bound = math.inf
                msg.direction, msg.matrix = "forward", "adaptive"
            try:
                self.goal_handle.publish_feedback(msg)
            except Exception:  # noqa: BLE001 - a goal that just ended cannot take feedback; the plan goes on
                pass
