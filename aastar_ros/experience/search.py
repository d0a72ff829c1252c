"""Graph search over a roadmap for one query: A* over stored and candidate edges, validated lazily.

A query adds two virtual nodes, START and GOAL, joined by candidate edges to their nearest roadmap nodes.
Edges are of three kinds: "stored" (a motion of a solved path), "candidate" (between near nodes, never
tried; its length counts `candidate_penalty` times) and "local" (a path the local planner found in the
current scene, a polyline known to be valid). `lazy_shortest_path` searches with every edge not known to be
invalid, asks for the validity of the unknown edges of the path it found, and searches again after a refusal:
it returns the shortest path of the graph restricted to valid edges (Lazy PRM, Bohlin and Kavraki 2000),
while checking only edges that lay on a shortest path at some point.
"""

from __future__ import annotations

import heapq
import itertools
import math
from typing import Generator, MutableMapping

import numpy as np

from .roadmap import Roadmap, edge_key

#: Ids of the query's virtual nodes (store ids are >= 1).
START = -1
GOAL = -2


class QueryGraph:
    """The roadmap plus a query's start and goal; neighbours, lengths and kinds of edges.

    Args:
        roadmap: the snapshot to search.
        start, goal: configurations [rad] of the virtual nodes START and GOAL.
        end_neighbors: candidate edges of START and GOAL (to their nearest roadmap nodes, any distance).
    """

    def __init__(self, roadmap: Roadmap, start, goal, end_neighbors: int | None = None):
        self.roadmap = roadmap
        self.start = np.asarray(start, dtype=float)
        self.goal = np.asarray(goal, dtype=float)
        k = roadmap.options.neighbors if end_neighbors is None else end_neighbors
        self.end_candidates = {START: tuple((i, d) for d, i in roadmap.nearest(self.start, k)),
                               GOAL: tuple((i, d) for d, i in roadmap.nearest(self.goal, k))}
        self._to_end = {START: {i: d for i, d in self.end_candidates[START]},
                        GOAL: {i: d for i, d in self.end_candidates[GOAL]}}
        self.local: dict[tuple[int, int], np.ndarray] = {}   # key -> polyline from key[0] to key[1]
        self._local_adj: dict[int, dict[int, float]] = {}
        self._to_goal = None   # distance of every roadmap node to the goal, by row, computed on first use
        self._neighbors: dict[int, tuple] = {}   # u -> ((v, weight), ...), built on first use

    def position(self, u: int) -> np.ndarray:
        if u == START:
            return self.start
        if u == GOAL:
            return self.goal
        return self.roadmap.position(u)

    def heuristic(self, u: int, target: int) -> float:
        """Return the straight distance [rad] from u to `target` (a lower bound on any path's weight)."""
        if target == GOAL and u >= 0:
            if self._to_goal is None:
                self._to_goal = np.linalg.norm(self.roadmap.positions - self.goal, axis=1).tolist()
            return self._to_goal[self.roadmap.row[u]]
        return math.dist(self.position(u).tolist(), self.position(target).tolist())

    def add_local(self, u: int, v: int, polyline) -> None:
        """Add a local edge u -> v along `polyline` (first point at u, last at v), valid in the current scene.

        It replaces any other edge between u and v for this query.
        """
        polyline = np.asarray(polyline, dtype=float)
        key = edge_key(u, v)
        self.local[key] = polyline if key == (u, v) else polyline[::-1].copy()
        length = float(np.linalg.norm(np.diff(polyline, axis=0), axis=1).sum())
        self._local_adj.setdefault(u, {})[v] = length
        self._local_adj.setdefault(v, {})[u] = length
        self._neighbors.pop(u, None)
        self._neighbors.pop(v, None)

    def kind(self, u: int, v: int) -> str:
        """Return the kind of edge u - v: "local", "stored" or "candidate"."""
        if edge_key(u, v) in self.local:
            return "local"
        if u >= 0 and v >= 0 and v in self.roadmap.adjacency.get(u, ()):
            return "stored"
        return "candidate"

    def neighbors(self, u: int) -> tuple:
        """Return ((v, weight), ...) of every edge at u (each neighbour once; a stored edge over a candidate)."""
        cached = self._neighbors.get(u)
        if cached is None:
            cached = self._neighbors[u] = tuple(self._edges_at(u).items())
        return cached

    def _edges_at(self, u: int) -> dict:
        out: dict[int, float] = {}
        penalty = self.roadmap.options.candidate_penalty
        if u in (START, GOAL):
            for v, d in self.end_candidates[u]:
                out[v] = d * penalty
        else:
            for v, d in self.roadmap.candidates(u):
                out[v] = d * penalty
            for end in (START, GOAL):
                d = self._to_end[end].get(u)
                if d is not None:
                    out[end] = d * penalty
            for v, d in self.roadmap.adjacency.get(u, {}).items():
                out[v] = d
        out.update(self._local_adj.get(u, {}))   # a local edge replaces any other between the same nodes
        return out

    def expand(self, path) -> np.ndarray:
        """Return the configurations along a node path: node positions, local edges' polylines in between."""
        points = [self.position(path[0])]
        for u, v in zip(path[:-1], path[1:]):
            key = edge_key(u, v)
            if key in self.local:
                line = self.local[key] if key == (u, v) else self.local[key][::-1]
                points.extend(line[1:])
            else:
                points.append(self.position(v))
        return np.array(points)


