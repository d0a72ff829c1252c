"""Adaptive Advanced A*: A* over the reference points spanned by an adaptive matrix.

The search sees the world only through two callables:

- ``is_state_valid(q) -> bool`` for a reference point (called at most once per point), and
- ``is_motion_valid(q_from, q_to) -> bool`` for the segment between two valid points.

Edges are evaluated lazily: a successor enters the open list unchecked, and the edge that reaches it is
checked when that entry is popped. The first valid entry popped for a point fixes its cost; its other
entries are dropped. With a consistent heuristic and epsilon = 1 this returns an optimal path for the costs
and the matrix, exactly as eager A* does, while never checking the many successors that are not expanded.

Goal. Reference points are ``start + sum of rows``; the goal lies on that lattice only by chance once
weights change step lengths. A point reaches the goal by a final CONNECT step when its offset to the goal
lies within ``connect_steps`` steps of the matrix in every dimension (between connect_steps times the most
negative and the most positive row component, 0 included; by default one step). The segment is checked with
``is_motion_valid``, and it costs the cheapest fractional combination of rows covering it (the LP bound of
`lattice.py`), which is exactly the heuristic of the point it leaves: the heuristic stays consistent for any
``connect_steps``, and paths stay optimal in the graph of rows plus connect steps. A row that lands exactly on
the goal reaches it too.

Both directions. With ``bidirectional`` a second search runs from the goal towards the start on the lattice of
the negated rows (anchored at the goal; its edge from a to b is the forward motion b -> a). Once the forward
search has made ``bidirectional_after`` expansions alone, the two take turns of ``bidirectional_slice``
expansions; the first to find a path answers, reversed into a path from the start made of the same rows, and alone
goes on improving it. A narrow way out of the goal's surroundings is often easy to find
from the goal and hard to hit from the start (and the other way round); a search that runs out of reference
points leaves the turns to the other. The bounds of an answer refer to the lattice of the search that found it.

Anytime mode follows ARA* (Likhachev, Gordon, Thrun 2003): the first pass runs with f = g + epsilon * h;
each later pass lowers epsilon by ``epsilon_step`` and reuses every cost found, re-opening only points whose
cost improved. Every solution carries the bound it proves: cost <= epsilon * optimum, where epsilon is
``min(epsilon_pass, cost / min(g + h over the open and inconsistent lists))``.
"""

from __future__ import annotations

import heapq
import math
import time
from collections import deque
from dataclasses import dataclass, field
from typing import Callable

import numpy as np

from .errors import (BudgetExceededError, InvalidGoalError, InvalidInputError, InvalidStartError,
                     SearchExhaustedError)
from .lattice import Lattice
from .matrix import AdaptiveMatrix

#: Row index that marks the final straight connection to the goal.
CONNECT = -1

StateCheck = Callable[[np.ndarray], bool]
MotionCheck = Callable[[np.ndarray, np.ndarray], bool]
Guide = Callable[[np.ndarray], np.ndarray]

_GOAL = ("goal",)  # key of the goal node; no lattice key is a 1-tuple of str


