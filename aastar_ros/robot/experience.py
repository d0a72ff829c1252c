"""Planning from experience: the roadmap of solved paths with Adaptive AA* as its local planner, in turns with the
plain search.

A query (RoadmapQuery) joins start and goal to the roadmap by candidate edges to their nearest nodes and
searches the graph lazily (experience/search.py): every edge it would use is checked in the current scene
first (the nodes' states, then the motion, with the checker the search uses), and a refused edge is skipped for
that scene only. When an end cannot be joined by a straight motion, a short budgeted AA* search (the robot
planner, the paper's "local planner within a probabilistic roadmap frame") joins it to the nearest node it can.
The path found is shortcut (core/shortcut.py), and each of its segments is a motion checked in the current
scene, so a roadmap answer passes the same checks as a searched one.

Validity is cached per scene: the key holds the obstacles, the attached bodies and the checker's margins and resolutions (and the
store's generation, so that cached ids never outlive a reset). An obstacle added across a stored path makes its
edges invalid under the new key only; when the obstacle goes, the old key's answers apply again.

`Experience.plan` runs the roadmap query in turns with the plain AA* search (see `ExperienceOptions`), so a
request never waits long for a roadmap that cannot help, and the first path found answers.
"""

from __future__ import annotations

import math
import sqlite3
import threading
import time
from collections import OrderedDict
from dataclasses import dataclass, replace

import numpy as np

from ..core import (CONNECT, AdaptiveMatrix, BudgetExceededError, InvalidGoalError, InvalidStartError,
                    LearnedMatrix, PlanCanceledError, PlanResult, SearchExhaustedError, path_length, shortcut)
from ..core.learning import current_and_initial
from ..experience import (GOAL, START, QueryGraph, RoadmapError, RoadmapStore, component, edge_key,
                          lazy_shortest_path)
from ..experience.store import Added
from .checker import CollisionChecker
from .trajectory import motion_checks_prove_contact_free


#: Expansions of the local planner between two pauses of the query.
LOCAL_SLICE = 10
#: A roadmap the store found current less than this long ago [s] is planned on without asking the store again: what
#: another process wrote to a shared store is seen that much later at most. This process's own additions are in the
#: store's snapshot as soon as they are written.
SNAPSHOT_MAX_AGE_S = 0.1


@dataclass(frozen=True)
class ExperienceOptions:
    """How the roadmap query takes turns with the plain search, and how it joins the roadmap (times in s).

    plain_first, head_start, share and familiar_radius were chosen on generated workcells of tune seeds
    (docs/roadmap.md#choosing-the-turns); the other fields are first choices.

    plain_first: expansions of the plain search before the roadmap's first turn (2 or more: the start's expansion
        tries the straight motion to the goal, and a run paused at one expansion has not yet popped the goal it
        reached; 0: the roadmap first, after a check of the straight motion, see Experience.plan).
    head_start: roadmap work [s] after those, before the turns.
    share: share of the wall-clock time the roadmap gets in the turns that follow (0 < share < 1).
    slice_expansions: expansions of the plain search per turn.
    local_expansions: expansion budget of one local AA* search that joins an end to the roadmap.
    local_attempts: local searches per query at most.
    end_neighbors: candidate edges from the start and from the goal to their nearest roadmap nodes.
    graph_epsilon: inflation of the graph search's heuristic (>= 1): a roadmap path at most this many times
        longer than the shortest, for far fewer graph nodes expanded (the shortcut straightens it anyway).
    shortcut: straighten the roadmap path between its own points (checked motions), as the plain search does.
    familiar_radius: [rad, largest joint difference] when the start and the goal both lie this close to roadmap
        nodes (a task like one answered before), the roadmap goes first, as with plain_first 0; 0 = never.
    """

    plain_first: int = 50
    head_start: float = 0.01
    share: float = 0.25
    slice_expansions: int = 50
    local_expansions: int = 150
    local_attempts: int = 2
    end_neighbors: int = 8
    graph_epsilon: float = 1.5
    shortcut: bool = True
    familiar_radius: float = 0.2

    def __post_init__(self):
        if not (self.head_start >= 0 and math.isfinite(self.head_start)):
            raise ValueError(f"head_start must be a finite time >= 0 s, got {self.head_start!r}")
        if not 0.0 < self.share < 1.0:
            raise ValueError(f"share must be in (0, 1), got {self.share!r}")
        if not isinstance(self.plain_first, int) or self.plain_first < 0:
            raise ValueError(f"plain_first must be an integer >= 0, got {self.plain_first!r}")
        for name in ("slice_expansions", "local_expansions", "end_neighbors"):
            if not isinstance(getattr(self, name), int) or getattr(self, name) < 1:
                raise ValueError(f"{name} must be an integer >= 1, got {getattr(self, name)!r}")
        if not (self.graph_epsilon >= 1.0 and math.isfinite(self.graph_epsilon)):
            raise ValueError(f"graph_epsilon must be a finite factor >= 1, got {self.graph_epsilon!r}")
        if not (self.familiar_radius >= 0 and math.isfinite(self.familiar_radius)):
            raise ValueError(f"familiar_radius must be a finite angle >= 0 rad, got {self.familiar_radius!r}")
        if not isinstance(self.local_attempts, int) or self.local_attempts < 0:
            raise ValueError(f"local_attempts must be an integer >= 0, got {self.local_attempts!r}")


