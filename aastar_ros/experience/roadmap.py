"""The roadmap of solved paths as an immutable in-memory graph: nodes, edges, usage, merging and eviction.

Nodes are configurations [rad] with stable integer ids (the store never reuses an id), edges join two nodes
with their joint-space length [rad, Euclidean]. A `Roadmap` is a snapshot: changes make a new snapshot
(`apply`), so concurrent queries each keep the one they started with. A new snapshot shares what did not
change with the one it came from (`Layered` maps, `_RowBuffer` arrays), so a change costs about its own size,
not the roadmap's.

Merge rule: a point of an added path closer than `merge_radius` [rad, inf-norm] to a node (one already in the
roadmap, or one this path added before it) becomes that node; the node keeps its position. Hence no two nodes
are ever closer than the radius, and every stored point lies within it of its node. An edge a merge creates
was not checked as such; like every roadmap edge it is checked in the current scene before a query uses it.

Eviction: above `max_nodes` nodes, the least recently used nodes (then the least used, then the oldest) go
with their edges, down to `evict_to` of the cap; above `max_edges` edges, the least recently used edges.
The nodes and edges of the path being added are never evicted by its own addition.
"""

from __future__ import annotations

import math
import threading
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Iterable, NamedTuple, Sequence

import numpy as np
from scipy.spatial import cKDTree   # imported here: its first import takes longer than a query's head start

from ..core.errors import InvalidInputError


class GrownIndex:
    """The nearest-node index of a roadmap that grew from an indexed one: the older one's kd-tree over its rows
    (the first rows of the new one: ids only grow, and a node keeps its position) and a small kd-tree over the
    rows added since. It answers `query` and `query_ball_point` as one cKDTree over all rows (the same distances:
    both trees compute them; rows into the new roadmap's positions), so a large roadmap's next snapshot
    (`Roadmap.apply`, from `Roadmap.GROWN_INDEX_MIN` nodes) and a fleet node's copy get their index without
    building a tree over every node after every write. `for_roadmap` returns None when the new roadmap
    did not grow from the old one (a removal, a reset) or grew by more than `limit` rows: then the tree is
    built whole."""

    def __init__(self, base, base_ids: np.ndarray, positions: np.ndarray):
        self.base, self.base_ids, self.m = base, base_ids, len(base_ids)
        self.n = len(positions)
        self.extra = cKDTree(positions[self.m:]) if self.n > self.m else None

    @classmethod
    def for_roadmap(cls, old: Roadmap, new: Roadmap, limit: int = 4096) -> "GrownIndex | None":
        tree = old._tree
        if tree is None or new.node_count < 1:
            return None
        base, base_ids = (tree.base, tree.base_ids) if isinstance(tree, GrownIndex) else (tree, old.ids)
        m = len(base_ids)
        if new.node_count < m or new.node_count - m > limit or not np.array_equal(new.ids[:m], base_ids):
            return None
        return cls(base, base_ids, new.positions)

    def query(self, x, k: int = 1, p: float = 2, distance_upper_bound: float = np.inf):
        """cKDTree.query over all rows (k an int; x one point or an array of them; missing: inf and row n)."""
        x = np.asarray(x, dtype=float)
        points = x.reshape(-1, x.shape[-1])
        d0, i0 = self.base.query(points, k=k, p=p, distance_upper_bound=distance_upper_bound)
        d0, i0 = np.asarray(d0).reshape(len(points), k), np.asarray(i0).reshape(len(points), k)
        i0 = np.where(i0 >= self.m, self.n, i0)
        if self.extra is not None:
            d1, i1 = self.extra.query(points, k=k, p=p, distance_upper_bound=distance_upper_bound)
            d1, i1 = np.asarray(d1).reshape(len(points), k), np.asarray(i1).reshape(len(points), k)
            i1 = np.where(i1 >= self.n - self.m, self.n, i1 + self.m)
            d, i = np.concatenate([d0, d1], axis=1), np.concatenate([i0, i1], axis=1)
            order = np.argsort(d, axis=1, kind="stable")[:, :k]
            d0, i0 = np.take_along_axis(d, order, axis=1), np.take_along_axis(i, order, axis=1)
        if k == 1:
            d0, i0 = d0[:, 0], i0[:, 0]
        return (d0[0], i0[0]) if x.ndim == 1 else (d0, i0)

    def query_ball_point(self, x, r: float):
        rows = self.base.query_ball_point(x, r)
        if self.extra is None:
            return rows
        more = self.extra.query_ball_point(x, r)
        return [list(a) + [j + self.m for j in b] for a, b in zip(rows, more)]