@dataclass(frozen=True)
class SearchOptions:
    """Options of one search.

    Attributes:
        epsilon: starting inflation of the heuristic, f = g + epsilon * h (>= 1; 1 = exact A*).
        final_epsilon: anytime target (>= 1, <= epsilon).
        epsilon_step: amount epsilon is lowered by between anytime passes (> 0).
        anytime: keep improving after the first solution until final_epsilon is proved or a budget ends.
        max_expansions: expansion budget over all passes (None = unlimited).
        timeout: wall-clock budget of the whole call in seconds (None = unlimited).
        quantum: lattice quantum in dimension units; rows are rounded to multiples of it.
        guide_after: expansions made before a guide given to `plan` is consulted (easy tasks are solved
            before it would pay for itself).
        connect_steps: size of the goal region, in steps of the matrix per dimension: points within it try the
            goal by a straight, checked CONNECT step (> 0; 1 = one step; math.inf = every point tries it).
        guide_turns: pops from the guided list for each pop from the anchor list once a guide is consulted
            (integer >= 1; 1 = strict alternation). The bound is proved from the anchor list either way.
        bidirectional: also search from the goal (rows reversed), in turns with the forward search; the first
            to find a path answers (see the module's docstring).
        bidirectional_slice: expansions per turn of the two searches (integer >= 1).
        bidirectional_after: expansions the forward search makes alone before the search from the goal takes its
            first turn (integer >= 0): tasks the forward search solves within them cost nothing extra.
    """

    epsilon: float = 1.0
    final_epsilon: float = 1.0
    epsilon_step: float = 0.5
    anytime: bool = False
    max_expansions: int | None = None
    timeout: float | None = None
    quantum: float = 1e-6
    guide_after: int = 0
    connect_steps: float = 1.0
    guide_turns: int = 1
    bidirectional: bool = False
    bidirectional_slice: int = 100
    bidirectional_after: int = 0

    def __post_init__(self):
        def bad(name, why):
            raise InvalidInputError(f"SearchOptions.{name} = {getattr(self, name)!r}: {why}")
        for name in ("epsilon", "final_epsilon", "epsilon_step", "quantum"):
            value = getattr(self, name)
            if not isinstance(value, (int, float)) or not math.isfinite(value):
                bad(name, "must be a finite number")
        if self.epsilon < 1.0:
            bad("epsilon", "must be >= 1")
        if not 1.0 <= self.final_epsilon <= self.epsilon:
            bad("final_epsilon", "must be between 1 and epsilon")
        if self.epsilon_step <= 0:
            bad("epsilon_step", "must be > 0")
        if self.quantum <= 0:
            bad("quantum", "must be > 0")
        if self.max_expansions is not None and (not isinstance(self.max_expansions, int)
                                                or self.max_expansions < 1):
            bad("max_expansions", "must be a positive integer or None")
        if not isinstance(self.connect_steps, (int, float)) or not self.connect_steps > 0:
            bad("connect_steps", "must be > 0 (math.inf: every point tries the goal)")
        if not isinstance(self.guide_turns, int) or isinstance(self.guide_turns, bool) or self.guide_turns < 1:
            bad("guide_turns", "must be an integer >= 1")
        if not isinstance(self.bidirectional, bool):
            bad("bidirectional", "must be True or False")
        if (not isinstance(self.bidirectional_slice, int) or isinstance(self.bidirectional_slice, bool)
                or self.bidirectional_slice < 1):
            bad("bidirectional_slice", "must be an integer >= 1")
        if (not isinstance(self.bidirectional_after, int) or isinstance(self.bidirectional_after, bool)
                or self.bidirectional_after < 0):
            bad("bidirectional_after", "must be an integer >= 0")
        if not isinstance(self.guide_after, int) or self.guide_after < 0:
            bad("guide_after", "must be an integer >= 0")
        if self.timeout is not None and (not isinstance(self.timeout, (int, float))
                                         or math.isnan(self.timeout) or self.timeout < 0):
            bad("timeout", "must be >= 0 seconds or None")


