"""What the two roadmap stores (SQLite store.py, PostgreSQL pg_store.py) share: the meta rows' checks, the rows
read back into a Roadmap, and the plan of one addition (merge, usage, eviction) that each writes in its own SQL.

Format "aastar_ros/roadmap", version 1, on both backends.
"""

from __future__ import annotations

import json
import math
import time
from dataclasses import dataclass, field
from typing import Callable, Iterable, Sequence

import numpy as np

from .errors import RoadmapStoreError
from .roadmap import (Change, MergePlan, Roadmap, RoadmapOptions, Usage, checked_path, edge_key, merge_onto,
                      merge_path, plan_eviction)

FORMAT = "aastar_ros/roadmap"
VERSION = 1


class Foreign(RoadmapStoreError):
    """The store is a sound roadmap of another robot or joint set."""


def recent_or_refreshed(store, max_age: float, refresh: Callable[[], None]):
    """The snapshot(max_age) of both stores (store.py, pg_store.py): with max_age > 0 and the store open, the
    roadmap as last read or written when the store looked at its data less than max_age seconds ago
    (store._checked, time.monotonic()) or its own write holds store._mutex; else `refresh()` under the mutex and
    the roadmap after it."""
    if max_age > 0 and store._conn is not None:
        if time.monotonic() - store._checked < max_age or not store._mutex.acquire(blocking=False):
            return store._snapshot
    else:
        store._mutex.acquire()
    try:
        refresh()
        return store._snapshot
    finally:
        store._mutex.release()


@dataclass(frozen=True)
class Added:
    """What one addition did: node ids of the path in order, nodes created, nodes and edges evicted.

    queued: the addition is not stored yet (the store's server is away): it is kept in order and written when
    the server is back; path_nodes is then empty and nodes/edges are the size of the copy in memory.
    duplicate: an addition with the same key was stored before (a retry of an acknowledged write): nothing done.
    """

    path_nodes: tuple
    created: int
    evicted_nodes: int
    evicted_edges: int
    nodes: int
    edges: int
    queued: bool = False
    duplicate: bool = False


def new_meta(robot: str, joints: Sequence[str], generation: str, created: str, **extra) -> dict:
    """Return the meta rows of a new store (values as text)."""
    meta = {"format": FORMAT, "version": str(VERSION), "robot": robot, "joints": json.dumps(list(joints)),
            "dof": str(len(joints)), "generation": generation, "tick": "0", "paths_added": "0", "created": created}
    meta.update({k: str(v) for k, v in extra.items()})
    return meta


def check_meta(meta: dict, robot: str, joints: Sequence[str], error: Callable[[str], Exception],
               foreign: Callable[[str], Exception], counters: Iterable[str] = ("tick", "paths_added")) -> None:
    """Raise error(problem) when a meta field is wrong, foreign(problem) when the store is another joint set's."""
    if meta.get("format") != FORMAT:
        raise error(f"field 'format' is {meta.get('format')!r}, expected {FORMAT!r}")
    if meta.get("version") != str(VERSION):
        raise error(f"format version {meta.get('version')!r} is not supported (this build reads {VERSION})")
    try:
        stored = tuple(json.loads(meta.get("joints", "null")) or ())
    except (TypeError, ValueError):
        raise error("field 'joints' is not a JSON list") from None
    if meta.get("robot") != robot or stored != tuple(joints):
        raise foreign(f"it belongs to robot {meta.get('robot')!r} with joints {list(stored)}, "
                      f"not {robot!r} with {list(joints)}")
    for key in counters:
        try:
            if int(meta.get(key, "x")) < 0:
                raise ValueError
        except ValueError:
            raise error(f"field '{key}' is {meta.get(key)!r}, must be an integer >= 0") from None
    if not meta.get("generation"):
        raise error("field 'generation' is missing")


def opened(where, snapshot: Roadmap, existed: bool) -> str:
    """Return the log line of a store that opened `snapshot` at `where` (an existing roadmap, or a new one)."""
    if not existed:
        return f"no roadmap at {where}: starting an empty one"
    return (f"loaded roadmap {where}: {snapshot.node_count} nodes, {snapshot.edge_count} edges, "
            f"{snapshot.paths_added} paths added")