@dataclass(frozen=True)
class RoadmapOptions:
    """Options of a roadmap (angles in rad).

    merge_radius: points closer than this to a node [rad, inf-norm] become that node.
    max_edge_length: segments of an added path longer than this [rad, Euclidean] are split by evenly spaced
        nodes on them (points on a checked segment), so that later queries find nodes all along a solved path.
    max_nodes: size cap on nodes; above it the least used nodes are evicted.
    max_edges: size cap on edges (None = 4 * max_nodes).
    evict_to: share of a cap kept after an eviction (0 < evict_to <= 1), so that not every addition evicts.
    neighbors: candidate edges of a node: to its `neighbors` nearest nodes (unchecked; checked when used).
    connect_radius: longest candidate edge between two roadmap nodes [rad, Euclidean].
    candidate_penalty: factor (>= 1) on the length of a candidate edge: the graph search prefers the edges of
        solved paths, which held in some scene, to untried ones.
    """

    merge_radius: float = 0.05
    max_edge_length: float = 0.5
    max_nodes: int = 5000
    max_edges: int | None = None
    evict_to: float = 0.9
    neighbors: int = 8
    connect_radius: float = 1.5
    candidate_penalty: float = 1.5

    def __post_init__(self):
        def bad(name, why):
            raise InvalidInputError(f"RoadmapOptions.{name} = {getattr(self, name)!r}: {why}")
        for name in ("merge_radius", "max_edge_length", "connect_radius"):
            value = getattr(self, name)
            if not isinstance(value, (int, float)) or not value > 0 or math.isnan(value):
                bad(name, "must be > 0 rad")
        if not isinstance(self.max_nodes, int) or self.max_nodes < 2:
            bad("max_nodes", "must be an integer >= 2")
        if self.max_edges is not None and (not isinstance(self.max_edges, int) or self.max_edges < 1):
            bad("max_edges", "must be an integer >= 1 or None")
        if not 0.0 < self.evict_to <= 1.0:
            bad("evict_to", "must be in (0, 1]")
        if not isinstance(self.neighbors, int) or self.neighbors < 0:
            bad("neighbors", "must be an integer >= 0")
        if not (isinstance(self.candidate_penalty, (int, float)) and 1.0 <= self.candidate_penalty < math.inf):
            bad("candidate_penalty", "must be a finite factor >= 1")

    @property
    def edge_cap(self) -> int:
        """Return the edge cap (max_edges, or 4 * max_nodes)."""
        return self.max_edges if self.max_edges is not None else 4 * self.max_nodes


def edge_key(a: int, b: int) -> tuple[int, int]:
    """Return the key of the undirected edge between nodes a and b (smaller id first)."""
    return (a, b) if a < b else (b, a)


_MISSING = object()
_GONE = object()