def matrix_answer(matrix: AdaptiveMatrix | LearnedMatrix, result: PlanResult) -> str:
    """Return which matrix found a search's path: "initial_matrix", or "learned_matrix" when it differs
    ("rrtconnect" for the planner's sampling member, PlannerOptions.sampler)."""
    if result.matrix == "sampler":
        return "rrtconnect"
    current, initial = current_and_initial(matrix)
    return "initial_matrix" if result.matrix == "initial" or current == initial else "learned_matrix"


def scene_key(checker: CollisionChecker) -> tuple:
    """Return what a validity answer depends on: the obstacles, the attached bodies, the margins and the checker's
    resolutions (an edge valid with an empty gripper is checked again with a part in it), and the path constraints
    of a constrained request (an edge is reused only if it keeps the request's constraints)."""
    constraints = getattr(checker, "constraints_key", None)    # a ConstrainedChecker's path constraints
    return (checker.scene.obstacles, checker.scene.attached, checker.margin, checker.self_margin,
            checker.resolution, checker.max_displacement, constraints() if constraints is not None else ())


def _on_segment(p: np.ndarray, a: np.ndarray, b: np.ndarray, tolerance: float = 1e-9) -> bool:
    """Return True if p lies on the segment a -> b (within `tolerance` rad on every joint)."""
    ab, ap = b - a, p - a
    t = float(ap @ ab) / max(float(ab @ ab), 1e-300)
    return 0.0 <= t <= 1.0 and float(np.max(np.abs(ap - t * ab))) <= tolerance


def straight_runs(path: np.ndarray, tolerance: float = 1e-9) -> np.ndarray:
    """Return `path` without the points that lie on the straight segment between their neighbours.

    The segment that replaces two is the same motion as the two together, so it is valid when they are: the
    nodes that split a long stored motion cost no motion checks to skip.
    """
    path = np.asarray(path, dtype=float)
    if len(path) <= 2:
        return path
    keep = [0]
    for i in range(1, len(path) - 1):
        if not _on_segment(path[i], path[keep[-1]], path[i + 1], tolerance):
            keep.append(i)
    keep.append(len(path) - 1)
    return path[keep]


class ValidityCache:
    """Node and edge validities per scene key, for the few most recent keys (thread-safe)."""

    def __init__(self, scenes: int = 4):
        self.scenes = scenes
        self._caches: OrderedDict = OrderedDict()
        self._lock = threading.Lock()

    def get(self, key) -> tuple[dict, dict, set]:
        """Return (node id -> bool, edge key -> bool, the edge keys refused) of `key`."""
        with self._lock:
            entry = self._caches.get(key)
            if entry is None:
                entry = self._caches[key] = ({}, {}, set())
                while len(self._caches) > self.scenes:
                    self._caches.popitem(last=False)
            else:
                self._caches.move_to_end(key)
            return entry

    def clear(self) -> None:
        with self._lock:
            self._caches.clear()