def node_of(row, dof: int, error: Callable[[str], Exception]) -> tuple[int, np.ndarray, Usage]:
    """Return (id, q, usage) of a node row (id, q bytes, uses, last_used); raise error naming a bad row."""
    node_id, blob, uses, last_used = row[:4]
    width = 8 * dof
    if isinstance(blob, memoryview):
        blob = bytes(blob)
    if not isinstance(blob, bytes) or len(blob) != width:
        size = len(blob) if isinstance(blob, bytes) else repr(blob)
        raise error(f"node {node_id}: q has {size} bytes, expected {width} ({dof} float64)")
    q = np.frombuffer(blob, dtype="<f8").copy()
    if not np.all(np.isfinite(q)):
        raise error(f"node {node_id}: q has a non-finite value")
    return int(node_id), q, Usage(int(uses), int(last_used))


def edge_of(row, error: Callable[[str], Exception]) -> tuple[tuple[int, int], float, Usage]:
    """Return ((a, b), length, usage) of an edge row (a, b, length, uses, last_used); raise error on a bad one."""
    a, b, length, uses, last_used = row[:5]
    if not (isinstance(length, float) and math.isfinite(length) and length >= 0):
        raise error(f"edge ({a}, {b}): length {length!r} is not a distance >= 0")
    return (int(a), int(b)), float(length), Usage(int(uses), int(last_used))


def nodes_of(rows, dof: int, error: Callable[[str], Exception]) -> tuple[list, np.ndarray, list]:
    """node_of over many rows at once: (ids, q as one (n, dof) array, usages); error names the first bad row."""
    rows = rows if isinstance(rows, list) else list(rows)
    width = 8 * dof
    blobs = [bytes(r[1]) if isinstance(r[1], memoryview) else r[1] for r in rows]
    if not all(isinstance(b, bytes) and len(b) == width for b in blobs):
        for row in rows:
            node_of(row, dof, error)
    q = np.frombuffer(b"".join(blobs), dtype="<f8").reshape(len(rows), dof).copy()
    finite = np.isfinite(q).all(axis=1)
    if not finite.all():
        node_of(rows[int(np.argmin(finite))], dof, error)
    return [int(r[0]) for r in rows], q, [Usage(int(r[2]), int(r[3])) for r in rows]


def edges_of(rows, error: Callable[[str], Exception]) -> tuple[list, list, list]:
    """edge_of over many rows at once: (keys, lengths, usages); error names the first bad row."""
    rows = rows if isinstance(rows, list) else list(rows)
    lengths = [r[2] for r in rows]
    if not (all(type(x) is float for x in lengths)
            and (not lengths or bool(np.all(np.isfinite(lengths)) and min(lengths) >= 0))):
        for row in rows:
            edge_of(row, error)
    return ([(int(r[0]), int(r[1])) for r in rows], lengths,
            [Usage(int(r[3]), int(r[4])) for r in rows])


def roadmap_of(meta: dict, node_rows: Iterable, edge_rows: Iterable, dof: int, options: RoadmapOptions,
               error: Callable[[str], Exception]) -> Roadmap:
    """Return the Roadmap of a store's rows; raise error(problem) naming the first bad row."""
    ids, q, usages = nodes_of(node_rows, dof, error)
    nodes, node_usage = dict(zip(ids, q)), dict(zip(ids, usages))
    keys, lengths, usages = edges_of(edge_rows, error)
    for key in keys:
        if key[0] not in nodes or key[1] not in nodes:
            raise error(f"edge {key} refers to a missing node")
    edges, edge_usage = dict(zip(keys, lengths)), dict(zip(keys, usages))
    return Roadmap(dof, nodes, edges, node_usage, edge_usage, int(meta["tick"]), meta["generation"],
                   int(meta["paths_added"]), options)


@dataclass(frozen=True)
class Addition:
    """One path's addition, planned on the roadmap as last committed: what to write and what it gives.

    node_updates: ids of existing nodes whose use is counted; edge_rows: new edges ((a, b), length);
    edge_updates: existing edges whose use is counted; gone_nodes, gone_edges: evicted; new: the roadmap after.
    """

    tick: int
    sequence: tuple
    node_updates: tuple
    edge_rows: tuple
    edge_updates: tuple
    gone_nodes: frozenset
    gone_edges: frozenset
    new: Roadmap
    added: Added