@dataclass(frozen=True)
class PlanResult:
    """A path and the statistics of the search that found it.

    Attributes:
        path: (n, k) configurations, exactly the start first and exactly the goal last.
        rows: row index of the matrix used by each of the n - 1 steps; CONNECT for the connect step.
        cost: path cost with the effective costs of the matrix used.
        epsilon: proved bound, cost <= epsilon * optimal cost (for this matrix and quantum).
        path_points: #P_opt, reference points on the path (n).
        reference_points: #r_C, distinct reference points generated.
        expansions: points expanded (over all passes).
        state_checks: calls of is_state_valid.
        motion_checks: calls of is_motion_valid.
        time: wall-clock seconds of the search.
        solutions: (time_s, cost, epsilon) of every solution found, in order.
        termination: why the search stopped: "optimal", "final_epsilon", "single_pass", "timeout",
            "max_expansions".
        direction: "forward", or "reverse" when the search from the goal found the path (bidirectional).
        matrix: "adaptive" (the matrix given) or "initial" (the fallback of plan_with_fallback).
        shortcut_path: the path after `core.shortcut` (straight checked segments between points of `path`), or
            None when it was not shortcut; `path`, `rows`, `cost` and `path_points` stay the lattice path's.
    """

    path: np.ndarray
    rows: tuple
    cost: float
    epsilon: float
    path_points: int
    reference_points: int
    expansions: int
    state_checks: int
    motion_checks: int
    time: float
    solutions: tuple = ()
    termination: str = "single_pass"
    matrix: str = "adaptive"
    direction: str = "forward"
    extra: dict = field(default_factory=dict, compare=False)
    shortcut_path: np.ndarray | None = field(default=None, compare=False)

    @property
    def final_path(self) -> np.ndarray:
        """Return the path to execute: the shortcut path when there is one, else the lattice path."""
        return self.path if self.shortcut_path is None else self.shortcut_path

    def stats(self) -> dict:
        """Return the scalar statistics as a plain dict (for tables and JSON)."""
        return {"path_points": self.path_points, "reference_points": self.reference_points,
                "expansions": self.expansions, "state_checks": self.state_checks,
                "motion_checks": self.motion_checks, "cost": self.cost, "epsilon": self.epsilon,
                "time": self.time, "termination": self.termination, "matrix": self.matrix,
                "direction": self.direction}


def _vector(value, k: int, name: str) -> np.ndarray:
    try:
        q = np.array(value, dtype=float).reshape(-1)
    except (TypeError, ValueError):
        raise InvalidInputError(f"{name} must be a sequence of {k} numbers") from None
    if q.size != k:
        raise InvalidInputError(f"{name} has {q.size} values, the matrix has {k} dimensions")
    bad = np.flatnonzero(~np.isfinite(q))
    if bad.size:
        raise InvalidInputError(f"{name}[{bad[0]}] is {float(q[bad[0]])}; values must be finite")
    return q


class _Counters:
    __slots__ = ("expansions", "state_checks", "motion_checks", "generated")

    def __init__(self):
        self.expansions = self.state_checks = self.motion_checks = self.generated = 0

    def as_dict(self):
        return {"expansions": self.expansions, "state_checks": self.state_checks,
                "motion_checks": self.motion_checks, "reference_points": self.generated}