class Layered(Mapping):
    """An immutable mapping as a base dict, shared with the snapshots it came from and never changed, and a dict of
    the entries changed since (a removed key holds a marker). `changed` returns the mapping after some sets and
    removals, copying only the changed entries; once the entries copied since the base was made pass the size
    of the mapping (and `FLAT_MIN`), the new one is a single dict again. A change of c entries to a mapping of
    n then costs about sqrt(2 n c) entries copied, amortised, not n; a lookup costs two dict lookups.
    """

    __slots__ = ("_base", "_delta", "_len", "_spent")
    FLAT_MIN = 512

    def __init__(self, base: dict | None = None, delta: dict | None = None, length: int | None = None,
                 spent: int = 0):
        self._base = {} if base is None else base
        self._delta = {} if delta is None else delta
        self._len = len(self._base) if length is None else length
        self._spent = spent   # entries copied into deltas since the base was made

    @classmethod
    def of(cls, mapping) -> "Layered":
        """Return `mapping` as a Layered one (a dict is shared as the base, not copied: it must not change)."""
        return mapping if isinstance(mapping, Layered) else cls(mapping)

    def get(self, key, default=None):
        value = self._delta.get(key, _MISSING)
        if value is _MISSING:
            return self._base.get(key, default)
        return default if value is _GONE else value

    def __getitem__(self, key):
        value = self._delta.get(key, _MISSING)
        if value is _MISSING:
            return self._base[key]
        if value is _GONE:
            raise KeyError(key)
        return value

    def __contains__(self, key) -> bool:
        value = self._delta.get(key, _MISSING)
        if value is _MISSING:
            return key in self._base
        return value is not _GONE

    def __len__(self) -> int:
        return self._len

    def __iter__(self):
        delta = self._delta
        if not delta:
            yield from self._base
            return
        for key in self._base:
            if key not in delta:
                yield key
        for key, value in delta.items():
            if value is not _GONE:
                yield key

    def held(self, keys) -> set:
        """Return the keys among `keys` that this mapping holds."""
        base, found = self._base, self._delta.get
        out = set()
        for key in keys:
            value = found(key, _MISSING)
            if (value is _MISSING and key in base) or (value is not _MISSING and value is not _GONE):
                out.add(key)
        return out

    def __repr__(self) -> str:
        return f"Layered({dict(self.items())!r})"

    def changed(self, sets=(), removed=()) -> "Layered":
        """Return this mapping with `sets` ((key, value) pairs or a dict) set and the keys `removed` taken out
        (first the removals, then the sets; a removed key that is not held is ignored)."""
        base, delta, length = self._base, dict(self._delta), self._len

        def held(key):
            value = delta.get(key, _MISSING)
            return key in base if value is _MISSING else value is not _GONE

        for key in removed:
            if held(key):
                length -= 1
                if key in base:
                    delta[key] = _GONE
                else:
                    del delta[key]
        items = sets if isinstance(sets, dict) else dict(sets)
        if items:
            found = delta.get
            for key in items:
                value = found(key, _MISSING)
                if value is _GONE or (value is _MISSING and key not in base):
                    length += 1
            delta.update(items)
        spent = self._spent + len(delta)
        if spent > max(self.FLAT_MIN, length):
            flat = dict(base)
            for key, value in delta.items():
                if value is _GONE:
                    del flat[key]
                else:
                    flat[key] = value
            return type(self)(flat)
        return type(self)(base, delta, length, spent)


class _RowBuffer:
    """The ids and positions of a roadmap's rows in arrays with room to grow, shared by the snapshots that grew
    from one another: a snapshot of n rows views the first n. Rows are only ever appended after the last used
    one, so a snapshot's rows never change; the snapshot that ends at the last used row appends in place, any
    other (a second change of an older snapshot) gets a new buffer."""

    def __init__(self, ids: np.ndarray, positions: np.ndarray, spare: int = 0):
        n, dof = len(ids), positions.shape[1]
        self.ids = np.empty(n + spare, dtype=np.int64)
        self.positions = np.empty((n + spare, dof), dtype=float)
        self.ids[:n], self.positions[:n] = ids, positions
        self.used = n
        self.lock = threading.Lock()

    def views(self, n: int) -> tuple[np.ndarray, np.ndarray]:
        return self.ids[:n], self.positions[:n]

    @classmethod
    def grown(cls, buffer: "_RowBuffer | None", ids: np.ndarray, positions: np.ndarray, new_ids: np.ndarray,
              new_positions: np.ndarray) -> tuple["_RowBuffer", np.ndarray, np.ndarray]:
        """Return (buffer, ids, positions) of the rows `ids`/`positions` (the first of `buffer` if it holds them)
        followed by the new rows."""
        n, k = len(ids), len(new_ids)
        if buffer is not None:
            with buffer.lock:
                if buffer.used == n and n + k <= len(buffer.ids):
                    buffer.ids[n:n + k], buffer.positions[n:n + k] = new_ids, new_positions
                    buffer.used = n + k
                    return (buffer, *buffer.views(n + k))
        out = cls(np.concatenate([ids, new_ids]), np.vstack([positions, new_positions]), spare=max(64, n + k))
        return (out, *out.views(n + k))