def plan_addition(old: Roadmap, path, options: RoadmapOptions, used_nodes: Iterable[int],
                  used_edges: Iterable[tuple[int, int]],
                  insert_nodes: Callable[[list, int], list[int]]) -> Addition:
    """Plan the addition of `path` (n, dof) to `old`; insert_nodes(points, tick) stores the new nodes and returns
    their ids in order (the backends' id columns give them). The rest is written from the returned Addition."""
    tick = old.tick + 1
    plan = merge_path(old, np.asarray(path, dtype=float), options.merge_radius, options.max_edge_length)
    new_ids = list(insert_nodes(list(plan.new_points), tick)) if plan.new_points else []
    ids = {("new", j): i for j, i in enumerate(new_ids)}
    sequence = tuple(ids[r] if r[0] == "new" else r[1] for r in plan.sequence)
    created = set(new_ids)
    node_usage, node_updates = {}, []
    for i in dict.fromkeys(list(sequence) + [int(i) for i in used_nodes]):
        if i in created:
            node_usage[i] = Usage(1, tick)
        elif i > 0 and i in old:
            node_usage[i] = Usage(old.usage(i).uses + 1, tick)
            node_updates.append(i)
    added_edges, edge_usage, edge_rows = {}, {}, []
    for ra, rb, length in plan.edges:
        key = edge_key(*(ids[r] if r[0] == "new" else r[1] for r in (ra, rb)))
        if key in old.edges or key in added_edges:
            continue   # counted below with the used edges
        added_edges[key] = length
        edge_usage[key] = Usage(1, tick)
        edge_rows.append((key, length))
    path_edges = [edge_key(a, b) for a, b in zip(sequence[:-1], sequence[1:])]
    edge_updates = []
    for key in dict.fromkeys(path_edges + [edge_key(int(a), int(b)) for a, b in used_edges]):
        if key in old.edges and key not in edge_usage:
            edge_usage[key] = Usage(old.edge_usage.get(key, Usage()).uses + 1, tick)
            edge_updates.append(key)
    grown = old.apply(Change(added_nodes=dict(zip(new_ids, plan.new_points)), added_edges=added_edges,
                             node_usage=node_usage, edge_usage=edge_usage, tick=tick, paths_added=1))
    gone_nodes, gone_edges = plan_eviction(grown, set(sequence), set(path_edges))
    new = grown.apply(Change(removed_nodes=gone_nodes, removed_edges=gone_edges)) \
        if gone_nodes or gone_edges else grown
    added = Added(sequence, len(new_ids), len(gone_nodes), old.edge_count + len(added_edges) - new.edge_count,
                  new.node_count, new.edge_count)
    return Addition(tick, sequence, tuple(node_updates), tuple(edge_rows), tuple(edge_updates), gone_nodes,
                    gone_edges, new, added)



# -- a batch of additions (one PostgreSQL transaction) --------------------------------------------------------