class _Search:
    """State of one call of `plan`: lattice, costs, lists, caches and counters."""

    def __init__(self, matrix, start, goal, is_state_valid, is_motion_valid, options, started,
                 guide=None, reverse=False):
        self.options = options
        self.guide = guide
        self.reverse = reverse     # a search from the goal: `start` is the task's goal, rows negated
        self.lattice = Lattice.of(matrix, float(options.quantum))
        if reverse:
            self.lattice = self.lattice.reversed()
        self.start, self.goal = start, goal
        self.state_ok, self.motion_ok = is_state_valid, is_motion_valid
        self.goal_off = (goal - start) / options.quantum           # goal offset in quanta (float)
        goal_key = np.rint(self.goal_off)
        self.goal_lattice_key = (tuple(int(v) for v in goal_key)
                                 if np.all(np.abs(goal_key - self.goal_off) < 1e-6) else None)
        steps = float(options.connect_steps)
        self.connect_everywhere = math.isinf(steps)
        self.connect_lo, self.connect_hi = self.lattice.reach_lo * steps, self.lattice.reach_hi * steps
        self.count = _Counters()
        self.deadline = None if options.timeout is None else started + options.timeout
        self.g: dict = {}          # verified cost of each point
        self.parent: dict = {}     # point -> (parent point, row)
        self.state_cache: dict = {}
        self.edge_cache: dict = {}
        self.seen: set = set()
        self.guide_values: dict = {}   # point -> guide value (a guide is a pure function of the point)
        self.configs: dict = {}        # point -> its configuration (read-only), computed once
        self.tie = 0
        self.lists: list = []          # [anchor] or [anchor, guided] of the current pass
        self.incons: list = []         # entries of points closed in this pass whose cost improved
        self.closed: set = set()       # points expanded in the current pass
        self.turn = 0                  # position in the guided / anchor cycle of the current pass
        self.pause_at: int | None = None   # expansions at which improve returns "pause" (turns of two searches)

    # -- geometry -----------------------------------------------------------------------------------
    def config(self, key) -> np.ndarray:
        if key is _GOAL:
            return self.goal
        q = self.configs.get(key)
        if q is None:
            q = self.start + np.array(key, dtype=float) * self.options.quantum
            q.flags.writeable = False   # shared with the checks and the path: nobody may change it
            self.configs[key] = q
        return q

    def check_ends(self) -> None:
        """Check the start and the goal states; raise InvalidStartError / InvalidGoalError."""
        self.count.state_checks += 2
        if not self.state_ok(self.start):
            raise InvalidStartError(f"start {self.start.tolist()} is not a valid state")
        if not self.state_ok(self.goal):
            raise InvalidGoalError(f"goal {self.goal.tolist()} is not a valid state")

    def state_valid(self, key) -> bool:
        ok = self.state_cache.get(key)
        if ok is None:
            self.count.state_checks += 1
            ok = bool(self.state_ok(self.config(key)))
            self.state_cache[key] = ok
        return ok

    def edge_valid(self, parent, row, key) -> bool:
        if key is not _GOAL and not self.state_valid(key):
            return False
        edge = (parent, row)
        ok = self.edge_cache.get(edge)
        if ok is None:
            self.count.motion_checks += 1
            ok = bool(self.motion_ok(self.config(parent), self.config(key)))
            self.edge_cache[edge] = ok
        return ok

    def near_goal(self, base: np.ndarray) -> bool:
        """Return whether the point with lattice key `base` lies in the goal region (it tries a CONNECT step)."""
        if self.connect_everywhere:
            return True
        offset = self.goal_off - base
        return bool(((offset >= self.connect_lo) & (offset <= self.connect_hi)).all())

    # -- budget -------------------------------------------------------------------------------------
    def budget_hit(self) -> str | None:
        opts = self.options
        if self.pause_at is not None and self.count.expansions >= self.pause_at:
            return "pause"
        if opts.max_expansions is not None and self.count.expansions >= opts.max_expansions:
            return "max_expansions"
        if self.deadline is not None and time.perf_counter() >= self.deadline:
            return "timeout"
        return None

    # -- one ARA* pass ------------------------------------------------------------------------------
    def begin(self, eps: float) -> None:
        """Open the first pass at `eps` with the start point alone (a valid state: `check_ends` checked it)."""
        origin = (0,) * len(self.start)
        self.state_cache[origin] = True
        self.seen.add(origin)
        self.count.generated = 1
        h0 = float(self.lattice.heuristic(self.goal_off, np.zeros((1, len(self.start))))[0])
        self.lists = [[(eps * h0, 0.0, 0, 0.0, h0, h0, origin, None, None)]]
        self.incons = []

    def improve(self, eps: float) -> str | None:
        """Expand until the goal's cost is <= the smallest key; return a budget reason if one ran out.

        A budget (or a "pause" at `pause_at` expansions) leaves the pass resumable: calling improve again goes
        on where it stopped.

        `lists` is [anchor] or [anchor, guided]: heaps of the same entries keyed by g + eps * h and by
        g + eps * max(h, guide); the guided heap is added once `guide_after` expansions are made. With a
        guide the pass pops from the two in turn, `guide_turns` times from the guided heap for each pop from the
        anchor (shared multi-heuristic A*, Aine et al. 2014): a point expanded from either is closed for both, so
        a misleading guide costs at most guide_turns of every guide_turns + 1 pops, while a good one leads
        straight to the goal.
        """
        lat = self.lattice
        g, parent, count = self.g, self.parent, self.count
        lists, incons, closed = self.lists, self.incons, self.closed
        steps, costs = lat.steps, lat.costs
        goal_off = self.goal_off
        goal_lattice_key = self.goal_lattice_key
        heappush, heappop = heapq.heappush, heapq.heappop
        state_cache, seen = self.state_cache, self.seen
        inf = math.inf
        anchor = lists[0]
        guided = lists[1] if len(lists) > 1 else None
        guide = self.guide if guided is not None else None
        start, quantum = self.start, self.options.quantum
        guide_values = self.guide_values
        wants_guide = self.guide is not None and eps > 1.0 and guided is None
        turn, cycle = self.turn, self.options.guide_turns + 1
        tie = self.tie
        while anchor:
            goal_g = g.get(_GOAL, inf)
            if anchor[0][0] >= goal_g or (guided and guided[0][0] >= goal_g):
                break
            turn = (turn + 1) % cycle
            source = guided if (turn and guided) else anchor
            entry = heappop(source)
            g_new, key, from_key, row = entry[3], entry[6], entry[7], entry[8]
            if g_new >= g.get(key, inf) or key in closed:
                continue  # stale: a copy in the other list, or a cost already beaten
            reason = self.budget_hit()
            if reason:
                heappush(source, entry)  # not evaluated: it stays open for the bound and later passes
                self.tie, self.turn = tie, turn
                return reason
            if from_key is not None and not self.edge_valid(from_key, row, key):
                continue
            g[key] = g_new
            parent[key] = (from_key, row)
            if key is _GOAL:
                continue  # the loop test ends the pass: key(goal) = g(goal) <= every key left
            if wants_guide and count.expansions >= self.options.guide_after:
                # Only now that one more expansion is needed does the guide pay for itself.
                wants_guide = False
                self.add_guided(lists, incons, eps)
                anchor, guided, guide = lists[0], lists[1], self.guide
            closed.add(key)
            count.expansions += 1
            base = np.array(key, dtype=np.int64)
            succ = base + steps
            g_list = (g_new + costs).tolist()
            h = lat.successor_heuristic(goal_off, base)
            h_list = h.tolist()
            skeys = list(map(tuple, succ.tolist()))
            if guide is None:
                hp_list = h_list
            else:
                # Guide values are kept per point: each one is reached from up to m neighbours.
                values = [guide_values.get(skey) for skey in skeys]
                missing = [i for i, v in enumerate(values) if v is None]
                if missing:
                    for i, v in zip(missing, guide(start + succ[missing] * quantum).tolist()):
                        values[i] = guide_values[skeys[i]] = v
                hp_list = [hi if hi > v else v for hi, v in zip(h_list, values)]
            for i, skey in enumerate(skeys):
                if skey == goal_lattice_key:
                    skey = _GOAL
                gi, hi = g_list[i], h_list[i]
                # Drop what cannot help: a known cost as good, a known invalid point, or a lower bound
                # (g + h, uninflated) no better than the solution in hand, for this pass and every later one.
                if gi >= g.get(skey, inf) or state_cache.get(skey) is False or gi + hi >= goal_g:
                    continue
                if skey not in seen:
                    seen.add(skey)
                    count.generated += 1
                tie += 1
                item = (gi + eps * hi, -gi, tie, gi, hi, hp_list[i], skey, key, i)
                if skey in closed:
                    incons.append(item)
                    continue
                heappush(anchor, item)
                if guided is not None:
                    heappush(guided, (gi + eps * hp_list[i],) + item[1:])
            if self.near_goal(base):
                gi = g_new + lat.connect_cost(self.goal - self.config(key))
                if gi < goal_g:
                    tie += 1
                    item = (gi, -gi, tie, gi, 0.0, 0.0, _GOAL, key, CONNECT)
                    heappush(anchor, item)
                    if guided is not None:
                        heappush(guided, item)
        self.tie, self.turn = tie, turn
        return None

    def frontier_bound(self, entries) -> float:
        """Return min(g + h) over the non-stale entries: a lower bound of the optimal cost."""
        g, inf = self.g, math.inf
        return min((e[3] + e[4] for e in entries if e[3] < g.get(e[6], inf)), default=inf)

    def add_guided(self, lists: list, incons: list, eps: float) -> None:
        """Give every entry its guided key and add the guided heap to `lists` (in place)."""
        entries = lists[0] + incons
        cache = self.guide_values
        keys = list(dict.fromkeys(e[6] for e in entries if e[6] is not _GOAL and e[6] not in cache))
        if keys:
            cache.update(zip(keys, self.guide(np.array([self.config(k) for k in keys])).tolist()))
        rekeyed = [e if e[6] is _GOAL else e[:5] + (max(e[4], cache[e[6]]),) + e[6:] for e in entries]
        anchor = rekeyed[:len(lists[0])]
        incons[:] = rekeyed[len(lists[0]):]
        heapq.heapify(anchor)
        guided = [(e[3] + eps * e[5],) + e[1:] for e in anchor]
        heapq.heapify(guided)
        lists[:] = [anchor, guided]

    def reopen(self, eps: float) -> None:
        """Open the next pass: rebuild the lists under a new epsilon from the anchor and inconsistent
        entries, dropping stale ones.

        Every live entry is in the anchor list (the guided list holds copies), so the anchor and the
        inconsistent entries are all there is.
        """
        g, inf = self.g, math.inf
        live = [e for e in self.lists[0] + self.incons if e[3] < g.get(e[6], inf)]
        new_anchor = [(e[3] + eps * e[4],) + e[1:] for e in live]
        heapq.heapify(new_anchor)
        self.incons, self.closed, self.turn = [], set(), 0
        if self.guide is None or eps <= 1.0 or self.count.expansions < self.options.guide_after:
            self.lists = [new_anchor]
            return
        new_guided = [(e[3] + eps * e[5],) + e[1:] for e in live]
        heapq.heapify(new_guided)
        self.lists = [new_anchor, new_guided]

    def path_cost(self, path: np.ndarray, rows: tuple) -> float:
        lat = self.lattice
        return float(sum(lat.costs[r] if r != CONNECT else lat.connect_cost(path[i + 1] - path[i])
                         for i, r in enumerate(rows)))

    def extract(self):
        keys, rows = [_GOAL], []
        key = _GOAL
        while True:
            from_key, row = self.parent[key]
            if from_key is None:
                break
            rows.append(row)
            keys.append(from_key)
            key = from_key
        keys.reverse()
        rows.reverse()
        path = np.array([self.config(k) for k in keys])
        path[0], path[-1] = self.start, self.goal
        return path, tuple(int(r) for r in rows)