class _Known:
    """The edge validities a query sees: the scene's for roadmap edges, the query's own for start and goal edges.

    `refused` holds the refused keys of both, for the graph search (a set is what it looks up per edge).
    """

    def __init__(self, scene_edges: dict, scene_refused: set):
        self.scene, self.scene_refused = scene_edges, scene_refused
        self.local: dict = {}
        self.refused = set(scene_refused)

    def _for(self, key) -> dict:
        return self.local if key[0] < 0 else self.scene

    def get(self, key, default=None):
        return self._for(key).get(key, default)

    def __setitem__(self, key, value) -> None:
        self._for(key)[key] = value
        if value is False:
            self.refused.add(key)
            if key[0] >= 0:
                self.scene_refused.add(key)


class _StoredEdges:
    """The stored edges of a snapshot alone, as lazy_shortest_path walks a graph (RoadmapQuery._along_stored)."""

    local: dict = {}

    def __init__(self, snapshot):
        self.snapshot = snapshot

    def neighbors(self, u: int):
        return self.snapshot.adjacency.get(u, {}).items()

    def heuristic(self, u: int, target: int) -> float:
        return math.dist(self.snapshot.position(u).tolist(), self.snapshot.position(target).tolist())

    @staticmethod
    def kind(u: int, v: int) -> str:
        return "stored"


