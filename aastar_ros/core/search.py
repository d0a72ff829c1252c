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

Several goals. A search may be given several goals (for example the inverse-kinematics solutions of one pose);
it ends at whichever it reaches first. The heuristic is the smallest of the goals' heuristics (still consistent),
every goal has its own goal region and CONNECT step, and the bound of an answer refers to the nearest goal.

Both directions. With ``bidirectional`` a search from each goal runs towards the start on the lattice of the
negated rows (anchored at that goal; its edge from a to b is the forward motion b -> a). Once the forward
search has made ``bidirectional_after`` expansions alone, the searches take turns of ``bidirectional_slice``
expansions; the first to find a path answers, reversed into a path from the start made of the same rows, and alone
goes on improving it. A narrow way out of the goal's surroundings is often easy to find
from the goal and hard to hit from the start (and the other way round); a search that runs out of reference
points leaves the turns to the others. The bounds of an answer refer to the lattice of the search that found it.
`run.PlanRun` schedules the turns; this module holds one search.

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


@dataclass(frozen=True)
class SearchOptions:
    """Options of one search.

    Attributes:
        epsilon: starting inflation of the heuristic, f = g + epsilon * h (>= 1; 1 = exact A*).
        final_epsilon: anytime target (>= 1, <= epsilon).
        epsilon_step: amount epsilon is lowered by between anytime passes (> 0).
        anytime: keep improving after the first solution until final_epsilon is proved or a budget ends.
        max_expansions: expansion budget over all passes and searches (None = unlimited).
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
        bidirectional_slice: expansions per turn of the searches (integer >= 1).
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
        path: (n, k) configurations, exactly the start first and exactly the goal reached last.
        rows: row index of the matrix used by each of the n - 1 steps; CONNECT for the connect step.
        cost: path cost with the effective costs of the matrix used.
        epsilon: proved bound, cost <= epsilon * optimal cost (for this matrix and quantum).
        path_points: #P_opt, reference points on the path (n).
        reference_points: #r_C, distinct reference points generated.
        expansions: points expanded (over all passes and searches).
        state_checks: calls of is_state_valid.
        motion_checks: calls of is_motion_valid.
        time: wall-clock seconds of the search.
        solutions: (time_s, cost, epsilon) of every solution found, in order.
        termination: why the search stopped: "optimal", "final_epsilon", "single_pass", "timeout",
            "max_expansions".
        direction: "forward", or "reverse" when a search from the goal found the path (bidirectional).
        matrix: which matrix answered: "adaptive" (the matrix given) or "initial" (its unweighted rows, the other
            half of a learned matrix's portfolio, `learning.plan_learned`).
        goal_index: index of the goal reached among the goals given (0 for a single goal).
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
    goal_index: int = 0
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
                "direction": self.direction, "goal_index": self.goal_index}


@dataclass(frozen=True)
class Progress:
    """A plan's state, as handed to a monitor while it runs.

    Attributes:
        elapsed: seconds since the plan started.
        expansions: points expanded so far (all searches).
        bound: proved bound of the best solution so far (math.inf before the first).
        direction: "forward" or "reverse": the search that found the best solution, else the one running.
        matrix: "adaptive" or "initial": the same for the matrix.
        phase: "search", or "shortcut" while the found path is straightened.
    """

    elapsed: float
    expansions: int
    bound: float = math.inf
    direction: str = "forward"
    matrix: str = "adaptive"
    phase: str = "search"


def vector(value, k: int, name: str) -> np.ndarray:
    """Return `value` as a finite float vector of length k, or raise InvalidInputError naming `name`."""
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


def goal_array(value, k: int) -> np.ndarray:
    """Return one goal (k,) or several (n, k) as an (n, k) float array, or raise InvalidInputError."""
    try:
        arr = np.array(value, dtype=float)
    except (TypeError, ValueError):
        raise InvalidInputError(f"goal must be a sequence of {k} numbers or of such sequences") from None
    if arr.ndim == 2:
        if arr.shape[0] == 0:
            raise InvalidInputError("goal: no goals given")
        return np.array([vector(row, k, f"goal {i}") for i, row in enumerate(arr)])
    return vector(arr, k, "goal")[None, :]


class _GoalNode:
    """The node of one goal in a search's graph (lattice points are integer tuples)."""

    __slots__ = ("index",)

    def __init__(self, index: int):
        self.index = index

    def __repr__(self):
        return f"goal{self.index}"