def plan(matrix: AdaptiveMatrix, start, goal, is_state_valid: StateCheck, is_motion_valid: MotionCheck,
         options: SearchOptions = SearchOptions(), guide: Guide | None = None,
         reverse_guide: Guide | None = None) -> PlanResult:
    """Plan a path from start to goal with the effective rows of `matrix`.

    guide: optional informed estimate of the cost to go, (n, k) configurations -> (n,) costs, that need
    not be admissible (for example a workspace distance around obstacles). Passes with epsilon > 1 order
    the open list by g + epsilon * max(h, guide); the pass at epsilon 1 uses h alone, so the anytime
    search still ends optimal. The bound of a guided pass is the frontier bound alone.
    reverse_guide: the same towards the start, for the search from the goal (options.bidirectional); None
    leaves that search unguided.

    Raises:
        InvalidInputError: start or goal malformed.
        InvalidStartError, InvalidGoalError: the state check refuses the start or the goal.
        SearchExhaustedError: no path exists with this matrix (every reachable point expanded; with
            bidirectional, in both directions).
        BudgetExceededError: max_expansions or timeout reached before a first solution.
    """
    started = time.perf_counter()
    if not isinstance(matrix, AdaptiveMatrix):
        raise InvalidInputError(f"matrix must be an AdaptiveMatrix, got {type(matrix).__name__}")
    if not isinstance(options, SearchOptions):
        raise InvalidInputError(f"options must be SearchOptions, got {type(options).__name__}")
    start = _vector(start, matrix.k, "start")
    goal = _vector(goal, matrix.k, "goal")
    search = _Search(matrix, start, goal, is_state_valid, is_motion_valid, options, started, guide)
    count = search.count
    search.check_ends()

    if np.all(np.abs(search.goal_off) < 0.5):
        # Start and goal share a reference point: the path is the direct segment (or nothing).
        count.motion_checks += 1
        if np.array_equal(start, goal) or is_motion_valid(start, goal):
            elapsed = time.perf_counter() - started
            path = np.array([start, goal]) if not np.array_equal(start, goal) else start[None, :]
            rows = (CONNECT,) if len(path) == 2 else ()
            cost = search.lattice.connect_cost(goal - start) if len(path) == 2 else 0.0
            return PlanResult(path, rows, cost, 1.0, len(path), 1, 0, count.state_checks,
                              count.motion_checks, elapsed, ((elapsed, cost, 1.0),), "optimal")

    searches = [search]
    if options.bidirectional:
        # Its edge a -> b is the forward motion b -> a; the start and the goal are checked already.
        searches.append(_Search(matrix, goal, start, is_state_valid, lambda a, b: is_motion_valid(b, a), options,
                                started, reverse_guide, reverse=True))
    eps = float(options.epsilon)
    for each in searches:
        each.begin(eps)
    search, reason = _first_pass(searches, eps, options)
    solutions = []
    best = None
    eps_proved = math.inf  # epsilon of the last pass that ran to its end
    while True:
        if not reason and (search.guide is None or eps <= 1.0):
            eps_proved = min(eps_proved, eps)
        if _GOAL not in search.g:
            stats = _total(searches)
            expanded = stats["expansions"]
            if reason:
                raise BudgetExceededError(
                    f"{reason.replace('_', ' ')} reached after {expanded} expansions "
                    f"({time.perf_counter() - started:.3f} s) before a first solution", stats, reason)
            where = " in either direction" if len(searches) > 1 else ""
            raise SearchExhaustedError(
                f"no path with this matrix{where}: all {expanded} reachable reference points expanded", stats)
        path, rows = search.extract()
        cost = search.path_cost(path, rows)
        if best is None or cost < best[2]:
            best = (path, rows, cost)
        # With epsilon 1 a finished pass is optimal (consistent heuristic); else bound by the frontier.
        lower = math.inf if eps_proved == 1.0 else search.frontier_bound(search.lists[0] + search.incons)
        bound = 1.0 if lower == math.inf else max(1.0, min(eps_proved, best[2] / lower))
        if bound <= 1.0 + 1e-12:
            bound = 1.0  # rounding noise of the connect cost, not a gap
        solutions.append((time.perf_counter() - started, best[2], bound))
        if reason:
            termination = reason
            break
        if bound <= 1.0 + 1e-12:
            termination = "optimal"
            break
        if not options.anytime:
            termination = "single_pass"
            break
        if bound <= options.final_epsilon + 1e-12:
            termination = "final_epsilon"
            break
        eps = max(options.final_epsilon, min(eps - options.epsilon_step, bound))
        search.reopen(eps)
        reason = search.improve(eps)
    path, rows, cost = best
    if search.reverse:
        path, rows = path[::-1].copy(), rows[::-1]
    stats = _total(searches)
    return PlanResult(path=path, rows=rows, cost=float(cost), epsilon=float(bound), path_points=len(path),
                      reference_points=stats["reference_points"], expansions=stats["expansions"],
                      state_checks=stats["state_checks"], motion_checks=stats["motion_checks"],
                      time=time.perf_counter() - started, solutions=tuple(solutions),
                      termination=termination, direction="reverse" if search.reverse else "forward",
                      extra={"expansions_by_direction": [s.count.expansions for s in searches]}
                      if len(searches) > 1 else {})