class _Overlay:
    """A roadmap as `base` plus changes that only add nodes and edges and count uses (no removal): what
    plan_addition reads of a roadmap, without building a Roadmap (and its kd-tree) per addition. A point's
    nearest node is the nearer of base's kd-tree answer and the added nodes' (searched one by one; base's on a
    tie)."""

    def __init__(self, base: Roadmap):
        self.base = base
        self.dof, self.options = base.dof, base.options
        self.tick, self.paths_added = base.tick, 0
        self.added_nodes: dict[int, np.ndarray] = {}
        self.added_edges: dict[tuple[int, int], float] = {}
        self.node_usage: dict[int, Usage] = {}
        self.edge_usage: dict[tuple[int, int], Usage] = {}
        self._buffer = np.empty((0, base.dof))   # the added nodes' positions in its first rows, room to grow
        self._point_ids: list[int] = []
        self._index, self._indexed = None, 0   # a kd-tree over the first `_indexed` added nodes

    def add_nodes(self, nodes: dict) -> None:
        if nodes:
            self.added_nodes.update(nodes)
            block = np.array(list(nodes.values()), dtype=float).reshape(len(nodes), self.dof)
            m, k = len(self._point_ids), len(block)
            if m + k > len(self._buffer):
                grown = np.empty((max(2 * len(self._buffer), m + k, 64), self.dof))
                grown[:m] = self._buffer[:m]
                self._buffer = grown
            self._buffer[m:m + k] = block
            self._point_ids.extend(int(i) for i in nodes)

    @property
    def node_count(self) -> int:
        return self.base.node_count + len(self.added_nodes)

    @property
    def edge_count(self) -> int:
        return self.base.edge_count + len(self.added_edges)

    def __contains__(self, node_id: int) -> bool:
        return node_id in self.added_nodes or node_id in self.base

    def has_edge(self, key: tuple[int, int]) -> bool:
        return key in self.added_edges or key in self.base.edges

    def position(self, node_id: int) -> np.ndarray:
        q = self.added_nodes.get(node_id)
        return self.base.position(node_id) if q is None else np.asarray(q, dtype=float)

    def usage(self, node_id: int) -> Usage:
        found = self.node_usage.get(node_id)
        return self.base.usage(node_id) if found is None else found

    def edge_use(self, key: tuple[int, int]) -> Usage:
        found = self.edge_usage.get(key)
        return self.base.edge_usage.get(key, Usage()) if found is None else found

    def merge(self, path, radius: float, max_edge_length: float) -> MergePlan:
        """roadmap.merge_path on this overlay, its nearest-node queries asked for all points of the path at once:
        the same MergePlan. Only nodes closer than `radius` can take a point, so the queries look no farther:
        base's kd-tree, a kd-tree over the added nodes once more than 256 came since the last one was built (a
        change feed's), and an array of distances to the others."""
        path = checked_path(path, self.dof, max_edge_length)
        base, n = self.base, len(path)
        dist, near = np.full(n, np.inf), [None] * n
        if base.node_count:
            d, idx = base._kdtree().query(path, k=1, p=np.inf, distance_upper_bound=radius)
            d, idx = np.asarray(d, dtype=float).reshape(n), np.asarray(idx).reshape(n)
            for r in np.flatnonzero(idx < base.node_count).tolist():
                dist[r], near[r] = d[r], int(base.ids[idx[r]])
        m = len(self._point_ids)
        if m - self._indexed > 256:
            from scipy.spatial import cKDTree

            self._index, self._indexed = cKDTree(self._buffer[:m].copy()), m
        if self._indexed:
            d, idx = self._index.query(path, k=1, p=np.inf, distance_upper_bound=radius)
            d, idx = np.asarray(d, dtype=float).reshape(n), np.asarray(idx).reshape(n)
            for r in np.flatnonzero((idx < self._indexed) & (d < dist)).tolist():
                dist[r], near[r] = d[r], self._point_ids[int(idx[r])]
        if m > self._indexed:
            d = np.abs(self._buffer[None, self._indexed:m, :] - path[:, None, :]).max(axis=2)
            j = d.argmin(axis=1)
            dj = d[np.arange(n), j]
            for r in np.flatnonzero(dj < dist).tolist():
                dist[r], near[r] = dj[r], self._point_ids[self._indexed + int(j[r])]
        return merge_onto(path, [None if i is None else (float(d), int(i)) for d, i in zip(dist.tolist(), near)],
                          self.position, radius)

    def change(self) -> Change:
        return Change(added_nodes=dict(self.added_nodes), added_edges=dict(self.added_edges),
                      node_usage=dict(self.node_usage), edge_usage=dict(self.edge_usage), tick=self.tick,
                      paths_added=self.paths_added)

    def roadmap(self) -> Roadmap:
        """The Roadmap this overlay stands for."""
        if not (self.added_nodes or self.added_edges or self.node_usage or self.edge_usage or self.paths_added
                or self.tick != self.base.tick):
            return self.base
        return self.base.apply(self.change())


@dataclass
class Segment:
    """The rows of consecutive additions of a batch, written in this order: inserts, use counts, deletions. Only
    the last addition of a segment may evict, so no row of a segment is written after one it deletes.

    nodes: new nodes (id, q, uses, last_used, created), with their usage at the segment's end; edges: new edges
    (a, b, length, uses, last_used, created), likewise; node_counts, edge_counts: rows stored before the segment,
    id or (a, b) -> (uses to add, last_used); gone_nodes, gone_edges: evicted; keys: the stored additions' keys.
    """

    nodes: list = field(default_factory=list)
    edges: list = field(default_factory=list)
    node_counts: dict = field(default_factory=dict)
    edge_counts: dict = field(default_factory=dict)
    gone_nodes: frozenset = frozenset()
    gone_edges: frozenset = frozenset()
    keys: list = field(default_factory=list)


@dataclass
class BatchPlan:
    """Additions of a batch planned one after the other: what each gave (`added`), the rows to write
    (`segments`), the last tick, the next unused node id, the additions stored (not duplicates), and the roadmap
    after them (`roadmap()`, built when asked: after the commit, not while the writers wait)."""

    added: list
    segments: list
    tick: int
    next_id: int
    paths: int
    view: "_Overlay"

    def roadmap(self) -> Roadmap:
        return self.view.roadmap()