def shortest_path(graph: QueryGraph, source: int, target: int, refused=frozenset(),
                  counter: list | None = None, epsilon: float = 1.0) -> tuple[list[int], float] | None:
    """Return (node path, weight) of a shortest path by A* (Euclidean heuristic), or None.

    refused: edge keys to leave out (a local edge is never left out). counter: a one-element list that gets
    the number of expanded nodes added (the search's work). epsilon: inflation of the heuristic (>= 1); the
    path's weight is then at most epsilon times the shortest (weighted A*), for far fewer expanded nodes.
    """
    local = graph.local

    def h(u):
        return epsilon * graph.heuristic(u, target)

    tie = itertools.count()
    best = {source: 0.0}
    parent = {source: None}
    heap = [(h(source), next(tie), source)]
    closed = set()
    pops = 0
    while heap:
        _, _, u = heapq.heappop(heap)
        if u in closed:
            continue
        closed.add(u)
        pops += 1
        if u == target:
            path = [u]
            while parent[path[-1]] is not None:
                path.append(parent[path[-1]])
            if counter is not None:
                counter[0] += pops
            return path[::-1], best[u]
        g = best[u]
        for v, w in graph.neighbors(u):
            if v in closed:
                continue
            if refused:
                key = (u, v) if u < v else (v, u)
                if key in refused and key not in local:
                    continue
            cost = g + w
            if cost < best.get(v, math.inf):
                best[v] = cost
                parent[v] = u
                heapq.heappush(heap, (cost + h(v), next(tie), v))
    if counter is not None:
        counter[0] += pops
    return None


def check_order(edges: list) -> list:
    """Return the edges alternately from both ends: the ends (connections of start and goal) are the least sure."""
    out, lo, hi = [], 0, len(edges) - 1
    while lo <= hi:
        out.append(edges[lo])
        if hi != lo:
            out.append(edges[hi])
        lo, hi = lo + 1, hi - 1
    return out


def lazy_shortest_path(graph: QueryGraph, known: MutableMapping, source: int = START, target: int = GOAL,
                       counter: list | None = None, epsilon: float = 1.0, refused: set | None = None
                       ) -> Generator[tuple[int, int], bool, tuple | None]:
    """Search lazily: yield (u, v) for each edge whose validity is needed, receive True or False by send().

    known: edge key -> bool, the validities known so far (read, and written with every answer). Local edges
    are valid. refused: the keys `known` holds False for, when the caller keeps them as a set (it is then
    updated here too); else they are collected from `known`. Return (node path, weight) of the shortest valid
    path (at most epsilon times the shortest with epsilon > 1), or None when no path is left.
    """
    if refused is None:
        refused = {k for k, ok in known.items() if ok is False}
    while True:
        found = shortest_path(graph, source, target, refused, counter, epsilon)
        if found is None:
            return None
        path, weight = found
        unknown = [(u, v) for u, v in zip(path[:-1], path[1:])
                   if graph.kind(u, v) != "local" and known.get(edge_key(u, v)) is not True]
        failed = False
        for u, v in check_order(unknown):
            ok = bool((yield (u, v)))
            known[edge_key(u, v)] = ok
            if not ok:
                refused.add(edge_key(u, v))
                failed = True
                break
        if not failed:
            return path, weight


def component(graph: QueryGraph, source: int, known: MutableMapping) -> set[int]:
    """Return the nodes reachable from `source` over edges not known to be invalid."""
    seen, stack = {source}, [source]
    while stack:
        u = stack.pop()
        for v, _ in graph.neighbors(u):
            if v not in seen and (known.get(edge_key(u, v)) is not False or graph.kind(u, v) == "local"):
                seen.add(v)
                stack.append(v)
    return seen
