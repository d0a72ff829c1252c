"""Running a plan: the searches of one task in turns, the anytime passes, one budget and a monitor.

`PlanRun` is a plan in progress. `advance(n)` runs it for at most n more expansions and says whether it has
ended; `result()` then returns the PlanResult or raises the core's error. Pausing changes nothing in what the
searches do, so a run advanced in slices gives exactly the answer of one run to the end (`plan`): other
planners can take turns with it (a learned matrix and its initial matrix in `Portfolio`, a roadmap query).

Searches come from a backend: "python" (`search.Search`, the reference) or "native" (the compiled extension,
`native.NativeSearch`, same answers); "auto" takes the compiled one when it is installed.
"""

from __future__ import annotations

import math
import time
from typing import Callable, Sequence

import numpy as np

from .errors import (AAStarError, BudgetExceededError, InvalidInputError, PlanCanceledError,
                     SearchExhaustedError)
from .lattice import Lattice
from .matrix import AdaptiveMatrix
from .search import (CONNECT, Clock, PlanResult, Progress, Search, SearchOptions, _Counters, check_ends,
                     goal_array, vector)

#: Most goals that get a search of their own from the goal (the nearest by the heuristic, with bidirectional).
MAX_REVERSE_GOALS = 4
#: Seconds between two calls of a monitor while a plan runs.
MONITOR_PERIOD = 0.02

Monitor = Callable[[Progress], bool]
BACKENDS = ("auto", "python", "native")


def search_backend(backend: str = "auto"):
    """Return the search class of `backend` ("auto", "python" or "native")."""
    if backend not in BACKENDS:
        raise InvalidInputError(f"backend must be one of {BACKENDS}, got {backend!r}")
    if backend == "python":
        return Search
    from . import native

    if native.available():
        return native.NativeSearch
    if backend == "native":
        raise InvalidInputError(f"the compiled backend is not installed: {native.import_error()}")
    return Search


def _sum_stats(parts: Sequence[dict]) -> dict:
    total: dict = {}
    for part in parts:
        for name, value in part.items():
            if isinstance(value, (int, float)) and not isinstance(value, bool):
                total[name] = total.get(name, 0) + value
    return total


class _Stepped:
    """What PlanRun and Portfolio share: a plan run by `advance` until it has ended, then its result or error."""

    _done: bool
    _result: PlanResult | None
    _error: Exception | None

    def advance(self, max_expansions: int | None = None) -> bool:
        raise NotImplementedError

    @property
    def done(self) -> bool:
        """Whether the plan has ended (result() answers without running)."""
        return self._done

    def result(self) -> PlanResult:
        """Return the result of the ended run, or raise its error (InvalidInputError if it has not ended)."""
        if not self._done:
            raise InvalidInputError("the plan has not ended: call advance() until it returns True")
        if self._error is not None:
            raise self._error
        return self._result

    def finish(self) -> PlanResult:
        """Run to the end and return the result (or raise)."""
        self.advance(None)
        return self.result()