class _Counters:
    __slots__ = ("expansions", "state_checks", "motion_checks", "generated")

    def __init__(self):
        self.expansions = self.state_checks = self.motion_checks = self.generated = 0

    def as_dict(self):
        return {"expansions": self.expansions, "state_checks": self.state_checks,
                "motion_checks": self.motion_checks, "reference_points": self.generated}


class Clock:
    """The wall-clock side of a plan's budget, shared by its searches: a deadline and a monitor polled on a period.

    poll: called about every `period` seconds while a search runs; returning False stops it ("canceled").
    """

    __slots__ = ("deadline", "poll", "period", "next_poll")

    def __init__(self, deadline: float | None = None, poll: Callable[[], bool] | None = None,
                 period: float = 0.02):
        self.deadline, self.poll, self.period = deadline, poll, float(period)
        self.next_poll = time.perf_counter() + self.period

    @property
    def active(self) -> bool:
        return self.deadline is not None or self.poll is not None


class Search:
    """One direction of one plan: lattice, costs, open lists, caches and counters (the Python reference).

    The compiled backend (`native.NativeSearch`) has the same methods and gives the same answers; `run.PlanRun`
    drives either.

    Args:
        lattice: the lattice to walk (reversed for a search from a goal).
        start: the origin of the search [dimension units].
        goals: (n, k) targets; the search ends at whichever it reaches first.
        is_state_valid, is_motion_valid: the validity checks, motions in the search's own direction.
        options: the search options; clock: the shared wall-clock budget.
        guide: optional estimate of the cost to go (see `run.plan`).
        reverse: this is a search from a goal towards the start.
    """

    def __init__(self, lattice: Lattice, start: np.ndarray, goals: np.ndarray, is_state_valid, is_motion_valid,
                 options: SearchOptions, clock: Clock | None = None, guide=None, reverse: bool = False):
        self.options = options
        self.guide = guide
        self.reverse = reverse
        self.lattice = lattice
        self.start = start
        self.goals = np.atleast_2d(goals)
        if reverse:
            forward_motion = is_motion_valid
            is_motion_valid = lambda a, b: forward_motion(b, a)   # noqa: E731 - its edge a -> b is the motion b -> a
        self.state_ok, self.motion_ok = is_state_valid, is_motion_valid
        self.clock = clock if clock is not None else Clock()
        quantum = options.quantum
        self.goal_offs = [(goal - start) / quantum for goal in self.goals]     # goal offsets in quanta (float)
        self.goal_nodes = [_GoalNode(i) for i in range(len(self.goals))]
        self.goal_lattice_keys: dict = {}
        for node, off in zip(self.goal_nodes, self.goal_offs):
            key = np.rint(off)
            if np.all(np.abs(key - off) < 1e-6):
                self.goal_lattice_keys.setdefault(tuple(int(v) for v in key), node)
        steps = float(options.connect_steps)
        self.connect_everywhere = math.isinf(steps)
        self.connect_lo, self.connect_hi = lattice.reach_lo * steps, lattice.reach_hi * steps
        self.count = _Counters()
        self.g: dict = {}          # verified cost of each point
        self.parent: dict = {}     # point -> (parent point, row)
        self.state_cache: dict = {}
        self.edge_cache: dict = {}
        self.known_connect: dict = {}   # goal index -> verdict of the motion from the origin (know_connect)
        self.seen: set = set()
        self.guide_values: dict = {}   # point -> guide value (a guide is a pure function of the point)
        self.configs: dict = {}        # point -> its configuration (read-only), computed once
        self.tie = 0
        self.lists: list = []          # [anchor] or [anchor, guided] of the current pass
        self.incons: list = []         # entries of points closed in this pass whose cost improved
        self.closed: set = set()       # points expanded in the current pass
        self.turn = 0                  # position in the guided / anchor cycle of the current pass
        self.pause_at: int | None = None   # own expansions at which improve returns "pause" (turns)
        self.limit_at: int | None = None   # own expansions at which the plan's expansion budget ends
        self.goal_g = math.inf         # cost of the best goal reached
        self.goal_node = None          # the goal node of that cost

    # -- results ------------------------------------------------------------------------------------
    @property
    def solved(self) -> bool:
        return self.goal_node is not None

    @property
    def goal_index(self) -> int:
        return self.goal_node.index

    # -- geometry -----------------------------------------------------------------------------------
    def config(self, key) -> np.ndarray:
        if key.__class__ is _GoalNode:
            return self.goals[key.index]
        q = self.configs.get(key)
        if q is None:
            q = self.start + np.array(key, dtype=float) * self.options.quantum
            q.flags.writeable = False   # shared with the checks and the path: nobody may change it
            self.configs[key] = q
        return q

    def state_valid(self, key) -> bool:
        ok = self.state_cache.get(key)
        if ok is None:
            self.count.state_checks += 1
            ok = bool(self.state_ok(self.config(key)))
            self.state_cache[key] = ok
        return ok

    def edge_valid(self, parent, row, key) -> bool:
        is_goal = key.__class__ is _GoalNode
        if not is_goal and not self.state_valid(key):
            return False
        edge = (parent, key) if row == CONNECT else (parent, row)
        ok = self.edge_cache.get(edge)
        if ok is None:
            self.count.motion_checks += 1
            if is_goal and self.known_connect and row == CONNECT and not any(parent):   # from the origin
                ok = self.known_connect.get(key.index)
            if ok is None:
                ok = bool(self.motion_ok(self.config(parent), self.config(key)))
            self.edge_cache[edge] = ok
        return ok

    def know_connect(self, goal: int, ok: bool) -> None:
        """Take the verdict of the motion from the origin to goals[goal] (in this search's direction), checked by the
        caller before the search: the CONNECT step between them uses it instead of checking the motion again (counted
        as a motion check when it is used, as the check it replaces)."""
        if not 0 <= goal < len(self.goals):
            raise InvalidInputError(f"know_connect: no goal {goal} (the search has {len(self.goals)})")
        self.known_connect[goal] = bool(ok)

    def goals_near(self, base: np.ndarray) -> list:
        """Return the indices of the goals whose goal region holds the point with lattice key `base`."""
        if self.connect_everywhere:
            return range(len(self.goal_offs))
        lo, hi = self.connect_lo, self.connect_hi
        out = []
        for i, off in enumerate(self.goal_offs):
            offset = off - base
            if ((offset >= lo) & (offset <= hi)).all():
                out.append(i)
        return out

    def heuristic_at(self, base: np.ndarray) -> np.ndarray:
        """Return the lower bound from each successor of the point `base` to the nearest goal."""
        lat = self.lattice
        h = lat.successor_heuristic(self.goal_offs[0], base)
        for off in self.goal_offs[1:]:
            h = np.minimum(h, lat.successor_heuristic(off, base))
        return h

    # -- budget -------------------------------------------------------------------------------------
    def budget_hit(self) -> str | None:
        n = self.count.expansions
        if self.pause_at is not None and n >= self.pause_at:
            return "pause"
        if self.limit_at is not None and n >= self.limit_at:
            return "max_expansions"
        clock = self.clock
        if clock.deadline is not None or clock.poll is not None:
            now = time.perf_counter()
            if clock.deadline is not None and now >= clock.deadline:
                return "timeout"
            if clock.poll is not None and now >= clock.next_poll:
                clock.next_poll = now + clock.period
                if not clock.poll():
                    return "canceled"
        return None

    # -- one ARA* pass ------------------------------------------------------------------------------
    def begin(self, eps: float) -> None:
        """Open the first pass at `eps` with the start point alone (a valid state: the run checked it)."""
        origin = (0,) * len(self.start)
        self.state_cache[origin] = True
        self.seen.add(origin)
        self.count.generated = 1
        zero = np.zeros((1, len(self.start)))
        h0 = min(float(self.lattice.heuristic(off, zero)[0]) for off in self.goal_offs)
        self.lists = [[(eps * h0, 0.0, 0, 0.0, h0, h0, origin, None, None)]]
        self.incons = []

    def improve(self, eps: float) -> str | None:
        """Expand until the best goal's cost is <= the smallest key; return a budget reason if one ran out.

        A budget, a cancel or a "pause" at `pause_at` expansions leaves the pass resumable: calling improve again
        goes on exactly where it stopped (a pause changes nothing in what the search does).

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
        goal_lattice_keys = self.goal_lattice_keys
        goal_offs, goal_nodes = self.goal_offs, self.goal_nodes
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
            goal_g = self.goal_g
            if anchor[0][0] >= goal_g or (guided and guided[0][0] >= goal_g):
                break
            before = turn
            turn = (turn + 1) % cycle
            source = guided if (turn and guided) else anchor
            entry = heappop(source)
            g_new, key, from_key, row = entry[3], entry[6], entry[7], entry[8]
            if g_new >= g.get(key, inf) or key in closed:
                continue  # stale: a copy in the other list, or a cost already beaten
            reason = self.budget_hit()
            if reason:
                heappush(source, entry)  # not evaluated: it stays open for the bound and later passes
                self.tie, self.turn = tie, before
                return reason
            if from_key is not None and not self.edge_valid(from_key, row, key):
                continue
            g[key] = g_new
            parent[key] = (from_key, row)
            if key.__class__ is _GoalNode:
                if g_new < self.goal_g:
                    self.goal_g, self.goal_node = g_new, key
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
            h_list = self.heuristic_at(base).tolist()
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
            goal_g = self.goal_g
            for i, skey in enumerate(skeys):
                skey = goal_lattice_keys.get(skey, skey)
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
            for j in self.goals_near(base):
                node = goal_nodes[j]
                gi = g_new + lat.connect_cost(self.goals[j] - self.config(key))
                if gi < goal_g:
                    tie += 1
                    item = (gi, -gi, tie, gi, 0.0, 0.0, node, key, CONNECT)
                    heappush(anchor, item)
                    if guided is not None:
                        heappush(guided, item)
        self.tie, self.turn = tie, turn
        return None

    def frontier_bound(self) -> float:
        """Return min(g + h) over the non-stale open and inconsistent entries: a lower bound of the optimal cost."""
        g, inf = self.g, math.inf
        return min((e[3] + e[4] for e in self.lists[0] + self.incons if e[3] < g.get(e[6], inf)), default=inf)

    def add_guided(self, lists: list, incons: list, eps: float) -> None:
        """Give every entry its guided key and add the guided heap to `lists` (in place)."""
        entries = lists[0] + incons
        cache = self.guide_values
        keys = list(dict.fromkeys(e[6] for e in entries if e[6].__class__ is not _GoalNode and e[6] not in cache))
        if keys:
            cache.update(zip(keys, self.guide(np.array([self.config(k) for k in keys])).tolist()))
        rekeyed = [e if e[6].__class__ is _GoalNode else e[:5] + (max(e[4], cache[e[6]]),) + e[6:] for e in entries]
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
        """Return (path, rows) from the origin to the best goal reached."""
        key = self.goal_node
        keys, rows = [key], []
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
        path[0], path[-1] = self.start, self.goals[self.goal_node.index]
        return path, tuple(int(r) for r in rows)


def check_ends(count: _Counters, start: np.ndarray, goals: np.ndarray, is_state_valid) -> list[int]:
    """Check the start and every goal; return the indices of the valid goals.

    Raises InvalidStartError for an invalid start, InvalidGoalError when no goal is valid.
    """
    count.state_checks += 1 + len(goals)
    if not is_state_valid(start):
        raise InvalidStartError(f"start {start.tolist()} is not a valid state")
    valid = [i for i, goal in enumerate(goals) if is_state_valid(goal)]
    if not valid:
        if len(goals) == 1:
            raise InvalidGoalError(f"goal {goals[0].tolist()} is not a valid state")
        raise InvalidGoalError(f"none of the {len(goals)} goals is a valid state")
    return valid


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
    start = vector(start, matrix.k, "start")
    goal = vector(goal, matrix.k, "goal")
    clock = Clock(None if timeout is None else started + timeout)
    search = Search(Lattice.of(matrix, float(quantum)), start, goal[None, :], is_state_valid, is_motion_valid,
                    options, clock)
    search.limit_at = max_expansions
    lat, count = search.lattice, search.count
    check_ends(search.count, start, goal[None, :], is_state_valid)
    target = search.goal_nodes[0]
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
        if search.goals_near(base) and search.edge_valid(key, CONNECT, target):
            search.parent[target] = (key, CONNECT)
            break
        for i, skey in enumerate(map(tuple, (base + lat.steps).tolist())):
            skey = search.goal_lattice_keys.get(skey, skey)
            if skey in search.parent:
                continue
            if search.edge_valid(key, i, skey):
                search.parent[skey] = (key, i)
                count.generated += 1
                if skey is target:
                    found = True
                    break
                queue.append(skey)
    if target not in search.parent:
        raise SearchExhaustedError(f"no path with this matrix: BFS expanded all {count.expansions} points",
                                   count.as_dict())
    search.goal_node = target
    path, rows = search.extract()
    return PlanResult(path=path, rows=rows, cost=search.path_cost(path, rows), epsilon=math.nan, path_points=len(path),
                      reference_points=count.generated, expansions=count.expansions,
                      state_checks=count.state_checks, motion_checks=count.motion_checks,
                      time=time.perf_counter() - started, termination="bfs")
