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
             deadline: Callable[[], bool] | None = None, rounds: int = 0,
             cut_motion_valid: Callable[[np.ndarray, np.ndarray], bool] | None = None) -> tuple[np.ndarray, int]:
    """Return (the shortcut path, the number of motion checks it made).

    First a greedy pass (`greedy_shortcut`); then up to `rounds` rounds of corner cutting (`cut_corners`),
    each followed by another greedy pass, while they still shorten the path. Corner cutting is off by default
    (what it costs and gives: docs/tuning.md#shortcut); its new points hug the obstacles, so its segments can
    be checked with a stricter `cut_motion_valid`.
    `deadline`, when given and true, stops the work and returns the path as far as it got (always valid).

    Args:
        path: (n, k) configurations, start first, goal last.
        is_motion_valid: (q0, q1) -> bool for the straight segment q0 -> q1 (endpoints already valid).
        deadline: optional callable, true once the time for shortcutting is up.
        rounds: corner-cutting rounds at most (default 0: the greedy pass only).
        cut_motion_valid: the motion check of the segments corner cutting makes (default is_motion_valid); a
            stricter one (finer samples) keeps its points, which hug the obstacles, clear of them.
    """
    out, checks = greedy_shortcut(path, is_motion_valid, deadline)
    for _ in range(rounds):
        if deadline is not None and deadline():
            break
        cut, spent = cut_corners(out, cut_motion_valid or is_motion_valid, deadline)
        checks += spent
        if len(cut) == len(out) and np.array_equal(cut, out):
            break
        out, spent = greedy_shortcut(cut, is_motion_valid, deadline)
        checks += spent
    return out, checks


def greedy_shortcut(path: np.ndarray, is_motion_valid: Callable[[np.ndarray, np.ndarray], bool],
                    deadline: Callable[[], bool] | None = None) -> tuple[np.ndarray, int]:
    """Keep only the points a straight checked segment cannot skip; return (path, motion checks).

    From each kept point i the goal is tried first (one check often straightens a whole path in free space).
    Otherwise the chord is extended by a galloping search: points i + 2, i + 4, i + 8, ... while the motion
    check accepts the chord to them, then a bisection between the last accepted point and the first refused
    one. That takes O(log d) checks for a chord over d points instead of d, and it reaches at least as far as
    extending point by point would (every point before the first refused one is accepted). Segments of the
    input path itself are taken as valid. The result keeps start and goal and only points of the input.
    """
    path = np.asarray(path, dtype=float)
    n = len(path)
    if n <= 2:
        return path.copy(), 0
    keep = [0]
    checks = 0
    i = 0

    def more_time() -> bool:
        return deadline is None or not deadline()

    while i < n - 1:
        if not more_time():
            keep.extend(range(i + 1, n))
            break
        lo = i + 1   # reached: a segment of the input
        if lo < n - 1:
            checks += 1
            if is_motion_valid(path[i], path[n - 1]):
                lo = n - 1
            else:
                hi, step = n - 1, 1   # hi: refused
                while lo + step < hi and more_time():
                    checks += 1
                    if not is_motion_valid(path[i], path[lo + step]):
                        hi = lo + step
                        break
                    lo += step
                    step *= 2
                while hi - lo > 1 and more_time():
                    mid = (lo + hi) // 2
                    checks += 1
                    if is_motion_valid(path[i], path[mid]):
                        lo = mid
                    else:
                        hi = mid
        keep.append(lo)
        i = lo
    return path[keep].copy(), checks


#: Fractions of the two adjacent segments tried when a corner is cut, largest cut first.
CUT_FRACTIONS = (0.5, 0.25, 0.125)


def cut_corners(path: np.ndarray, is_motion_valid: Callable[[np.ndarray, np.ndarray], bool],
                deadline: Callable[[], bool] | None = None) -> tuple[np.ndarray, int]:
    """Replace each corner w by two points on its segments, joined straight; return (path, motion checks).

    For the corner w between u (the last point of the new path, on the segment into w) and v (the next
    input point), p = w + f (prev - w) and r = w + f (v - w) are tried for f in CUT_FRACTIONS. A cut is
    kept when u -> p, p -> r and r -> v all pass the motion check, so every segment of the result has been
    checked itself (or is a segment of the input). Each kept cut shortens the path (triangle inequality);
    a corner no cut passes stays.
    """
    path = np.asarray(path, dtype=float)
    n = len(path)
    if n <= 2:
        return path.copy(), 0
    out = [path[0]]
    checks = 0
    for i in range(1, n - 1):
        u, w, v = out[-1], path[i], path[i + 1]
        cut = None
        if deadline is None or not deadline():
            for f in CUT_FRACTIONS:
                p, r = w + f * (path[i - 1] - w), w + f * (v - w)
                same = bool(np.array_equal(u, p))
                segments = [(p, r), (r, v)] if same else [(p, r), (u, p), (r, v)]
                ok = True
                for a, b in segments:   # the cut segment first: it is the one most likely to collide
                    checks += 1
                    if not is_motion_valid(a, b):
                        ok = False
                        break
                if ok:
                    cut = [r] if same else [p, r]
                    break
        out += cut if cut is not None else [w]
    out.append(path[-1])
    return np.array(out), checks


def path_length(path: np.ndarray) -> float:
    """Return the sum of the segment lengths (Euclidean, in joint space) of `path`."""
    path = np.asarray(path, dtype=float)
    return float(np.linalg.norm(np.diff(path, axis=0), axis=1).sum()) if len(path) > 1 else 0.0