class PlanRun(_Stepped):
    """A plan from start to goal(s) with the effective rows of `matrix`, run in slices (see the module docstring).

    Args:
        matrix, start, goal, is_state_valid, is_motion_valid, options, guide, reverse_guide: as for `plan`.
        monitor: called with a Progress about every MONITOR_PERIOD seconds while the plan runs; returning False
            stops it (PlanCanceledError).
        backend: "auto", "python" or "native".
        label: the `matrix` field of the result ("adaptive" or "initial").
        clock: a Clock shared with other runs (their common deadline and monitor); replaces timeout and monitor.
        started: perf_counter() time the plan counts from (default: now).
        known_motions: {goal index: verdict} of straight motions start -> goal the caller has checked already
            (with the same is_motion_valid): the searches take each verdict for that straight step instead of
            checking the motion again, and count it as the check it replaces (the answer is unchanged).

    Raises (at construction): InvalidInputError, InvalidStartError, InvalidGoalError.
    """

    def __init__(self, matrix: AdaptiveMatrix, start, goal, is_state_valid, is_motion_valid,
                 options: SearchOptions = SearchOptions(), guide=None, reverse_guide=None,
                 monitor: Monitor | None = None, backend: str = "auto", label: str = "adaptive",
                 clock: Clock | None = None, started: float | None = None, known_motions: dict | None = None):
        self.started = time.perf_counter() if started is None else started
        if not isinstance(matrix, AdaptiveMatrix):
            raise InvalidInputError(f"matrix must be an AdaptiveMatrix, got {type(matrix).__name__}")
        if not isinstance(options, SearchOptions):
            raise InvalidInputError(f"options must be SearchOptions, got {type(options).__name__}")
        k = matrix.k
        start = vector(start, k, "start")
        goals = goal_array(goal, k)
        self.options, self.label, self.monitor = options, label, monitor
        if clock is None:
            deadline = None if options.timeout is None else self.started + options.timeout
            clock = Clock(deadline, self._poll if monitor is not None else None, MONITOR_PERIOD)
        self.clock = clock
        self.offset = 0          # expansions spent elsewhere under the same budget (Portfolio)
        self._ends = _Counters()
        self._valid = check_ends(self._ends, start, goals, is_state_valid)
        self._invalid = [i for i in range(len(goals)) if i not in self._valid]
        self._done, self._result, self._error = False, None, None
        self._running = None
        self._best = None
        self._solutions: list = []
        self.searches: list = []
        self._reverse_skipped = 0
        lattice = Lattice.of(matrix, float(options.quantum))
        known = known_motions or {}
        for i in self._valid:
            if np.all(np.abs((goals[i] - start) / options.quantum) < 0.5):
                # Start and goal share a reference point: the path is the direct segment (or nothing).
                self._ends.motion_checks += 1
                ok = known.get(i)
                if np.array_equal(start, goals[i]) or (is_motion_valid(start, goals[i]) if ok is None else ok):
                    self._direct(lattice, start, goals[i], i)
                    return
        cls = search_backend(backend)
        self.searches.append(cls(lattice, start, goals[self._valid], is_state_valid, is_motion_valid, options,
                                 clock, guide))
        for j, i in enumerate(self._valid):
            if i in known:
                self.searches[0].know_connect(j, known[i])
        self._goal_of = [None]   # original goal index per search (None: the forward search, by its own index)
        # A straight motion to the one goal known to be valid is the forward search's first expansion and its
        # answer (cost LP(goal - start), the lower bound): searches from the goal would never expand.
        straight = len(self._valid) == 1 and known.get(self._valid[0]) is True
        self._reverse_skipped = int(options.bidirectional and straight)   # reported as a search of 0 expansions
        if options.bidirectional and not straight:
            # A search from each of the nearest goals; its edge a -> b is the forward motion b -> a.
            zero = np.zeros((1, k))
            near = sorted(self._valid, key=lambda i: float(lattice.heuristic((goals[i] - start) / options.quantum,
                                                                            zero)[0]))
            for i in near[:MAX_REVERSE_GOALS]:
                self.searches.append(cls(lattice.reversed(), goals[i], start[None, :], is_state_valid,
                                         is_motion_valid, options, clock, reverse_guide, reverse=True))
                if i in known:   # its straight step goal -> start is the forward motion start -> goal
                    self.searches[-1].know_connect(0, known[i])
                self._goal_of.append(i)
        self._eps = float(options.epsilon)
        for each in self.searches:
            each.begin(self._eps)
        self._stage = "first"
        self._live = list(self.searches)
        self._round: list = []
        self._pos = 0
        self._turn_end = None
        self._cap = None

    # -- state --------------------------------------------------------------------------------------
    @property
    def has_solution(self) -> bool:
        """Whether a first path has been found (an anytime plan may still be improving it)."""
        if self._done:
            return self._result is not None
        return self._stage == "improve" and self._search.solved

    @property
    def expansions(self) -> int:
        """Return the expansions made so far by all searches of this run."""
        return sum(s.count.expansions for s in self.searches)

    def stats(self) -> dict:
        """Return the counters summed (a search from a goal that never had a turn counts nothing)."""
        parts = [self._ends.as_dict()]
        parts += [s.count.as_dict() for s in self.searches[:1] + [s for s in self.searches[1:] if s.count.expansions]]
        return _sum_stats(parts)

    def progress(self, phase: str = "search") -> Progress:
        """Return the run's Progress now."""
        search = self._search if self._best is not None else (self._running or
                                                              (self.searches[0] if self.searches else None))
        bound = self._solutions[-1][2] if self._solutions else math.inf
        direction = "reverse" if search is not None and search.reverse else "forward"
        return Progress(time.perf_counter() - self.started, self.expansions + self.offset, bound, direction,
                        self.label, phase)

    def _poll(self) -> bool:
        return self.monitor(self.progress()) is not False

    # -- running ------------------------------------------------------------------------------------
    def advance(self, max_expansions: int | None = None) -> bool:
        """Run at most `max_expansions` more expansions (None: to the end); return whether the plan has ended."""
        if self._done:
            return True
        self._cap = None if max_expansions is None else self.expansions + int(max_expansions)
        try:
            while not self._done:
                step = self._step_first if self._stage == "first" else self._step_improve
                if not step():
                    return False
        except AAStarError as exc:
            self._error, self._done = exc, True
        return True

    def _improve(self, search, turn_end: int | None) -> str | None:
        pause = turn_end
        if self._cap is not None:
            room = search.count.expansions + (self._cap - self.expansions)
            pause = room if pause is None else min(pause, room)
        search.pause_at = pause
        budget = self.options.max_expansions
        search.limit_at = None if budget is None else \
            search.count.expansions + (budget - self.expansions - self.offset)
        self._running = search
        try:
            return search.improve(self._eps)
        finally:
            search.pause_at = None

    def _step_first(self) -> bool:
        """One turn of the first pass (or part of it); return False when the advance budget is used up."""
        opts = self.options
        if len(self.searches) == 1:
            search = self.searches[0]
            reason = self._improve(search, None)
            if reason == "pause":
                return False
            self._first_done(search, reason)
            return True
        if self._turn_end is None:
            if self._pos >= len(self._round):
                self._round, self._pos = list(self._live), 0
            each = self._round[self._pos]
            turn = opts.bidirectional_slice
            if each is self.searches[0] and each.count.expansions == 0 and opts.bidirectional_after > 0:
                turn = opts.bidirectional_after
            if opts.max_expansions is not None:
                left = opts.max_expansions - self.expansions - self.offset
                if left <= 0:
                    self._first_done(each, "max_expansions")
                    return True
                turn = min(turn, left)
            self._turn_end = each.count.expansions + turn
        each = self._round[self._pos]
        reason = self._improve(each, self._turn_end)
        if reason == "pause":
            if each.count.expansions < self._turn_end:
                return False          # the advance budget ended inside the turn
            self._turn_end = None
            self._pos += 1
            return True
        self._turn_end = None
        if reason or each.solved:
            self._first_done(each, reason)
            return True
        self._live.remove(each)       # no path on its lattice: the others go on
        self._pos += 1
        if not self._live:
            self._first_done(each, None)
        return True

    def _first_done(self, search, reason: str | None) -> None:
        self._stage, self._search, self._reason = "improve", search, reason
        self._eps_proved = math.inf   # epsilon of the last pass that ran to its end
        self._pending = False         # True: the next pass is open and must run

    def _step_improve(self) -> bool:
        """Evaluate the pass that ended and open the next one (anytime); return False on the advance budget."""
        search, opts = self._search, self.options
        if self._pending:
            reason = self._improve(search, None)
            if reason == "pause":
                return False
            self._reason, self._pending = reason, False
        reason, eps = self._reason, self._eps
        if not reason and (search.guide is None or eps <= 1.0):
            self._eps_proved = min(self._eps_proved, eps)
        if not search.solved:
            stats = self.stats()
            if reason == "canceled":
                raise PlanCanceledError(f"canceled after {stats['expansions']} expansions "
                                        f"({time.perf_counter() - self.started:.3f} s)", stats)
            if reason:
                raise BudgetExceededError(
                    f"{reason.replace('_', ' ')} reached after {stats['expansions']} expansions "
                    f"({time.perf_counter() - self.started:.3f} s) before a first solution", stats, reason)
            where = " in either direction" if len(self.searches) > 1 else ""
            raise SearchExhaustedError(
                f"no path with this matrix{where}: all {stats['expansions']} reachable reference points expanded",
                stats)
        path, rows = search.extract()
        cost = search.path_cost(path, rows)
        if self._best is None or cost < self._best[2]:
            self._best = (path, rows, cost, search.goal_index)
        # With epsilon 1 a finished pass is optimal (consistent heuristic); else bound by the frontier.
        lower = math.inf if self._eps_proved == 1.0 else search.frontier_bound()
        bound = 1.0 if lower == math.inf else max(1.0, min(self._eps_proved, self._best[2] / lower))
        if bound <= 1.0 + 1e-12:
            bound = 1.0  # rounding noise of the connect cost, not a gap
        self._solutions.append((time.perf_counter() - self.started, self._best[2], bound))
        if reason == "canceled":
            raise PlanCanceledError(f"canceled after a first solution ({self.stats()['expansions']} expansions)",
                                    self.stats(), partial=self._make(reason, bound))
        if reason:
            termination = reason
        elif bound <= 1.0 + 1e-12:
            termination = "optimal"
        elif not opts.anytime:
            termination = "single_pass"
        elif bound <= opts.final_epsilon + 1e-12:
            termination = "final_epsilon"
        else:
            self._eps = max(opts.final_epsilon, min(eps - opts.epsilon_step, bound))
            search.reopen(self._eps)
            self._pending = True
            return True
        self._result, self._done = self._make(termination, bound), True
        return True

    def _make(self, termination: str, bound: float) -> PlanResult:
        search = self._search
        path, rows, cost, index = self._best
        if search.reverse:
            path, rows = path[::-1].copy(), rows[::-1]
            goal_index = self._goal_of[self.searches.index(search)]
        else:
            goal_index = self._valid[index]
        stats = self.stats()
        extra = {}
        if len(self.searches) > 1 or self._reverse_skipped:
            extra["expansions_by_direction"] = [s.count.expansions for s in self.searches] + \
                [0] * self._reverse_skipped
        if self._invalid:
            extra["invalid_goals"] = list(self._invalid)
        return PlanResult(path=path, rows=rows, cost=float(cost), epsilon=float(bound), path_points=len(path),
                          reference_points=stats["reference_points"], expansions=stats["expansions"],
                          state_checks=stats["state_checks"], motion_checks=stats["motion_checks"],
                          time=time.perf_counter() - self.started, solutions=tuple(self._solutions),
                          termination=termination, matrix=self.label,
                          direction="reverse" if search.reverse else "forward", goal_index=goal_index,
                          extra=extra)

    def _direct(self, lattice: Lattice, start: np.ndarray, goal: np.ndarray, index: int) -> None:
        elapsed = time.perf_counter() - self.started
        same = np.array_equal(start, goal)
        path = start[None, :] if same else np.array([start, goal])
        rows = () if same else (CONNECT,)
        cost = 0.0 if same else lattice.connect_cost(goal - start)
        extra = {"invalid_goals": list(self._invalid)} if self._invalid else {}
        self._result = PlanResult(path, rows, cost, 1.0, len(path), 1, 0, self._ends.state_checks,
                                  self._ends.motion_checks, elapsed, ((elapsed, cost, 1.0),), "optimal",
                                  matrix=self.label, goal_index=index, extra=extra)
        self._done = True