class RoadmapQuery:
    """One query of the roadmap, advanced in slices of time (`run_for`) until `finished`.

    `answer` is then the PlanResult of a roadmap path, or None when the roadmap cannot help.
    """

    def __init__(self, experience: "Experience", planner, start: np.ndarray, goal: np.ndarray,
                 deadline: float | None, snapshot=None):
        self.experience = experience
        self.planner = planner
        self.checker: CollisionChecker = planner.checker
        self.start, self.goal = start, goal
        self.deadline = deadline
        self.snapshot = experience.snapshot() if snapshot is None else snapshot
        key = (self.snapshot.generation, scene_key(self.checker))
        self.nodes_valid, scene_edges, scene_refused = experience.validity.get(key)
        self.known = _Known(scene_edges, scene_refused)
        self.finished = False
        self.answer: PlanResult | None = None
        self.time = 0.0
        self.checks = {"state_checks": 0, "motion_checks": 0, "edges_checked": 0, "edges_refused": 0,
                       "local_searches": 0, "local_expansions": 0, "graph_pops": 0, "stored_route": 0}
        self._pops = [0]
        self._steps = self._run()

    # -- driving ------------------------------------------------------------------------------------------------

    def run_for(self, seconds: float) -> float:
        """Work for about `seconds` (at least one step); return the time spent [s]."""
        if self.finished:
            return 0.0
        t0 = time.perf_counter()
        end = t0 + max(0.0, seconds)
        c0 = (self.checker.state_checks, self.checker.motion_checks)
        try:
            while True:
                next(self._steps)
                if time.perf_counter() >= end or self._past_deadline():
                    break
        except StopIteration as stop:
            self.finished = True
            self.answer = stop.value
        spent = time.perf_counter() - t0
        self.time += spent
        self.checks["state_checks"] += self.checker.state_checks - c0[0]
        self.checks["motion_checks"] += self.checker.motion_checks - c0[1]
        self.checks["graph_pops"] = self._pops[0]
        if self.answer is not None:
            self.answer = replace(self.answer, time=self.time, state_checks=self.checks["state_checks"],
                                  motion_checks=self.checks["motion_checks"],
                                  extra={**self.answer.extra, "roadmap": dict(self.checks),
                                         "roadmap_time": self.time})
        return spent

    def _past_deadline(self) -> bool:
        return self.deadline is not None and time.monotonic() > self.deadline

    # -- checks -------------------------------------------------------------------------------------------------

    def _node_valid(self, u: int) -> bool:
        if u < 0:
            return True   # start and goal were checked before the query
        ok = self.nodes_valid.get(u)
        if ok is None:
            ok = self.nodes_valid[u] = bool(self.checker.is_state_valid(self.snapshot.position(u)))
        return ok

    def _edge_valid(self, graph: QueryGraph, u: int, v: int) -> bool:
        self.checks["edges_checked"] += 1
        ok = self._node_valid(u) and self._node_valid(v) and \
            bool(self.checker.is_motion_valid(graph.position(u), graph.position(v)))
        self.checks["edges_refused"] += not ok
        return ok

    # -- the query ----------------------------------------------------------------------------------------------

    def _run(self):
        """Yield after every unit of work; return the answer (PlanResult) or None."""
        snapshot = self.snapshot
        if snapshot.node_count == 0:
            return None
        opts = self.experience.options
        graph = QueryGraph(snapshot, self.start, self.goal, opts.end_neighbors)
        held = yield from self._along_stored(graph)
        if held is not None:
            return held
        tried: set[tuple[int, int]] = set()
        local_left = opts.local_attempts
        while True:
            found = yield from self._checked(graph, lazy_shortest_path(
                graph, self.known, counter=self._pops, epsilon=opts.graph_epsilon, refused=self.known.refused))
            if found is not None:
                break
            if local_left <= 0 or self._past_deadline():
                return None
            local_left -= 1
            joined = yield from self._join_locally(graph, tried)
            if not joined:
                return None
        nodes, _ = found
        path = graph.expand(nodes)
        yield
        return self._result(path, nodes)

    def _checked(self, graph: QueryGraph, search):
        """Drive a lazy graph search, checking each edge it asks for (a pause after each); return its result."""
        try:
            request = next(search)
            while True:
                ok = self._edge_valid(graph, *request)
                yield
                request = search.send(ok)
        except StopIteration as stop:
            return stop.value

    def _along_stored(self, graph: QueryGraph):
        """Answer a task whose start and goal are roadmap nodes (a task asked before: its answer's ends were stored
        exactly) along stored edges alone: the shortest route of them, checked lazily as any other; None when the
        ends are not nodes, or no stored route between them is valid (the full query follows, the refusals kept).

        The full query would also try the candidate edges a route of answers might be shortened by, each a motion
        check that the answer's own shortcut made when that answer was planned (most of them refused again).
        """
        ends = []
        for end in (START, GOAL):
            near = graph.end_candidates[end]
            if not near or near[0][1] != 0.0:
                return None
            ends.append(near[0][0])
        u, v = ends
        if u == v:
            return None
        found = yield from self._checked(graph, lazy_shortest_path(
            _StoredEdges(self.snapshot), self.known, source=u, target=v, counter=self._pops,
            epsilon=self.experience.options.graph_epsilon, refused=self.known.refused))
        if found is None:
            return None
        inner, _ = found
        self.checks["stored_route"] = 1
        path = np.array([self.start] + [self.snapshot.position(w) for w in inner[1:-1]] + [self.goal])
        yield
        return self._result(path, [START, *inner, GOAL])

    def _join_locally(self, graph: QueryGraph, tried: set):
        """Join an end to the roadmap by a short AA* search; return True if a local edge was added.

        The start first, when no edge leaves it; else the goal, to the part of the roadmap the start reaches.
        """
        reach = component(graph, START, self.known)
        if reach == {START}:
            end, targets = START, [i for _, i in self.snapshot.nearest(self.start, self.snapshot.node_count)]
        else:
            end, targets = GOAL, self._nearest_in(reach - {START}, self.goal)
        q_end = self.start if end == START else self.goal
        for target in targets:
            if (end, target) in tried:
                continue
            tried.add((end, target))
            if not self._node_valid(target):
                continue
            path = yield from self._local_search(q_end, self.snapshot.position(target))
            if path is not None:
                graph.add_local(end, target, path)
                return True
            return False
        return False

    def _nearest_in(self, nodes: set, q) -> list[int]:
        ids = sorted(nodes)
        if not ids:
            return []
        d = np.linalg.norm(self.snapshot.positions[[self.snapshot.row[i] for i in ids]] - q, axis=1)
        return [ids[j] for j in np.argsort(d, kind="stable")]

    def _local_search(self, q_from: np.ndarray, q_to: np.ndarray):
        """Return a path q_from -> q_to of the local planner (budgeted AA*, advanced in slices), or None."""
        opts = self.experience.options
        timeout = None if self.deadline is None else max(1e-3, self.deadline - time.monotonic())
        self.checks["local_searches"] += 1
        try:
            run = self.planner.start(q_from, q_to, max_expansions=opts.local_expansions, timeout=timeout,
                                     anytime=False, guide=False, bidirectional=False)
        except (InvalidStartError, InvalidGoalError):
            return None
        while not run.advance(LOCAL_SLICE):
            yield
        self.checks["local_expansions"] += int(run.expansions)
        try:
            return run.result().final_path
        except (BudgetExceededError, SearchExhaustedError):
            return None

    def _result(self, path: np.ndarray, nodes: list) -> PlanResult:
        """Return the PlanResult of a roadmap path, shortcut between its own points when the options say so."""
        checker = self.checker
        cut = None
        extra_checks = 0
        t0 = time.perf_counter()
        if self.experience.options.shortcut:
            deadline = None if self.deadline is None else (lambda: time.monotonic() > self.deadline)
            cut, extra_checks = shortcut(straight_runs(path), checker.is_motion_valid, deadline)
        spent = time.perf_counter() - t0
        roadmap_nodes = [u for u in nodes if u >= 0]
        roadmap_edges = [edge_key(u, v) for u, v in zip(nodes[:-1], nodes[1:]) if u >= 0 and v >= 0]
        return PlanResult(path=path, rows=(CONNECT,) * (len(path) - 1), cost=path_length(path), epsilon=math.inf,
                          path_points=len(path), reference_points=0,
                          expansions=self.checks["local_expansions"], state_checks=0, motion_checks=0,
                          time=0.0, termination="roadmap", matrix="roadmap", direction="forward",
                          extra={"answered_by": "roadmap", "roadmap_nodes": roadmap_nodes,
                                 "roadmap_edges": roadmap_edges, "shortcut_checks": extra_checks,
                                 "shortcut_time": spent},
                          shortcut_path=cut)


