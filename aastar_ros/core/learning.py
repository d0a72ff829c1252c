"""The learning rule of Adaptive AA*: strengthen the rows that formed optimal paths.

During a plan the matrix stays fixed. Afterwards, for the path P_opt of each result given to
`LearnedMatrix.update`:

1. contribution: row i's share of the steps of P_opt (uses_i / steps; the connect step is no row);
   with several results (a task set) the shares are averaged over the results;
2. reward: the `top_k` rows of largest share (ties: lower row index first; None = every used row) whose
   share is >= `min_share` get `increment` added to every entry of their weight vector (moves and cost, so
   a row's cost per unit length stays the same), or `increment * share` when `proportional`;
3. decay (the pruning variant): every row not used subtracts `decay` from its weight vector, and a row with
   a weight below `prune_threshold` (Phi) is replaced by a random row (seeded, reproducible), weights 1;
4. the new matrix is used for the next plan; the best matrix seen so far (smallest score, by `keep_best_by`)
   is kept so that a caller can roll back (the paper reports unsteady results after step 14).

The paper's A_14 (rows +x -> 7, +y -> 6, +-theta -> 2 after 14 steps) corresponds to increment 1.0 with
top_k = 1: one row gains one unit per learning step.
"""

from __future__ import annotations

import math
import time
from dataclasses import asdict, dataclass, field, replace
from typing import Callable, Iterable, Sequence

import numpy as np

from .errors import BudgetExceededError, InvalidInputError, MatrixError, SearchExhaustedError
from .lattice import Lattice
from .matrix import AdaptiveMatrix
from .run import PlanRun, Portfolio
from .search import CONNECT, PlanResult, SearchOptions

SCORES = ("path_points", "expansions", "cost", "time")


@dataclass(frozen=True)
class LearningRule:
    """Parameters of the learning rule (see the module docstring).

    Attributes:
        increment: added to each entry of a rewarded row's weight vector (dimensionless, > 0).
        top_k: number of rows rewarded per update, by contribution (None: every row used).
        min_share: smallest share of the path's steps a row needs to be rewarded (0..1).
        proportional: scale the increment by the row's share.
        decay: subtracted from the weight vectors of rows not used (>= 0; 0 = no decay).
        prune_threshold: Phi; a row whose smallest weight falls below it is replaced (None = never).
        seed: seed of the random rows that replace pruned ones.
        keep_best_by: score of the best matrix kept, one of "path_points", "expansions", "cost", "time"
            (smaller is better, summed over the results of an update; fewer failed tasks always wins).
        max_weight: upper limit of any weight, so one row cannot grow without bound (None = no limit).
        on_fallback: when a task needed the initial matrix (the learned one exhausted its search):
            "rollback" makes the best matrix current again (the initial one if the best is the current),
            "keep" goes on with the current matrix.
        random_rows: "real" draws replacement rows with real components; "grid" draws integer multiples
            of each dimension's base step, so grid worlds stay on their grid.
    """

    increment: float = 1.0
    top_k: int | None = 1
    min_share: float = 0.0
    proportional: bool = False
    decay: float = 0.0
    prune_threshold: float | None = None
    seed: int = 0
    keep_best_by: str = "path_points"
    max_weight: float | None = None
    on_fallback: str = "rollback"
    random_rows: str = "real"

    def __post_init__(self):
        def bad(name, why):
            raise InvalidInputError(f"LearningRule.{name} = {getattr(self, name)!r}: {why}")

        def number(name, optional=False):
            value = getattr(self, name)
            if value is None and optional:
                return None
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
                bad(name, "must be a finite number" + (" or None" if optional else ""))
            return value

        if number("increment") <= 0:
            bad("increment", "must be > 0")
        if self.top_k is not None and (isinstance(self.top_k, bool) or not isinstance(self.top_k, int)
                                       or self.top_k < 1):
            bad("top_k", "must be a positive integer or None")
        if not 0.0 <= number("min_share") <= 1.0:
            bad("min_share", "must be between 0 and 1")
        if number("decay") < 0:
            bad("decay", "must be >= 0")
        threshold = number("prune_threshold", optional=True)
        if threshold is not None and threshold <= 0:
            bad("prune_threshold", "must be > 0 or None")
        if isinstance(self.seed, bool) or not isinstance(self.seed, int) or self.seed < 0:
            bad("seed", "must be an integer >= 0")
        if self.keep_best_by not in SCORES:
            bad("keep_best_by", f"must be one of {SCORES}")
        cap = number("max_weight", optional=True)
        if cap is not None and cap < 1:
            bad("max_weight", "must be >= 1 or None")
        if self.on_fallback not in ("rollback", "keep"):
            bad("on_fallback", "must be 'rollback' or 'keep'")
        if self.random_rows not in ("real", "grid"):
            bad("random_rows", "must be 'real' or 'grid'")

    def to_dict(self) -> dict:
        return asdict(self)

    @classmethod
    def from_dict(cls, data: dict) -> "LearningRule":
        return cls(**data)