def plan(matrix: AdaptiveMatrix, start, goal, is_state_valid, is_motion_valid,
         options: SearchOptions = SearchOptions(), guide=None, reverse_guide=None,
         monitor: Monitor | None = None, backend: str = "auto") -> PlanResult:
    """Plan a path from start to goal with the effective rows of `matrix`.

    goal: one goal (k,) or several (n, k); the search ends at whichever it reaches first (result.goal_index).
    guide: optional informed estimate of the cost to go, (n, k) configurations -> (n,) costs, that need
    not be admissible (for example a workspace distance around obstacles). Passes with epsilon > 1 order
    the open list by g + epsilon * max(h, guide); the pass at epsilon 1 uses h alone, so the anytime
    search still ends optimal. The bound of a guided pass is the frontier bound alone.
    reverse_guide: the same towards the start, for the searches from the goals (options.bidirectional); None
    leaves them unguided.
    monitor: see PlanRun.

    Raises:
        InvalidInputError: start or goal malformed.
        InvalidStartError, InvalidGoalError: the state check refuses the start, or every goal.
        SearchExhaustedError: no path exists with this matrix (every reachable point expanded; with
            bidirectional, in every direction).
        BudgetExceededError: max_expansions or timeout reached before a first solution.
        PlanCanceledError: the monitor returned False.
    """
    return PlanRun(matrix, start, goal, is_state_valid, is_motion_valid, options, guide, reverse_guide, monitor,
                   backend).finish()


