"""Independent dense re-check of a joint-space path (limits and collisions at every sample)."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class PathReport:
    """Result of verify_path: ok, or the first bad point, its segment and the reason."""

    ok: bool
    samples: int                       # states checked
    segment: int | None = None         # index i of the bad segment path[i] -> path[i+1] (or of the bad waypoint)
    point: tuple | None = None         # the first invalid configuration
    reason: str | None = None

    def __bool__(self) -> bool:
        return self.ok


def dense_samples(q0, q1, step: float):
    """Yield (t, q) for q = q0 + (q1 - q0) * t, t = j / n, j = 1..n, n = ceil(max|q1 - q0| / step): q1 included.

    The sampling of the dense re-check; CollisionChecker.is_segment_valid uses it too, so that a segment it
    accepts passes verify_path.
    """
    q0 = np.asarray(q0, dtype=float)
    q1 = np.asarray(q1, dtype=float)
    delta = q1 - q0
    n = max(1, math.ceil(float(np.max(np.abs(delta))) / step))
    for j in range(1, n):
        yield j / n, q0 + delta * (j / n)
    # q1 itself, not q0 + delta: that sum can round a waypoint at a joint limit one ulp beyond it.
    yield 1.0, q1.copy()


def verify_path(checker, path, step: float | None = None) -> PathReport:
    """Re-check every waypoint and every segment of `path` (n, dof) at `step` [rad, inf-norm].

    The default step is a quarter of the checker's planning resolution. Samples go in order from the start, so
    the reported point is the first invalid one along the path; explanations come from `checker.explain`.
    """
    path = np.asarray(path, dtype=float)
    if path.ndim != 2 or path.shape[0] < 1 or path.shape[1] != checker.robot.dof:
        return PathReport(False, 0, None, None, f"path must have shape (n, {checker.robot.dof}), got {path.shape}")
    step = checker.resolution / 4 if step is None else float(step)
    if not step > 0:
        raise ValueError(f"step must be > 0 rad, got {step}")
    count = 0
    why = checker.explain(path[0])
    count += 1
    if why:
        return PathReport(False, count, 0, tuple(path[0]), f"waypoint 0: {why}")
    for i in range(len(path) - 1):
        for t, q in dense_samples(path[i], path[i + 1], step):
            count += 1
            why = checker.explain(q)
            if why:
                where = f"waypoint {i + 1}" if t == 1.0 else f"segment {i} at t = {t:.3f}"
                return PathReport(False, count, i, tuple(q), f"{where}: {why}")
    return PathReport(True, count)