class Usage(NamedTuple):
    """How often a node or edge was part of a path (`uses`), and the store tick of its latest use. (A named
    tuple: a store reads one per row, and it is made several times faster than a frozen dataclass.)"""

    uses: int = 0
    last_used: int = 0


@dataclass(frozen=True)
class Change:
    """One transaction's changes to a roadmap: ids are the store's."""

    added_nodes: dict = field(default_factory=dict)      # id -> q (dof,)
    removed_nodes: frozenset = frozenset()
    added_edges: dict = field(default_factory=dict)      # (a, b) -> length
    removed_edges: frozenset = frozenset()
    node_usage: dict = field(default_factory=dict)       # id -> Usage (new value)
    edge_usage: dict = field(default_factory=dict)       # (a, b) -> Usage (new value)
    tick: int | None = None
    paths_added: int = 0


class Roadmap:
    """A snapshot of the roadmap: node positions, edges with lengths, usage. Never changed after construction.

    Args:
        dof: dimensions of a configuration.
        nodes: id -> configuration (dof,).
        edges: (a, b) with a < b -> length [rad].
        node_usage, edge_usage: id or (a, b) -> Usage (missing = never used).
        tick: the store's counter of transactions that added a path.
        generation: identifies the store's content lineage (a reset starts a new one), so that a cache keyed
            by node ids never outlives the ids it refers to.
        paths_added: paths added since the store was created or reset.
    """

    #: From this many nodes on, a roadmap that grew keeps the nearest-node index of the one it grew from and
    #: indexes its new rows alone (GrownIndex): building a kd-tree over 20,000 nodes takes about 10 ms.
    GROWN_INDEX_MIN = 20_000
    #: A snapshot of at most BRUTE_NODES nodes answers its first BRUTE_QUERIES nearest-node queries without a
    #: kd-tree (a distance to every node): the roadmap changes with every answered path, and a request that asks
    #: only whether its ends are familiar would otherwise build a tree for two queries (0.3-0.5 ms at 1,000 nodes).
    BRUTE_NODES = 8192
    BRUTE_QUERIES = 8
    _brute_left = BRUTE_QUERIES   # per snapshot: queries left before the tree is built

    def __init__(self, dof: int, nodes: dict | None = None, edges: dict | None = None,
                 node_usage: dict | None = None, edge_usage: dict | None = None, tick: int = 0,
                 generation: str = "", paths_added: int = 0, options: RoadmapOptions = RoadmapOptions()):
        self.dof = int(dof)
        nodes = nodes or {}
        self.ids = np.array(sorted(nodes), dtype=np.int64)
        self.positions = (np.array([nodes[i] for i in self.ids.tolist()], dtype=float).reshape(-1, self.dof)
                          if len(self.ids) else np.empty((0, self.dof)))
        self.row = {int(i): r for r, i in enumerate(self.ids.tolist())}
        self.edges: Mapping[tuple[int, int], float] = dict(edges or {})
        self.adjacency: Mapping[int, dict[int, float]] = {i: {} for i in self.row}
        for (a, b), length in self.edges.items():
            if a not in self.row or b not in self.row:
                raise ValueError(f"edge ({a}, {b}) refers to a node that is not in the roadmap")
            self.adjacency[a][b] = length
            self.adjacency[b][a] = length
        self.node_usage = dict(node_usage or {})
        self.edge_usage = dict(edge_usage or {})
        self.tick = int(tick)
        self.generation = generation
        self.paths_added = int(paths_added)
        self.options = options
        self._tree = None
        self._candidates: dict[int, tuple] = {}
        self._rows: _RowBuffer | None = None   # the buffer that self.ids and self.positions view, if any

    # -- size and lookup ----------------------------------------------------------------------------------------

    @property
    def node_count(self) -> int:
        return len(self.ids)

    @property
    def edge_count(self) -> int:
        return len(self.edges)

    def __contains__(self, node_id: int) -> bool:
        return node_id in self.row

    def position(self, node_id: int) -> np.ndarray:
        """Return the configuration of node `node_id`."""
        return self.positions[self.row[node_id]]

    def usage(self, node_id: int) -> Usage:
        return self.node_usage.get(node_id, Usage())

    def _kdtree(self):
        if self._tree is None and self.node_count:
            self._tree = cKDTree(self.positions)
        return self._tree

    def nearest(self, q, k: int, radius: float = math.inf, p: float = 2) -> list[tuple[float, int]]:
        """Return up to k (distance, id) of the nodes nearest to q [rad, Minkowski p-norm], closer than radius."""
        if k <= 0 or not self.node_count:
            return []
        k = min(k, self.node_count)
        if self._tree is None and self._brute_left > 0 and self.node_count <= self.BRUTE_NODES:
            self._brute_left -= 1
            return self._nearest_by_distances(np.asarray(q, dtype=float), k, radius, p)
        tree = self._kdtree()
        dist, idx = tree.query(np.asarray(q, dtype=float), k=k, p=p,
                               distance_upper_bound=radius if math.isfinite(radius) else np.inf)
        dist, idx = np.atleast_1d(dist), np.atleast_1d(idx)
        return [(float(d), int(self.ids[i])) for d, i in zip(dist.tolist(), idx.tolist()) if i < self.node_count]

    def _nearest_by_distances(self, q: np.ndarray, k: int, radius: float, p: float) -> list[tuple[float, int]]:
        """nearest() from the distances to every node (equal distances: the lower row first)."""
        diff = np.abs(self.positions - q)
        if p == np.inf:
            d = diff.max(axis=1)
        elif p == 2:
            d = np.sqrt(np.einsum("ij,ij->i", diff, diff))
        else:
            d = (diff ** p).sum(axis=1) ** (1.0 / p)
        if k == 1:
            order = np.array([int(np.argmin(d))])
        elif k < len(d):
            part = np.argpartition(d, k - 1)[:k]
            order = part[np.lexsort((part, d[part]))]
        else:
            order = np.argsort(d, kind="stable")
        near = d[order]
        if math.isfinite(radius):
            order = order[near < radius]
            near = near[near < radius]
        ids = self.ids
        return [(float(dist), int(ids[r])) for dist, r in zip(near.tolist(), order.tolist())]

    def merge_target(self, q, radius: float) -> int | None:
        """Return the node nearest to q [inf-norm] if it is closer than `radius`, else None."""
        found = self.nearest(q, 1, p=np.inf)
        if found and found[0][0] < radius:
            return found[0][1]
        return None

    def candidates(self, node_id: int) -> tuple[tuple[int, float], ...]:
        """Return (id, length) of the node's candidate edges: its nearest nodes within connect_radius."""
        cached = self._candidates.get(node_id)
        if cached is None:
            opts = self.options
            near = self.nearest(self.position(node_id), opts.neighbors + 1, opts.connect_radius)
            cached = tuple((other, d) for d, other in near if other != node_id)
            self._candidates[node_id] = cached
        return cached

    def within(self, q, radius: float) -> list[int]:
        """Return the ids of the nodes closer than `radius` to q [rad, inf-norm]."""
        if not self.node_count:
            return []
        d = np.max(np.abs(self.positions - np.asarray(q, dtype=float)), axis=1)
        return [int(self.ids[r]) for r in np.flatnonzero(d < radius)]

    def holds_path(self, start, goal, radius: float | None = None) -> bool:
        """Return True if stored edges join a node near `start` to a node near `goal` (within the merge radius).

        This is what an added path leaves behind while none of its nodes and edges is evicted.
        """
        radius = self.options.merge_radius if radius is None else radius
        targets = set(self.within(goal, radius))
        stack = self.within(start, radius)
        seen = set(stack)
        while stack:
            u = stack.pop()
            if u in targets:
                return True
            for v in self.adjacency[u]:
                if v not in seen:
                    seen.add(v)
                    stack.append(v)
        return False

    # -- changes ------------------------------------------------------------------------------------------------

    def apply(self, change: Change) -> "Roadmap":
        """Return the roadmap with `change` applied (this snapshot stays as it is).

        A change that adds only ids above every id held (what the stores give: their ids grow) is applied by
        copying this snapshot's arrays and dicts and touching only what changed (_applied); any other by
        building the roadmap again (_rebuilt). Both give the same roadmap (test_roadmap_graph.py).
        """
        out = self._applied(change)
        if out is None:
            out = self._rebuilt(change)
        out._candidates = self._carried_candidates(change, out)
        if out._tree is None and self._tree is not None and self.node_count >= self.GROWN_INDEX_MIN:
            # A large roadmap that only grew keeps its tree and indexes the new rows alone (None: built whole).
            out._tree = GrownIndex.for_roadmap(self, out)
        return out

    def _rebuilt(self, change: Change) -> "Roadmap":
        nodes = {int(i): self.positions[r] for i, r in self.row.items() if i not in change.removed_nodes}
        for i, q in change.added_nodes.items():
            nodes[int(i)] = np.asarray(q, dtype=float)
        edges = {k: v for k, v in self.edges.items()
                 if k not in change.removed_edges and k[0] in nodes and k[1] in nodes}
        edges.update(change.added_edges)
        node_usage = {i: u for i, u in self.node_usage.items() if i in nodes}
        node_usage.update({i: u for i, u in change.node_usage.items() if i in nodes})
        edge_usage = {k: u for k, u in self.edge_usage.items() if k in edges}
        edge_usage.update({k: u for k, u in change.edge_usage.items() if k in edges})
        return Roadmap(self.dof, nodes, edges, node_usage, edge_usage,
                       self.tick if change.tick is None else change.tick, self.generation,
                       self.paths_added + change.paths_added, self.options)

    def _applied(self, change: Change) -> "Roadmap | None":
        """The roadmap after `change`, sharing what did not change with this one: its maps are `Layered` over
        this one's (the inner adjacency dicts of the nodes the change touches are copied, the others shared),
        its rows this one's buffer with the new rows appended (a removal makes new arrays: rows shift). None when
        the change adds an id that is held already or not above every id held."""
        added = {int(i): q for i, q in change.added_nodes.items()}
        if added and self.node_count and min(added) <= int(self.ids[-1]):   # also when an added id is held
            return None
        removed = {int(i) for i in change.removed_nodes if int(i) in self.row}
        out = Roadmap.__new__(Roadmap)
        out.dof, out.options, out.generation = self.dof, self.options, self.generation
        out.tick = self.tick if change.tick is None else int(change.tick)
        out.paths_added = self.paths_added + int(change.paths_added)
        out._tree, out._candidates, out._rows = None, {}, None
        if not removed and not added:
            out._tree, out._rows = self._tree, self._rows   # the same rows: the same nearest-node index
        ids, positions = self.ids, self.positions
        if removed:
            keep = ~np.isin(ids, np.fromiter(removed, dtype=np.int64, count=len(removed)))
            ids, positions = ids[keep], positions[keep]
        new_ids = sorted(added)
        if new_ids:
            out._rows, ids, positions = _RowBuffer.grown(
                None if removed else self._rows, ids, positions, np.array(new_ids, dtype=np.int64),
                np.array([np.asarray(added[i], dtype=float) for i in new_ids], dtype=float).reshape(-1, self.dof))
        out.ids, out.positions = ids, positions
        if removed:
            out.row = dict(zip(ids.tolist(), range(len(ids))))
        else:
            out.row = Layered.of(self.row).changed(zip(new_ids, range(len(self.ids), len(ids))))
        # Edges: those of removed nodes and the removed ones go, the added ones come (they may replace a length).
        old_adjacency, touched = self.adjacency, {}

        def inner(u):
            found = touched.get(u)
            if found is None:
                found = touched[u] = dict(old_adjacency[u]) if u in old_adjacency else {}
            return found

        gone = {k for k in change.removed_edges if k in self.edges}
        for u in removed:
            gone.update(edge_key(u, v) for v in old_adjacency[u])
        for a, b in gone:
            if a not in removed:
                inner(a).pop(b, None)
            if b not in removed:
                inner(b).pop(a, None)
        for i in new_ids:
            touched[i] = {}
        ends = {u for key in change.added_edges for u in key}
        unknown = ends - Layered.of(out.row).held(ends)
        for (a, b), length in change.added_edges.items():
            if a in unknown or b in unknown:
                raise ValueError(f"edge ({a}, {b}) refers to a node that is not in the roadmap")
            inner(a)[b] = length
            inner(b)[a] = length
        for u in removed:
            touched.pop(u, None)
        out.adjacency = Layered.of(old_adjacency).changed(touched, removed)
        out.edges = Layered.of(self.edges).changed(change.added_edges, gone)
        used = change.edge_usage
        out.edge_usage = Layered.of(self.edge_usage).changed({k: used[k] for k in out.edges.held(used.keys())}, gone)
        used = change.node_usage
        out.node_usage = Layered.of(self.node_usage).changed(
            {i: used[i] for i in Layered.of(out.row).held(used.keys())}, removed)
        return out

    def _carried_candidates(self, change: Change, new: "Roadmap") -> dict:
        """Return the candidate lists still true after `change`: a list goes stale when one of its nodes is
        removed, or when a node is added within connect_radius of its owner (it may be among the nearest)."""
        if not self._candidates or self._tree is None:
            return {}
        stale = set(change.removed_nodes)
        if change.added_nodes:
            added = np.array([np.asarray(q, dtype=float) for q in change.added_nodes.values()])
            for rows in self._tree.query_ball_point(added, self.options.connect_radius):
                stale.update(int(self.ids[r]) for r in rows)
        removed = change.removed_nodes
        return {u: c for u, c in self._candidates.items()
                if u in new.row and u not in stale and not any(v in removed for v, _ in c)}

    def with_options(self, options: RoadmapOptions) -> "Roadmap":
        """Return the same graph under other options (candidate edges depend on them)."""
        return Roadmap(self.dof, {int(i): self.positions[r] for i, r in self.row.items()}, self.edges,
                       self.node_usage, self.edge_usage, self.tick, self.generation, self.paths_added, options)