class Portfolio(_Stepped):
    """Plans of one task with several matrices, taking turns under one budget.

    The turn goes to the run that has spent the fewest expansions (the first listed on a tie), for
    max(slice_expansions, growth * what it has spent) expansions: the runs stay within one turn of each other, and
    turns grow with the task, so their cost stays small. The first run to find a path answers and alone goes on
    improving it (anytime); a run that exhausts its search leaves the turns to the others. With two runs the
    portfolio spends at most max(2 n + slice_expansions, n (2 - growth) / (1 - growth)) expansions, n those of the
    run that answers alone (2.33 n for growth 0.25). Same interface as PlanRun.

    Args:
        runs: the PlanRuns, all built with the same `clock` (one deadline and monitor) and options.
        slice_expansions: the smallest turn (>= 1).
        growth: a turn's share of what its run has spent (0 <= growth < 1).

    The runs share the expansion budget of their options (each counts the others' expansions against it).
    """

    def __init__(self, runs: Sequence[PlanRun], slice_expansions: int, started: float | None = None,
                 growth: float = 0.25):
        if not runs:
            raise InvalidInputError("a portfolio needs at least one run")
        if not isinstance(slice_expansions, int) or slice_expansions < 1:
            raise InvalidInputError(f"slice_expansions must be an integer >= 1, got {slice_expansions!r}")
        if not 0.0 <= growth < 1.0:
            raise InvalidInputError(f"growth must be in [0, 1), got {growth!r}")
        self.runs = list(runs)
        self.slice = slice_expansions
        self.growth = float(growth)
        self.started = time.perf_counter() if started is None else started
        self._live = [r for r in self.runs if not r.done or r.has_solution]
        self._winner = next((r for r in self.runs if r.has_solution), None)
        self._done, self._result, self._error = False, None, None
        self._outcome = {r.label: "running" for r in self.runs}

    @property
    def has_solution(self) -> bool:
        return self._winner is not None

    @property
    def expansions(self) -> int:
        return sum(r.expansions for r in self.runs)

    def progress(self, phase: str = "search") -> Progress:
        run = self._winner or min(self._live or self.runs, key=lambda r: r.expansions)
        p = run.progress(phase)
        return Progress(time.perf_counter() - self.started, self.expansions, p.bound, p.direction, p.matrix, phase)

    def advance(self, max_expansions: int | None = None) -> bool:
        """Run at most `max_expansions` more expansions (None: to the end); return whether the plan has ended."""
        if self._done:
            return True
        cap = None if max_expansions is None else self.expansions + int(max_expansions)
        while not self._done:
            if self._winner is not None:
                run = self._winner
                run.offset = self.expansions - run.expansions
                if not run.advance(None if cap is None else max(0, cap - self.expansions)):
                    return False
                self._finish()
                continue
            run = min(self._live, key=lambda r: r.expansions)   # min keeps the first of equals
            step = max(self.slice, int(math.ceil(self.growth * run.expansions)))
            if cap is not None:
                if cap - self.expansions <= 0:
                    return False
                step = min(step, cap - self.expansions)
            run.offset = self.expansions - run.expansions
            run.advance(step)
            if run.has_solution:
                self._winner = run
                self._outcome[run.label] = "answered"
                continue
            if run.done:
                self._live.remove(run)
                try:
                    run.result()
                except SearchExhaustedError:
                    self._outcome[run.label] = "exhausted"
                except AAStarError as exc:
                    self._outcome[run.label] = "budget" if isinstance(exc, BudgetExceededError) else "canceled"
                    self._fail(exc)
                    continue
                if not self._live:
                    self._fail(None)
                continue
        return True

    def _record(self) -> dict:
        return {r.label: {"expansions": r.expansions, "outcome": self._outcome[r.label]} for r in self.runs}

    def _finish(self) -> None:
        run = self._winner
        try:
            result = run.result()
        except PlanCanceledError as exc:
            self._fail(exc)
            return
        totals = _sum_stats([r.stats() for r in self.runs])
        from dataclasses import replace

        self._result = replace(result, expansions=totals["expansions"], state_checks=totals["state_checks"],
                               motion_checks=totals["motion_checks"],
                               reference_points=totals["reference_points"],
                               time=time.perf_counter() - self.started,
                               extra={**result.extra, "portfolio": self._record()})
        self._done = True

    def _fail(self, error: AAStarError | None) -> None:
        """End without a path: with `error` (a budget or a cancel), else every run exhausted its search."""
        stats = _sum_stats([r.stats() for r in self.runs])
        if error is None:
            error = SearchExhaustedError(
                f"no path with any matrix of the portfolio: all {stats['expansions']} reachable reference points "
                f"expanded", stats)
        else:
            error.stats = stats
        error.portfolio = self._record()
        self._error, self._done = error, True