def _total(searches: list) -> dict:
    """Return the counters of the searches summed (a search from the goal that never had a turn counts nothing,
    not even its own origin)."""
    total: dict = {}
    for each in searches[:1] + [s for s in searches[1:] if s.count.expansions]:
        for name, value in each.count.as_dict().items():
            total[name] = total.get(name, 0) + value
    return total


def _first_pass(searches: list, eps: float, options: SearchOptions):
    """Run the first pass; return (search, budget reason or None).

    One search: its pass. Two: the forward search makes options.bidirectional_after expansions alone, then
    they take turns of options.bidirectional_slice expansions, sharing the expansion budget, until one finds a
    path (returned), a budget ends (returned with its reason) or both run out of reference points (the last one
    returned, without a path).
    """
    if len(searches) == 1:
        return searches[0], searches[0].improve(eps)
    live = list(searches)
    while True:
        for each in list(live):
            turn = options.bidirectional_slice
            if each is searches[0] and each.count.expansions == 0 and options.bidirectional_after > 0:
                turn = options.bidirectional_after
            if options.max_expansions is not None:
                left = options.max_expansions - sum(s.count.expansions for s in searches)
                if left <= 0:
                    return each, "max_expansions"
                turn = min(turn, left)
            each.pause_at = each.count.expansions + turn
            reason = each.improve(eps)
            each.pause_at = None
            if reason == "pause":
                continue
            if reason or _GOAL in each.g:
                return each, reason
            live.remove(each)   # no path on its lattice: the other goes on alone
            if not live:
                return each, None


