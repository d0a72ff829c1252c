"""What the answer memories of the pipeline share (the plan memory, the straight-move memory): a bounded table of
entries, least recently used first, behind one lock; and the comparison of two sets of joint limits."""

from __future__ import annotations

import threading
from collections import OrderedDict

import numpy as np

from ..robot.trajectory import JointLimits


class LruTable:
    """Entries under tokens in the order of their last use; beyond `capacity` the least recently used goes.

    Subclasses find their entries under `_lock` and call `_used` / `_replace` while they hold it.
    """

    def __init__(self, capacity: int, what: str):
        if not isinstance(capacity, int) or capacity < 0:
            raise ValueError(f"{what} capacity must be an integer >= 0, got {capacity!r}")
        self.capacity = capacity
        self._entries: OrderedDict = OrderedDict()   # token -> entry, least recently used first
        self._next = 0
        self._lock = threading.Lock()

    def __len__(self) -> int:
        with self._lock:
            return len(self._entries)

    def clear(self) -> None:
        with self._lock:
            self._entries.clear()

    def _used(self, token: int):
        """Return the entry of `token`, marked as the most recently used (the caller holds the lock)."""
        self._entries.move_to_end(token)
        return self._entries[token]

    def _replace(self, old: int | None, entry) -> None:
        """Add `entry` in place of the one under `old` (None: none), then drop the least recently used beyond the
        capacity (the caller holds the lock)."""
        if old is not None:
            del self._entries[old]
        self._entries[self._next] = entry
        self._next += 1
        while len(self._entries) > self.capacity:
            self._entries.popitem(last=False)


def same_limits(a: JointLimits, b: JointLimits) -> bool:
    """Return True if two sets of joint limits are equal in every value (names, bounds, velocity, acceleration,
    jerk)."""
    if a is b:
        return True
    if a.names != b.names:
        return False
    for x, y in ((a.lower, b.lower), (a.upper, b.upper), (a.velocity, b.velocity), (a.acceleration, b.acceleration)):
        if not np.array_equal(x, y):
            return False
    return (a.jerk is None and b.jerk is None) or (a.jerk is not None and b.jerk is not None
                                                   and np.array_equal(a.jerk, b.jerk))