# -- merging ---------------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class MergePlan:
    """How a path enters a roadmap.

    new_points: configurations of the nodes to create, in order (index j = ("new", j) in `sequence`).
    sequence: the path as node references, ("node", id) or ("new", j), consecutive repeats removed.
    edges: consecutive pairs of `sequence` (references as there), with their lengths [rad].
    """

    new_points: tuple
    sequence: tuple
    edges: tuple


def subdivide(path: np.ndarray, max_length: float) -> np.ndarray:
    """Return `path` with evenly spaced points inserted on every segment longer than max_length [rad, L2]."""
    path = np.asarray(path, dtype=float)
    if len(path) < 2:
        return path.copy()
    out = [path[0]]
    for a, b in zip(path[:-1], path[1:]):
        pieces = max(1, math.ceil(float(np.linalg.norm(b - a)) / max_length - 1e-12))
        for j in range(1, pieces):
            out.append(a + (b - a) * (j / pieces))
        out.append(b)
    return np.array(out)


def merge_path(roadmap: Roadmap, path, radius: float, max_edge_length: float = math.inf) -> MergePlan:
    """Return how `path` (n, dof) enters `roadmap` under the merge rule (see the module's docstring).

    A point takes the nearest node [inf-norm] among the roadmap's and the ones this path created before it,
    when that node is closer than `radius`; otherwise it becomes a new node.
    """
    path = checked_path(path, roadmap.dof, max_edge_length)
    nearest = []
    for q in path:
        found = roadmap.nearest(q, 1, p=np.inf)
        nearest.append(found[0] if found else None)
    return merge_onto(path, nearest, roadmap.position, radius)