def contributions(results: Sequence[PlanResult], m: int) -> tuple[np.ndarray, np.ndarray]:
    """Return (uses per row summed, mean share per row) over the results' paths."""
    uses = np.zeros(m)
    shares = np.zeros(m)
    counted = 0
    for result in results:
        rows = [r for r in result.rows if r != CONNECT]
        if not rows:
            continue
        counts = np.bincount(np.asarray(rows, dtype=np.int64), minlength=m)[:m]
        uses += counts
        shares += counts / len(rows)
        counted += 1
    if counted:
        shares /= counted
    return uses, shares


@dataclass(frozen=True)
class LearnedMatrix:
    """A learning run's state: the initial matrix, the current one, the best one, and the history."""

    initial: AdaptiveMatrix
    matrix: AdaptiveMatrix
    rule: LearningRule = LearningRule()
    step: int = 0
    history: tuple = ()
    best: AdaptiveMatrix | None = None
    best_step: int = 0
    best_score: float = math.inf
    best_failed: int = 0
    quantum: float = 1e-6
    meta: dict = field(default_factory=dict, compare=False)

    @classmethod
    def fresh(cls, initial: AdaptiveMatrix, rule: LearningRule = LearningRule(),
              quantum: float = 1e-6) -> "LearnedMatrix":
        """Start learning from `initial` (its weights are reset to 1.0)."""
        start = initial.initial()
        return cls(initial=start, matrix=start, rule=rule, best=start, quantum=quantum)

    @property
    def names(self) -> tuple[str, ...]:
        return self.initial.names

    def update(self, results: PlanResult | Iterable[PlanResult], failures: int = 0) -> "LearnedMatrix":
        """Return the state after one learning step from the results of plans made with `self.matrix`.

        Args:
            results: the solved tasks of this step.
            failures: tasks of this step that were not solved at all (they count against the matrix).

        Results the initial matrix answered (`plan_learned`'s portfolio) carry no information on the current
        rows: they are recorded, and count as failed when the learned matrix exhausted its search on the task (a
        path it cannot find); when the initial matrix was only faster they change nothing.
        """
        if isinstance(results, PlanResult):
            results = [results]
        results = list(results)
        if not isinstance(failures, int) or failures < 0:
            raise InvalidInputError(f"failures must be an integer >= 0, got {failures!r}")
        if not results and not failures:
            raise InvalidInputError("update needs at least one PlanResult or failure")
        used = [r for r in results if r.matrix == "adaptive"]
        rule, matrix = self.rule, self.matrix
        score = float(sum(getattr(r, rule.keep_best_by) for r in results))
        failed = failures + sum(1 for r in results if adaptive_failed(r))
        entry = {"step": self.step + 1, "tasks": len(results) + failures, "failed": failed, "score": score,
                 "path_points": [int(r.path_points) for r in results],
                 "expansions": [int(r.expansions) for r in results],
                 "cost": [float(r.cost) for r in results],
                 "matrix_used": [r.matrix for r in results], "rewarded": [], "pruned": []}

        # The best matrix is judged on the plans it made (those before this update): fewest failed
        # tasks first, then the score.
        best, best_step, best_score, best_failed = self.best, self.best_step, self.best_score, self.best_failed
        if self.step == 0 or (failed, score) < (best_failed, best_score):
            best, best_step, best_score, best_failed = matrix, self.step, score, failed

        if failed and rule.on_fallback == "rollback":
            back = best if best != matrix else self.initial
            entry["rolled_back_to"] = best_step if best != matrix else "initial"
            return replace(self, matrix=back, step=self.step + 1, history=self.history + (entry,),
                           best=best, best_step=best_step, best_score=best_score, best_failed=best_failed)

        weights = matrix.weights.copy()
        moves, costs = matrix.base_moves.copy(), matrix.base_costs.copy()
        uses, shares = contributions(used, matrix.m)
        order = sorted((i for i in range(matrix.m) if uses[i] > 0 and shares[i] >= rule.min_share),
                       key=lambda i: (-shares[i], i))
        if rule.top_k is not None:
            order = order[:rule.top_k]
        for i in order:
            weights[i] += rule.increment * (shares[i] if rule.proportional else 1.0)
            entry["rewarded"].append(int(i))
        if rule.max_weight is not None:
            np.minimum(weights, rule.max_weight, out=weights)
        if used and rule.decay > 0:
            unused = uses == 0
            weights[unused] -= rule.decay
        # A decayed weight is held at a small positive floor, never <= 0.
        np.maximum(weights, 1e-3, out=weights)
        if used and rule.prune_threshold is not None:
            rng = np.random.default_rng([rule.seed, self.step + 1])
            for i in np.flatnonzero(weights.min(axis=1) < rule.prune_threshold):
                new = _random_row(matrix, moves, costs, weights, int(i), rng, self.quantum, rule.random_rows)
                if new is not None:
                    moves[i], costs[i] = new
                    weights[i] = 1.0
                    entry["pruned"].append(int(i))
        new_matrix = matrix.with_rows(moves, costs, weights)
        return replace(self, matrix=new_matrix, step=self.step + 1, history=self.history + (entry,),
                       best=best, best_step=best_step, best_score=best_score, best_failed=best_failed)

    def rollback(self) -> "LearnedMatrix":
        """Return the state with the best matrix seen as the current matrix."""
        return replace(self, matrix=self.best if self.best is not None else self.matrix)

    def reset(self) -> "LearnedMatrix":
        """Return a fresh state from the initial matrix, keeping the rule."""
        return LearnedMatrix.fresh(self.initial, self.rule, self.quantum)