def plan_batch(old: Roadmap, items, options: RoadmapOptions, next_id: int, stored_keys=frozenset(),
               feed: Change | None = None) -> BatchPlan:
    """Plan the additions `items`, (path, used_nodes, used_edges, key) each, one after the other on `old` (with
    `feed`, the changes other writers committed since `old`, applied first); new nodes take the ids next_id,
    next_id + 1, ... in order. A key in `stored_keys`, or one of an earlier item, makes its item a duplicate
    (Added.duplicate, nothing planned).

    The same merges, ids, usage, ticks and evictions as plan_addition on each item in turn (test_fleet.py
    compares them), without a roadmap built per item: the additions accumulate on an overlay of `old`, and a
    roadmap is built only where an eviction needs the whole graph.
    """
    if feed is not None and (feed.removed_nodes or feed.removed_edges):
        old, feed = old.apply(feed), None
    view = _Overlay(old)
    if feed is not None:
        view.add_nodes({int(i): q for i, q in feed.added_nodes.items()})
        view.added_edges.update(feed.added_edges)
        view.node_usage.update(feed.node_usage)
        view.edge_usage.update(feed.edge_usage)
        view.tick = old.tick if feed.tick is None else int(feed.tick)
        view.paths_added = feed.paths_added
    seen = set(stored_keys)
    out, segments, paths = [], [], 0
    segment, born = Segment(), {}   # born: id or (a, b) of the segment's new rows -> (q or length, created tick)

    def close(state, gone_nodes=frozenset(), gone_edges=frozenset()):
        for i, (q, created) in born.items():
            if isinstance(i, tuple):
                u = state.edge_use(i)
                segment.edges.append((i[0], i[1], q, u.uses, u.last_used, created))
            else:
                u = state.usage(i)
                segment.nodes.append((i, q, u.uses, u.last_used, created))
        segment.gone_nodes, segment.gone_edges = gone_nodes, gone_edges
        segments.append(segment)

    for path, used_nodes, used_edges, key in items:
        if key is not None and key in seen:
            out.append(Added((), 0, 0, 0, view.node_count, view.edge_count, duplicate=True))
            continue
        if key is not None:
            seen.add(key)
            segment.keys.append(key)
        paths += 1
        tick = view.tick + 1
        plan = view.merge(path, options.merge_radius, options.max_edge_length)
        new_ids = list(range(next_id, next_id + len(plan.new_points)))
        next_id += len(plan.new_points)
        ids = {("new", j): i for j, i in enumerate(new_ids)}
        sequence = tuple(ids[r] if r[0] == "new" else r[1] for r in plan.sequence)
        created = set(new_ids)
        node_usage = {}
        for i in dict.fromkeys(list(sequence) + [int(i) for i in used_nodes]):
            if i in created:
                node_usage[i] = Usage(1, tick)
            elif i > 0 and i in view:
                node_usage[i] = Usage(view.usage(i).uses + 1, tick)
                if i not in born:
                    segment.node_counts[i] = (segment.node_counts.get(i, (0, 0))[0] + 1, tick)
        added_edges, edge_usage = {}, {}
        for ra, rb, length in plan.edges:
            k = edge_key(*(ids[r] if r[0] == "new" else r[1] for r in (ra, rb)))
            if view.has_edge(k) or k in added_edges:
                continue   # counted below with the used edges
            added_edges[k] = length
            edge_usage[k] = Usage(1, tick)
        path_edges = [edge_key(a, b) for a, b in zip(sequence[:-1], sequence[1:])]
        for k in dict.fromkeys(path_edges + [edge_key(int(a), int(b)) for a, b in used_edges]):
            if view.has_edge(k) and k not in edge_usage:
                edge_usage[k] = Usage(view.edge_use(k).uses + 1, tick)
                if k not in born:
                    segment.edge_counts[k] = (segment.edge_counts.get(k, (0, 0))[0] + 1, tick)
        edges_before = view.edge_count
        view.add_nodes(dict(zip(new_ids, plan.new_points)))
        view.added_edges.update(added_edges)
        view.node_usage.update(node_usage)
        view.edge_usage.update(edge_usage)
        view.tick, view.paths_added = tick, view.paths_added + 1
        born.update({i: (np.asarray(q, dtype=float), tick) for i, q in zip(new_ids, plan.new_points)})
        born.update({k: (length, tick) for k, length in added_edges.items()})
        gone_nodes = gone_edges = frozenset()
        if view.node_count > options.max_nodes or view.edge_count > options.edge_cap:
            grown = view.roadmap()
            gone_nodes, gone_edges = plan_eviction(grown, set(sequence), set(path_edges))
            if gone_nodes or gone_edges:
                close(view, gone_nodes, gone_edges)
                segment, born = Segment(), {}
                view = _Overlay(grown.apply(Change(removed_nodes=gone_nodes, removed_edges=gone_edges)))
            else:
                view = _Overlay(grown)
        out.append(Added(sequence, len(new_ids), len(gone_nodes), edges_before + len(added_edges) - view.edge_count,
                         view.node_count, view.edge_count))
    if segment.keys or born or segment.node_counts or segment.edge_counts:
        close(view)
    return BatchPlan(out, segments, view.tick, next_id, paths, view)