def checked_path(path, dof: int, max_edge_length: float) -> np.ndarray:
    """Return `path` as an (n, dof) array of finite values, its segments longer than `max_edge_length` split;
    InvalidInputError otherwise."""
    path = np.asarray(path, dtype=float)
    if path.ndim != 2 or path.shape[1] != dof:
        raise InvalidInputError(f"a path must have shape (n, {dof}), got {path.shape}")
    if not np.all(np.isfinite(path)):
        raise InvalidInputError("a path has a non-finite value")
    if math.isfinite(max_edge_length):
        path = subdivide(path, max_edge_length)
    return path


def merge_onto(path: np.ndarray, nearest, position, radius: float) -> MergePlan:
    """The merge rule for a checked `path`, given per point its nearest held node, `nearest[r]` = (distance
    [inf-norm], id) or None, and `position(id)` of a held node: each point takes the nearest of that node and the
    nodes this path created before it when closer than `radius`, else becomes a new node.

    The nodes a path creates are points of the path, so their distances to later points are read from the path's
    table of point-to-point distances (one array operation; paths of more than 256 points compute them point
    by point instead)."""
    n = len(path)
    gaps = np.abs(path[:, None, :] - path[None, :, :]).max(axis=2) if 1 < n <= 256 else None
    new_rows: list[int] = []   # the rows of the path that became new nodes, in order
    sequence: list[tuple] = []
    for r, found in enumerate(nearest):
        best, best_d = None, radius
        if found is not None and found[0] < best_d:
            best_d, best = float(found[0]), ("node", int(found[1]))
        if new_rows:
            d = gaps[r, new_rows] if gaps is not None else np.abs(path[new_rows] - path[r]).max(axis=1)
            j = int(d.argmin())
            if d[j] < best_d:
                best_d, best = float(d[j]), ("new", j)
        if best is None:
            best = ("new", len(new_rows))
            new_rows.append(r)
        if not sequence or sequence[-1] != best:
            sequence.append(best)
    new_points = [path[r].copy() for r in new_rows]

    def at(ref):
        return position(ref[1]) if ref[0] == "node" else new_points[ref[1]]

    edges = tuple((a, b, float(np.linalg.norm(at(b) - at(a)))) for a, b in zip(sequence[:-1], sequence[1:]))
    return MergePlan(tuple(new_points), tuple(sequence), edges)