def _random_row(matrix: AdaptiveMatrix, moves, costs, weights, i: int, rng, quantum: float,
                kind: str = "real"):
    """Draw a random row for row i that keeps the rows (with `weights`) positively spanning.

    Its cost is the cheapest cost per unit length (L1) of the base rows times its length. Return
    (move, cost), or None after 20 tries.
    """
    base = np.abs(matrix.base_moves)
    scale = base.max(axis=0)
    rate = float(np.min(matrix.base_costs / base.sum(axis=1)))
    # Each dimension's base step: the smallest non-zero component in that column.
    step = np.where(base > 0, base, np.inf).min(axis=0)
    for _ in range(20):
        if kind == "grid":
            reach = np.maximum(1, np.rint(scale / step)).astype(int)
            move = rng.integers(-reach, reach + 1) * step
        else:
            move = rng.uniform(-1.0, 1.0, size=matrix.k) * scale
        if np.all(np.abs(move) < quantum):
            continue
        cost = rate * float(np.abs(move).sum())
        trial_moves = moves.copy()
        trial_costs = costs.copy()
        trial_moves[i], trial_costs[i] = move, cost
        eff = weights.copy()
        eff[i] = 1.0
        try:
            Lattice(eff[:, :-1] * trial_moves, eff[:, -1] * trial_costs, quantum)
        except MatrixError:
            continue
        return move, cost
    return None


#: The smallest turn [expansions] of the learned matrix and its initial matrix in `plan_learned`'s portfolio.
PORTFOLIO_SLICE = 8


def current_and_initial(learned: LearnedMatrix | AdaptiveMatrix) -> tuple[AdaptiveMatrix, AdaptiveMatrix]:
    """Return (the current matrix, the initial matrix) of a LearnedMatrix, or of a bare AdaptiveMatrix."""
    if isinstance(learned, LearnedMatrix):
        return learned.matrix, learned.initial
    return learned, learned.initial()


def portfolio_run(learned: LearnedMatrix | AdaptiveMatrix, start, goal, is_state_valid: Callable,
                  is_motion_valid: Callable, options: SearchOptions = SearchOptions(),
                  guide: Callable | None = None, reverse_guide: Callable | None = None, monitor=None,
                  backend: str = "auto", slice_expansions: int = PORTFOLIO_SLICE, known_motions: dict | None = None):
    """Return the run (PlanRun or Portfolio, see `run`) of a plan with a learned matrix and its initial matrix.

    Learning must never make a solvable task unsolvable, nor much slower: long learned rows can skip over the
    only narrow passage, or make a search that never runs dry but never gets there either. So when the current
    matrix differs from the initial one, both search in turns (`run.Portfolio`: the one that has spent less goes
    next, turns of at least `slice_expansions`) under one budget; the first path answers, and its result's
    `matrix` says which matrix found it ("adaptive" or "initial"), and `extra["portfolio"]` what each spent and
    how it ended. An unchanged matrix plans alone. known_motions: as for PlanRun (given to every run).
    """
    current, initial = current_and_initial(learned)
    if current == initial:
        return PlanRun(current, start, goal, is_state_valid, is_motion_valid, options, guide, reverse_guide,
                       monitor, backend, known_motions=known_motions)
    started = time.perf_counter()
    probe = PlanRun(current, start, goal, is_state_valid, is_motion_valid, options, guide, reverse_guide,
                    None, backend, started=started, known_motions=known_motions)
    runs = [probe, PlanRun(initial, start, goal, is_state_valid, is_motion_valid, options, guide, reverse_guide,
                           None, backend, label="initial", clock=probe.clock, started=started,
                           known_motions=known_motions)]
    folio = Portfolio(runs, slice_expansions, started=started)
    if monitor is not None:
        probe.clock.poll = lambda: monitor(folio.progress()) is not False
    return folio


def plan_learned(learned: LearnedMatrix | AdaptiveMatrix, start, goal, is_state_valid: Callable,
                 is_motion_valid: Callable, options: SearchOptions = SearchOptions(),
                 guide: Callable | None = None, reverse_guide: Callable | None = None, monitor=None,
                 backend: str = "auto", slice_expansions: int = PORTFOLIO_SLICE) -> PlanResult:
    """Plan with the learned matrix and its initial matrix as a portfolio (see `portfolio_run`)."""
    return portfolio_run(learned, start, goal, is_state_valid, is_motion_valid, options, guide, reverse_guide,
                         monitor, backend, slice_expansions).finish()


def adaptive_failed(result: PlanResult) -> bool:
    """Return whether the learned matrix of a portfolio exhausted its search on the task of `result`."""
    if result.matrix == "adaptive":
        return False
    record = result.extra.get("portfolio", {}).get("adaptive")
    return record is None or record["outcome"] == "exhausted"