class Experience:
    """The roadmap of one robot (its store), the validity caches of the scenes seen, and the turns.

    Args:
        store: the RoadmapStore of the robot and joint set.
        options: ExperienceOptions.
    """

    def __init__(self, store: RoadmapStore, options: ExperienceOptions = ExperienceOptions()):
        self.store = store
        self.options = options
        self.validity = ValidityCache()
        self._tool_cache: dict = {}

    def snapshot(self):
        """Return the store's current roadmap; if the file cannot be read now, the last one read (reported).

        A roadmap the store found current less than SNAPSHOT_MAX_AGE_S ago is taken without looking again, and so is
        the roadmap before a write of this process under way (a request never waits behind the write of an answer
        before it; the pipeline drains the writer first when that answer passes near the request's ends).
        """
        try:
            return self.store.snapshot(max_age=SNAPSHOT_MAX_AGE_S)
        except (RoadmapError, sqlite3.Error, OSError) as exc:
            self.store.log("error", f"roadmap {self.store.path} cannot be read ({exc}); this request uses the "
                                    "roadmap as last read")
            return self.store.cached

    def query(self, planner, start, goal, deadline: float | None = None, snapshot=None) -> RoadmapQuery:
        """Return a roadmap query (start and goal must be valid states; deadline on time.monotonic()) of `snapshot`
        (None: the store's current roadmap)."""
        return RoadmapQuery(self, planner, np.asarray(start, dtype=float), np.asarray(goal, dtype=float), deadline,
                            snapshot)

    def plan(self, planner, start, goal, monitor=None, **overrides) -> PlanResult:
        """Plan from start to goal with the roadmap in turns with `planner`'s plain search; the first path answers.

        The plain search makes its first `plain_first` expansions alone (the first tries the straight motion to the
        goal); then the roadmap query works for `head_start` seconds; then the two take turns: `slice_expansions`
        of the search, then the query until it has had `share` of the time. With plain_first 0 the query comes
        first, unless the straight motion is valid (a task the search answers at its first expansion, taking the
        verdict of that check rather than checking the motion again).
        overrides replace PlannerOptions fields of the plain search (timeout: the budget of the whole request);
        monitor as for JointSpacePlanner.plan (also asked between the query's turns). Several goals (an (n, dof)
        array) go to the plain search alone.

        The result's extra["answered_by"] is "roadmap", "learned_matrix" or "initial_matrix". Raises what
        JointSpacePlanner.plan raises.
        """
        began = time.monotonic()
        opts = self.options
        timeout = overrides.get("timeout", planner.options.timeout)
        deadline = None if timeout is None else began + timeout
        wanted = np.ndim(goal) == 1   # several goals go to the plain search alone
        query, straight = None, None
        roadmap = self.snapshot() if wanted else None   # one roadmap for the whole request
        if wanted and (opts.plain_first == 0 or self._familiar(planner, start, goal, roadmap)):
            query, straight = self._roadmap_first(planner, start, goal, deadline, roadmap)
            wanted = query is not None
            if wanted and query.answer is not None:
                return self._answered(query, None, began)
        if timeout is not None:
            overrides = {**overrides, "timeout": max(1e-6, deadline - time.monotonic())}
        run = planner.start(start, goal, monitor, straight, straight is not None, **overrides)
        done = run.advance(opts.plain_first) if opts.plain_first > 0 else False
        if query is None and not done and wanted:
            query = self.query(planner, planner.robot.as_vector(start, "start"),
                               planner.robot.as_vector(goal, "goal"), deadline, roadmap)
        road_budget = opts.head_start
        while True:
            if done:
                try:
                    result = run.result()
                except (SearchExhaustedError, BudgetExceededError):
                    if query is None or not self._finish(query, deadline):
                        raise
                    return self._answered(query, run, began)
                return self._annotate(planner, result, query, began)
            if query is not None and not query.finished:
                allowance = self._capped(road_budget - query.time, deadline)
                if allowance > 0:
                    query.run_for(allowance)
                    if query.answer is not None:
                        return self._answered(query, run, began)
                    if monitor is not None and monitor(replace(run.progress(), phase="roadmap")) is False:
                        raise PlanCanceledError(f"canceled in the roadmap query after {query.time:.3f} s",
                                                {"expansions": int(run.expansions)})
            if query is None or query.finished:
                done = run.advance(None)
                continue
            t0 = time.perf_counter()
            done = run.advance(opts.slice_expansions)
            road_budget += (time.perf_counter() - t0) * opts.share / (1.0 - opts.share)

    def _familiar(self, planner, start, goal, roadmap=None) -> bool:
        """Return True if start and goal both lie within familiar_radius of nodes of `roadmap` (None: the current
        one)."""
        radius = self.options.familiar_radius
        if radius <= 0:
            return False
        try:
            ends = (planner.robot.as_vector(start, "start"), planner.robot.as_vector(goal, "goal"))
        except Exception:  # noqa: BLE001 - the plain search raises the proper error for malformed ends
            return False
        roadmap = self.snapshot() if roadmap is None else roadmap
        for q in ends:
            near = roadmap.nearest(q, 1, p=np.inf)
            if not near or near[0][0] > radius:
                return False
        return True

    def _roadmap_first(self, planner, start, goal, deadline, roadmap=None) -> tuple[RoadmapQuery | None, bool | None]:
        """Run the query's head start (on `roadmap`, None: the current one) before the plain search exists; return
        (the query, None when it has nothing to do; the verdict of the straight motion start -> goal, None when it
        was not checked).

        Ends that are not valid states, and a valid straight motion, are left to the plain search (its errors
        explain the ends; its first expansion takes the straight motion, with the verdict checked here).
        """
        robot, checker = planner.robot, planner.checker
        try:
            start, goal = robot.as_vector(start, "start"), robot.as_vector(goal, "goal")
        except Exception:  # noqa: BLE001 - the plain search raises the proper error for malformed ends
            return None, None
        if not (checker.is_state_valid(start) and checker.is_state_valid(goal)):
            return None, None
        if checker.is_motion_valid(start, goal):
            return None, True
        query = self.query(planner, start, goal, deadline, roadmap)
        if query.snapshot.node_count == 0:
            return None, False
        query.run_for(self._capped(self.options.head_start, deadline))
        return query, False

    def _finish(self, query: RoadmapQuery, deadline) -> bool:
        """Run the query to its end (the plain search has failed); return True if it answered."""
        while not query.finished and not (deadline is not None and time.monotonic() > deadline):
            query.run_for(0.05)
        return query.answer is not None

    @staticmethod
    def _capped(seconds: float, deadline) -> float:
        if deadline is None:
            return seconds
        return max(0.0, min(seconds, deadline - time.monotonic()))

    @staticmethod
    def _answered(query: RoadmapQuery, run, began: float) -> PlanResult:
        """Return the roadmap's answer with the plain search's expansions so far added."""
        answer = query.answer
        plain = int(run.expansions) if run is not None else 0
        return replace(answer, expansions=answer.expansions + plain, time=time.monotonic() - began,
                       extra={**answer.extra, "plain_expansions": plain})

    @staticmethod
    def _annotate(planner, result: PlanResult, query: RoadmapQuery | None, began: float) -> PlanResult:
        checks = dict(query.checks) if query is not None else {}
        return replace(result, time=time.monotonic() - began,
                       extra={**result.extra, "answered_by": matrix_answer(planner.matrix, result),
                              "roadmap": checks, "roadmap_time": query.time if query is not None else 0.0})

    # -- learning -----------------------------------------------------------------------------------------------

    def add(self, result: PlanResult, checker=None) -> Added:
        """Add the answered path (result.final_path) to the roadmap; count the roadmap parts it came through.

        checker: the one whose motion checks the path passed (the request's): where those checks prove a motion free
        of obstacles, the stored edges that lie on its motions are then known valid in its scene (note_valid)."""
        added = self.store.add_path(result.final_path, result.extra.get("roadmap_nodes", ()),
                                    result.extra.get("roadmap_edges", ()))
        if checker is not None and motion_checks_prove_contact_free(checker):
            self.note_valid(result.final_path, added, scene_key(checker))
        return added

    def note_valid(self, path, added: Added, scene: tuple) -> int:
        """Record as valid in `scene` (a scene_key) the stored edges of an added path that lie on its motions, and
        their nodes; return how many edges. The path's motions passed that scene's motion check when it was
        answered; a stored edge whose ends both lie on one of them (the path's own points, the points that split a
        long motion) is part of that motion, free of obstacles where the scene's motion checks prove that
        (trajectory.motion_checks_prove_contact_free, which the caller asks). An end merged onto an older node lies
        off the path: its edges stay unknown, and are checked when a query needs them."""
        if added.queued or added.duplicate or len(added.path_nodes) < 2:
            return 0
        snapshot = self.store.cached
        nodes_valid, edges, _ = self.validity.get((snapshot.generation, scene))
        path = np.asarray(path, dtype=float)
        marked, seg = 0, 0
        for a, b in zip(added.path_nodes[:-1], added.path_nodes[1:]):
            if a == b or a not in snapshot or b not in snapshot:
                continue
            pa, pb = snapshot.position(a), snapshot.position(b)
            for i in range(seg, len(path) - 1):
                if _on_segment(pa, path[i], path[i + 1]) and _on_segment(pb, path[i], path[i + 1]):
                    edges[edge_key(a, b)] = True
                    nodes_valid[a] = nodes_valid[b] = True
                    marked, seg = marked + 1, i
                    break
        return marked

    def reset(self):
        """Empty the roadmap (the store keeps a backup); return the backup's path or None."""
        backup = self.store.reset()
        self.validity.clear()
        self._tool_cache.clear()
        return backup

    # -- display ------------------------------------------------------------------------------------------------

    def tool_points(self, robot, snapshot=None, frame: str | None = None):
        """Return (node ids, tool-point positions (n, 3) [m], edge segments (m, 2, 3) [m]) of the roadmap."""
        import pinocchio as pin

        snapshot = snapshot or self.store.cached
        model = robot.model
        frame_id = model.getFrameId(frame) if frame else len(model.frames) - 1
        data = model.createData()
        points = np.empty((snapshot.node_count, 3))
        for r, node in enumerate(snapshot.ids.tolist()):
            key = (snapshot.generation, node, frame_id)
            p = self._tool_cache.get(key)
            if p is None:
                pin.framesForwardKinematics(model, data, snapshot.positions[r])
                p = self._tool_cache[key] = np.array(data.oMf[frame_id].translation)
            points[r] = p
        if len(self._tool_cache) > 4 * max(1, snapshot.node_count):
            live = {(snapshot.generation, i, frame_id) for i in snapshot.ids.tolist()}
            self._tool_cache = {k: v for k, v in self._tool_cache.items() if k in live}
        segments = np.array([[points[snapshot.row[a]], points[snapshot.row[b]]] for a, b in snapshot.edges]
                            ).reshape(-1, 2, 3)
        return snapshot.ids.copy(), points, segments