def breadth_first_search(matrix: AdaptiveMatrix, start, goal, is_state_valid: StateCheck,
                         is_motion_valid: MotionCheck, max_expansions: int | None = None,
                         timeout: float | None = None, quantum: float = 1e-6,
                         connect_steps: float = 1.0) -> PlanResult:
    """Plan with plain breadth-first search over the same rows and goal rule (fewest steps, not cost).

    Successors are checked when generated, as a textbook BFS does. The epsilon of the result is NaN: BFS
    proves no cost bound.
    """
    started = time.perf_counter()
    options = SearchOptions(max_expansions=max_expansions, timeout=timeout, quantum=quantum,
                            connect_steps=connect_steps)
    start = _vector(start, matrix.k, "start")
    goal = _vector(goal, matrix.k, "goal")
    search = _Search(matrix, start, goal, is_state_valid, is_motion_valid, options, started)
    lat, count = search.lattice, search.count
    search.check_ends()
    start_key = (0,) * matrix.k
    search.parent[start_key] = (None, None)
    queue = deque([start_key])
    count.generated = 1
    found = False
    while queue and not found:
        reason = search.budget_hit()
        if reason:
            raise BudgetExceededError(f"{reason.replace('_', ' ')} reached before BFS found the goal",
                                      count.as_dict(), reason)
        key = queue.popleft()
        count.expansions += 1
        base = np.array(key, dtype=np.int64)
        if search.near_goal(base) and search.edge_valid(key, CONNECT, _GOAL):
            search.parent[_GOAL] = (key, CONNECT)
            break
        for i, skey in enumerate(map(tuple, (base + lat.steps).tolist())):
            if skey == search.goal_lattice_key:
                skey = _GOAL
            if skey in search.parent:
                continue
            if search.edge_valid(key, i, skey):
                search.parent[skey] = (key, i)
                count.generated += 1
                if skey is _GOAL:
                    found = True
                    break
                queue.append(skey)
    if _GOAL not in search.parent:
        raise SearchExhaustedError(f"no path with this matrix: BFS expanded all {count.expansions} points",
                                   count.as_dict())
    path, rows = search.extract()
    return PlanResult(path=path, rows=rows, cost=search.path_cost(path, rows), epsilon=math.nan, path_points=len(path),
                      reference_points=count.generated, expansions=count.expansions,
                      state_checks=count.state_checks, motion_checks=count.motion_checks,
                      time=time.perf_counter() - started, termination="bfs")
