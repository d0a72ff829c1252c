"""Shortcutting a found path: straight segments between its own points, each one checked.

A lattice path moves along the matrix rows (with the unit matrix one joint at a time), so in joint space it is
longer than the route it follows. `shortcut` replaces runs of points by the straight segment between the first
and the last point of the run whenever the motion check accepts that segment. It is deterministic (no random
pairs, unlike a sampling-based simplifier), keeps the start and the goal exactly, only keeps points of the
input path, and is never longer: every chord is at most as long as the sub-path it replaces (triangle
inequality). The search's result (rows, cost, #P_opt, bound) stays the lattice path's; learning never sees
the shortcut.
"""

from __future__ import annotations

from typing import Callable

import numpy as np


def shortcut(path: np.ndarray, is_motion_valid: Callable[[np.ndarray, np.ndarray], bool],
             deadline: Callable[[], bool] | None = None) -> tuple[np.ndarray, int]:
    """Return (the shortcut path, the number of motion checks it made).

    From each kept point the goal is tried first (one check often straightens a whole path in free space);
    otherwise the segment is extended point by point while the motion check accepts it. Segments of the input
    path itself are taken as valid (the search checked them). `deadline`, when given and true, stops the
    shortcutting and keeps the rest of the path as it is.

    Args:
        path: (n, k) configurations, start first, goal last.
        is_motion_valid: (q0, q1) -> bool for the straight segment q0 -> q1 (endpoints already valid).
        deadline: optional callable, true once the time for shortcutting is up.
    """
    path = np.asarray(path, dtype=float)
    n = len(path)
    if n <= 2:
        return path.copy(), 0
    keep = [0]
    checks = 0
    i = 0
    while i < n - 1:
        if deadline is not None and deadline():
            keep.extend(range(i + 1, n))
            break
        j = i + 1
        if j < n - 1:
            checks += 1
            if is_motion_valid(path[i], path[n - 1]):
                j = n - 1
            else:
                while j + 1 < n - 1:
                    checks += 1
                    if not is_motion_valid(path[i], path[j + 1]):
                        break
                    j += 1
        keep.append(j)
        i = j
    return path[keep].copy(), checks


def path_length(path: np.ndarray) -> float:
    """Return the sum of the segment lengths (Euclidean, in joint space) of `path`."""
    path = np.asarray(path, dtype=float)
    return float(np.linalg.norm(np.diff(path, axis=0), axis=1).sum()) if len(path) > 1 else 0.0
