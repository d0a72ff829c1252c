"""RRTConnect (Kuffner and LaValle's bidirectional rapidly-exploring random trees) on the planner's own checks.

The portfolio's sampling member (robot/planner.py lets it take turns with the search): where the lattice search
is slow (narrow gaps between posts, half-turn transfers past a column), random trees grown from both ends often
meet sooner. It sees the world only through the same two callables as the search (`is_state_valid(q)`,
`is_motion_valid(a, b)`), samples uniformly within the joint limits, and extends by at most `step` (Euclidean,
joint space) per edge, as OMPL's RRTConnect does with its range. It works in time slices (`run_for`) so that it
can take turns; its random generator is seeded, so a run of the same turns gives the same tree.
"""

from __future__ import annotations

import time
from typing import Callable

import numpy as np

from .errors import InvalidInputError


class _Tree:
    """Nodes (rows of a growing array) and each node's parent index (-1 for the root)."""

    def __init__(self, root: np.ndarray):
        self.q = np.empty((256, len(root)))
        self.q[0] = root
        self.parent = [-1]
        self.n = 1

    def add(self, q: np.ndarray, parent: int) -> int:
        if self.n == len(self.q):
            self.q = np.concatenate([self.q, np.empty_like(self.q)])
        self.q[self.n] = q
        self.parent.append(parent)
        self.n += 1
        return self.n - 1

    def nearest(self, q: np.ndarray) -> int:
        d = self.q[:self.n] - q
        return int(np.argmin(np.einsum("ij,ij->i", d, d)))

    def branch(self, i: int) -> list[np.ndarray]:
        """Return the nodes from the root to node i."""
        out = []
        while i >= 0:
            out.append(self.q[i])
            i = self.parent[i]
        return out[::-1]


class RRTConnect:
    """One RRTConnect plan from `start` to `goal` (valid states), advanced in time slices.

    lower, upper: the sampling box [rad] (the joint limits); step: the longest edge [rad, Euclidean];
    seed: of the random generator. `path` is the path found ((n, dof) array, start to goal) or None; `states`,
    `motions` count the checks made; `iterations` the samples drawn.
    """

    #: Extension outcomes.
    TRAPPED, ADVANCED, REACHED = 0, 1, 2

    def __init__(self, start, goal, is_state_valid: Callable, is_motion_valid: Callable, lower, upper,
                 step: float, seed: int = 0):
        self.start, self.goal = np.asarray(start, dtype=float), np.asarray(goal, dtype=float)
        self.lower, self.upper = np.asarray(lower, dtype=float), np.asarray(upper, dtype=float)
        if self.start.shape != self.lower.shape or self.goal.shape != self.lower.shape:
            raise InvalidInputError("start, goal and the limits must have one value per joint")
        if not step > 0:
            raise InvalidInputError(f"step must be > 0 rad, got {step!r}")
        self.step = float(step)
        self._state_valid, self._motion_valid = is_state_valid, is_motion_valid
        self.rng = np.random.default_rng(seed)
        self.trees = [_Tree(self.start), _Tree(self.goal)]   # [0] grows from the start
        self._a = 0                                          # the tree that extends next
        self.path: np.ndarray | None = None
        self.states = self.motions = self.iterations = 0
        self.time = 0.0

    def _valid(self, a: np.ndarray, b: np.ndarray) -> bool:
        self.states += 1
        if not self._state_valid(b):
            return False
        self.motions += 1
        return bool(self._motion_valid(a, b))

    def _extend(self, tree: _Tree, target: np.ndarray) -> tuple[int, int]:
        """Grow `tree` one edge towards `target`; return (outcome, index of the new node or -1)."""
        near = tree.nearest(target)
        q_near = tree.q[near]
        delta = target - q_near
        dist = float(np.sqrt(delta @ delta))
        if dist <= self.step:
            new, outcome = target, self.REACHED
        else:
            new, outcome = q_near + delta * (self.step / dist), self.ADVANCED
        if not self._valid(q_near, new):
            return self.TRAPPED, -1
        return outcome, tree.add(np.array(new), near)

    def run_for(self, seconds: float) -> bool:
        """Grow the trees for about `seconds` (at least one sample); return True once a path is found."""
        return self._run(None, time.perf_counter() + max(0.0, seconds))

    def run_samples(self, samples: int, deadline: float | None = None) -> bool:
        """Draw `samples` more samples (fewer once `deadline`, a perf_counter() time, has passed); return True once
        a path is found. Turns counted in samples give the same trees on any machine."""
        return self._run(max(1, int(samples)), deadline)

    def _run(self, samples: int | None, end: float | None) -> bool:
        if self.path is not None:
            return True
        t0 = time.perf_counter()
        try:
            while True:
                self.iterations += 1
                a, b = self.trees[self._a], self.trees[1 - self._a]
                sample = self.rng.uniform(self.lower, self.upper)
                outcome, i = self._extend(a, sample)
                if outcome != self.TRAPPED:
                    target = a.q[i].copy()
                    while True:     # connect: the other tree heads for the new node until blocked or there
                        reached, j = self._extend(b, target)
                        if reached != self.ADVANCED:
                            break
                    if reached == self.REACHED:
                        half_a, half_b = a.branch(i), b.branch(j)
                        if self._a == 0:
                            self.path = np.array(half_a + half_b[::-1][1:])
                        else:
                            self.path = np.array(half_b + half_a[::-1][1:])
                        return True
                self._a = 1 - self._a
                if samples is not None:
                    samples -= 1
                    if samples <= 0:
                        return False
                if end is not None and time.perf_counter() >= end:
                    return False
        finally:
            self.time += time.perf_counter() - t0