# -- eviction --------------------------------------------------------------------------------------------------


def eviction_order(roadmap: Roadmap) -> list[int]:
    """Return the node ids in eviction order: least recently used first, then least used, then oldest."""
    return sorted(roadmap.row, key=lambda i: (roadmap.usage(i).last_used, roadmap.usage(i).uses, i))


def plan_eviction(roadmap: Roadmap, protected_nodes: Iterable[int] = (),
                  protected_edges: Iterable[tuple[int, int]] = ()) -> tuple[frozenset, frozenset]:
    """Return (node ids, edge keys) to evict so that `roadmap` is within its caps (see the module's docstring).

    Edges of evicted nodes are not listed; they go with their nodes.
    """
    opts = roadmap.options
    keep_nodes = set(protected_nodes)
    keep_edges = set(protected_edges)
    nodes: set[int] = set()
    if roadmap.node_count > opts.max_nodes:
        target = max(1, int(opts.max_nodes * opts.evict_to))
        excess = roadmap.node_count - target
        for i in eviction_order(roadmap):
            if excess <= 0:
                break
            if i not in keep_nodes:
                nodes.add(i)
                excess -= 1
    left = [k for k in roadmap.edges if k[0] not in nodes and k[1] not in nodes]
    edges: set[tuple[int, int]] = set()
    if len(left) > opts.edge_cap:
        target = max(1, int(opts.edge_cap * opts.evict_to))
        excess = len(left) - target

        def order(k):
            u = roadmap.edge_usage.get(k, Usage())
            return (u.last_used, u.uses, k)

        for k in sorted(left, key=order):
            if excess <= 0:
                break
            if k not in keep_edges:
                edges.add(k)
                excess -= 1
    return frozenset(nodes), frozenset(edges)
