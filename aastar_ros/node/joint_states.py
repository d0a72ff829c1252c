"""The robot's current state from the joint_states topic, for requests that leave the start empty."""

from __future__ import annotations

import math
import threading
import time
from dataclasses import dataclass
from typing import Callable, Sequence

import numpy as np

#: Seconds between two warnings about joint states the node ignores.
WARN_PERIOD_S = 5.0


class StaleStateError(Exception):
    """No usable joint state was received, or the latest is older than allowed; the text says which."""


@dataclass(frozen=True)
class CurrentState:
    """The planned joints' positions [rad] of one joint state message and its time [s, node clock]."""

    q: np.ndarray
    stamp_s: float
    stamp_msg: object      # builtin_interfaces/Time of the message (or of its reception when it had none)


class JointStateCache:
    """Keep the latest joint state that carries every planned joint; ignore others with a throttled warning.

    warn(text) is called at most once per WARN_PERIOD_S for each kind of ignored message.
    """

    def __init__(self, names: Sequence[str], now: Callable[[], object], warn: Callable[[str], None]):
        self.names = tuple(names)
        self._now = now          # returns an rclpy Time
        self._warn = warn
        self._lock = threading.Lock()
        self._arrived = threading.Condition(self._lock)   # notified on every stored state
        self._latest: CurrentState | None = None
        self._warned: dict[str, float] = {}
        self.received = 0
        self.ignored = 0

    def _throttled(self, kind: str, text: str) -> None:
        now = self._now().nanoseconds * 1e-9
        if now - self._warned.get(kind, -math.inf) >= WARN_PERIOD_S:
            self._warned[kind] = now
            self._warn(text)

    def on_message(self, msg) -> None:
        """Store `msg` (sensor_msgs/JointState) if it gives finite positions of every planned joint."""
        self.received += 1
        names, positions = list(msg.name), list(msg.position)
        index = {name: i for i, name in enumerate(names)}
        missing = [n for n in self.names if n not in index]
        if missing:
            self.ignored += 1
            self._throttled("missing", f"ignoring joint states without the planned joint{'s' if len(missing) > 1 else ''} "
                                       f"{', '.join(missing)} (they name {', '.join(names) or 'no joint'})")
            return
        if len(positions) != len(names):
            self.ignored += 1
            self._throttled("length", f"ignoring joint states with {len(names)} names but {len(positions)} positions")
            return
        q = np.array([positions[index[n]] for n in self.names], dtype=float)
        if not np.all(np.isfinite(q)):
            self.ignored += 1
            bad = [n for n, v in zip(self.names, q) if not math.isfinite(v)]
            self._throttled("finite", f"ignoring joint states with non-finite positions of {', '.join(bad)}")
            return
        stamp = msg.header.stamp
        if stamp.sec == 0 and stamp.nanosec == 0:
            stamp = self._now().to_msg()      # an unstamped publisher: the time it arrived
        state = CurrentState(q, stamp.sec + stamp.nanosec * 1e-9, stamp)
        with self._lock:
            self._latest = state
            self._arrived.notify_all()

    def _age(self, state: CurrentState) -> float:
        return self._now().nanoseconds * 1e-9 - state.stamp_s

    def current(self, max_age_s: float, wait_s: float = 0.0) -> CurrentState:
        """Return the latest joint state, or raise StaleStateError when there is none or it is too old.

        wait_s: when there is none or it is too old, wait up to this long [s, wall clock] for one that is not (as
        move_group waits for a current robot state): a request sent right after the node or the robot's driver
        started, before the first joint state crossed DDS, is answered rather than refused.
        """
        deadline = time.monotonic() + max(0.0, wait_s)
        with self._lock:
            state = self._latest
            while state is None or self._age(state) > max_age_s:
                left = deadline - time.monotonic()
                if left <= 0:
                    break
                self._arrived.wait(left)
                state = self._latest
        waited = f" (waited {wait_s:g} s for one)" if wait_s > 0 else ""
        if state is None:
            heard = (f"{self.received} received, {self.ignored} ignored (see the warnings)" if self.received
                     else "none received")
            raise StaleStateError(f"the request has no start and no joint state of every planned joint arrived on "
                                  f"joint_states yet ({heard}){waited}")
        age = self._age(state)
        if age > max_age_s:
            raise StaleStateError(f"the request has no start and the latest joint state is {age:.2f} s old, older "
                                  f"than joint_state_max_age {max_age_s:g} s{waited}")
        return state
