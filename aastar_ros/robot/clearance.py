"""How far the robot may move from a state and still keep every margin of a collision checker (Coal distances).

A joint offset dq moves any robot point by at most W(dq) = sum(levers * |dq|) metres (CollisionChecker.levers):
move the joints one at a time, joint j moving every point by at most levers[j] |dq_j|. The same walk bounds how
much two robot bodies (links, attached bodies, or one of each) come closer: joint j moves both rigidly together when
both are beyond it in the chain, one of them by at most levers[j] |dq_j| otherwise, and neither when neither is.
So if every checked pair is farther apart than its margin by c at a state q, every state q + dq with W(dq) <= c
keeps every margin, obstacle pairs and self pairs alike. The trajectory step uses this to widen its corner blends
where the robot is far from everything and to leave out replay checks that such a bound already proves
(robot/trajectory.py).
"""

from __future__ import annotations

import math
import threading
import weakref
from contextlib import contextmanager

import numpy as np
import pinocchio as pin


class Clearance:
    """Distance queries on the geometry of one CollisionChecker, with model and geometry data of their own.

    The checker's pairs, in its order: robot links with obstacles and with each other (the SRDF's enabled
    pairs), attached bodies with obstacles and links, and attached bodies with each other; obstacle pairs keep the
    checker's margin, all others its self_margin (label[2] of CollisionChecker._pair_labels). Thread-safe with
    respect to the checker (it shares only read-only geometry).
    """

    def __init__(self, checker):
        self._model = checker.robot.model
        self._geom = checker._geom
        self._data = self._model.createData()
        self._gdata = pin.GeometryData(self._geom)
        obstacle = np.array([label[2] for label in checker._pair_labels], dtype=bool)
        self._margins = np.where(obstacle, checker.margin, getattr(checker, "self_margin", 0.0))
        self._lower, self._upper = checker.robot.lower, checker.robot.upper
        self.levers = np.asarray(checker.levers, dtype=float)
        self.queries = 0

    def __call__(self, qs: np.ndarray) -> np.ndarray:
        """Return per row of `qs` (n, dof) the clearance [m]: the smallest (distance - margin) over the pairs,
        negative where a margin is violated, and -inf outside the joint limits."""
        qs = np.ascontiguousarray(qs, dtype=float).reshape(-1, len(self.levers))
        out = np.empty(len(qs))
        results = self._gdata.distanceResults
        for i, q in enumerate(qs):
            self.queries += 1
            if np.any(q < self._lower) or np.any(q > self._upper):
                out[i] = -math.inf
                continue
            pin.computeDistances(self._model, self._data, self._geom, self._gdata, q)
            if len(results) == 0:
                out[i] = math.inf
                continue
            d = np.fromiter((r.min_distance for r in results), float, len(results))
            out[i] = float(np.min(d - self._margins))
        return out


class NativeClearance:
    """The compiled twin of Clearance (aastar_native._clearance): the same answers, and states_to_check as one
    call (the trajectory step's replay check, robot/trajectory.states_to_check) that releases the GIL."""

    def __init__(self, checker, compiled, twin: "NativeClearance | None" = None):
        self.levers = np.asarray(checker.levers, dtype=float)
        if twin is not None:   # the same geometry: share it, with data of its own
            self._c = twin._c.copy()
            return
        from .checker import _model_text

        obstacle = np.array([label[2] for label in checker._pair_labels], dtype=bool)
        margins = np.where(obstacle, checker.margin, getattr(checker, "self_margin", 0.0))
        self._c = compiled.Clearance(_model_text(checker.robot.model), checker._geom.saveToString(),
                                     margins.tolist(), np.ones(len(margins)).tolist(),
                                     checker.robot.lower.tolist(), checker.robot.upper.tolist())

    @property
    def queries(self) -> int:
        return int(self._c.queries)

    def __call__(self, qs: np.ndarray) -> np.ndarray:
        return self._c(np.ascontiguousarray(qs, dtype=float).reshape(-1, len(self.levers)))

    def states_to_check(self, states: np.ndarray, travel: float, forced: np.ndarray, near_run: int) -> np.ndarray:
        return self._c.states_to_check(np.ascontiguousarray(states, dtype=float), float(travel),
                                       np.ascontiguousarray(forced, dtype=bool), int(near_run))


def _compiled():
    try:
        from aastar_native import _clearance
    except ImportError:
        return None
    return _clearance


_PROTOTYPES: "weakref.WeakKeyDictionary" = weakref.WeakKeyDictionary()  # checker geometry -> compiled queries
_PER_THREAD = threading.local()   # .queries: checker geometry -> {(backend, settings): queries of this thread}


def clearance_of(checker, backend: str = "auto"):
    """Return the distance queries of `checker`, or None if it offers none.

    A checker may bring its own (an attribute `clearance`, a callable (n, dof) -> (n,) [m]); a CollisionChecker
    gets a NativeClearance on its geometry when the compiled one is installed and the checker's backend is
    "native" (backend "auto"), else a Clearance ("python"); any other checker none (the trajectory step then
    keeps its fixed bounds). Built once per geometry, margins and thread: a checker's copies (one per request)
    share its geometry, and building the compiled queries (serialising it) or their data costs milliseconds.
    """
    own = getattr(checker, "clearance", None)
    if callable(own):
        return own
    if not all(hasattr(checker, name) for name in ("_geom", "_pair_labels", "robot", "margin", "levers")):
        return None
    native = backend == "native" or (backend == "auto" and getattr(checker, "backend", "python") == "native")
    compiled = _compiled() if native else None
    if backend == "native" and compiled is None:
        raise ValueError("backend 'native': the compiled distance queries are not installed")
    key = ("native" if compiled is not None else "python", _settings(checker))
    bound = getattr(_PER_THREAD, "bound", None)
    if bound:
        held = bound.get(id(checker._geom))
        if held is not None and held[0] is checker._geom and held[1] == key:
            return held[2]
    per_geometry = getattr(_PER_THREAD, "queries", None)
    if per_geometry is None:
        per_geometry = _PER_THREAD.queries = weakref.WeakKeyDictionary()
    found = per_geometry.setdefault(checker._geom, {})
    if key not in found:
        found[key] = _build(checker, compiled, key)
    return found[key]


def _build(checker, compiled, key):
    if compiled is None:
        return Clearance(checker)
    proto = _PROTOTYPES.get(checker._geom)
    if proto is None or proto[1] != key[1]:
        proto = (NativeClearance(checker, compiled), key[1])
        _PROTOTYPES[checker._geom] = proto
    return NativeClearance(checker, compiled, twin=proto[0])


_POOLS: "weakref.WeakKeyDictionary" = weakref.WeakKeyDictionary()   # geometry -> {key: [free queries]}
_POOL_LOCK = threading.Lock()


@contextmanager
def borrowed(checker):
    """Within the block, clearance_of(checker) on this thread answers with queries taken from a pool per geometry
    (built when none is free) and given back after: a node's executor threads share a few instances rather than
    each building its own (model and geometry data, about a millisecond) on its first request."""
    usable = all(hasattr(checker, name) for name in ("_geom", "_pair_labels", "robot", "margin", "levers")) and \
        not callable(getattr(checker, "clearance", None))
    if not usable:
        yield
        return
    native = getattr(checker, "backend", "python") == "native"
    compiled = _compiled() if native else None
    key = ("native" if compiled is not None else "python", _settings(checker))
    geom = checker._geom
    with _POOL_LOCK:
        free = _POOLS.setdefault(geom, {}).setdefault(key, [])
        queries = free.pop() if free else None
    if queries is None:
        queries = _build(checker, compiled, key)
    bound = getattr(_PER_THREAD, "bound", None)
    if bound is None:
        bound = _PER_THREAD.bound = {}
    previous = bound.get(id(geom))
    bound[id(geom)] = (geom, key, queries)
    try:
        yield
    finally:
        if previous is None:
            bound.pop(id(geom), None)
        else:
            bound[id(geom)] = previous
        with _POOL_LOCK:
            _POOLS.setdefault(geom, {}).setdefault(key, []).append(queries)


def _settings(checker) -> tuple:
    """What the queries depend on beside the geometry: the margins, the pairs and the joint limits."""
    return (float(checker.margin), float(getattr(checker, "self_margin", 0.0)), len(checker._pair_labels),
            tuple(checker.robot.lower.tolist()), tuple(checker.robot.upper.tolist()))
