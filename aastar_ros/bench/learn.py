"""Learning runs for the benchmark: steps of LearnedMatrix.update over a task set, keeping the best matrix."""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np

from ..core import (AAStarError, AdaptiveMatrix, BudgetExceededError, LearnedMatrix, LearningRule, PlanResult,
                    SearchExhaustedError)


@dataclass(frozen=True)
class LearningRun:
    """Outcome of `learn`: the best matrix, the step it came from and the curve of every step.

    curve: one dict per step 0..steps with the matrix used at that step: "step", "solved", "tasks",
        "expansions" (sum; an unsolved task counts with the expansions it spent), "time" (s, sum of plan calls).
    """

    rule: LearningRule
    best: AdaptiveMatrix
    best_step: int
    curve: tuple
    learning_time: float  # s, all plan calls and updates
    final: LearnedMatrix = field(repr=False, default=None)

    def best_entry(self) -> dict:
        """Return the curve entry of the best step."""
        return self.curve[self.best_step]


def _score(entry: dict) -> tuple:
    # Solving more tasks comes first; among equals, fewer expansions.
    return (entry["tasks"] - entry["solved"], entry["expansions"])


def plan_task_set(planner_for, tasks, learned) -> tuple[list[PlanResult], dict]:
    """Plan every task with the current matrix of `learned`; return the results that solved and a curve entry."""
    planner = planner_for(learned)
    results, expansions, solved, spent = [], 0, 0, 0.0
    for task in tasks:
        t0 = time.perf_counter()
        try:
            result = planner.plan(task.start, task.goal)
        except (BudgetExceededError, SearchExhaustedError) as exc:
            expansions += int(exc.stats.get("expansions", 0))
            spent += time.perf_counter() - t0
            continue
        spent += time.perf_counter() - t0
        results.append(result)
        expansions += result.expansions
        solved += 1
    return results, {"solved": solved, "tasks": len(tasks), "expansions": expansions, "time": spent}


def learn(planner_for, initial: AdaptiveMatrix, tasks, rule: LearningRule, steps: int,
          progress=None) -> LearningRun:
    """Run `steps` learning steps over `tasks`: plan all with the current matrix, update once with all results.

    planner_for(learned) returns an object with plan(start, goal) -> PlanResult using that matrix (with fallback to
    the initial matrix). The best matrix is the one of the step with the fewest unsolved tasks, then the fewest
    total expansions (ties: the earlier step); step 0 is the initial matrix.
    """
    t0 = time.perf_counter()
    learned = LearnedMatrix.fresh(initial, rule)
    curve, matrices = [], []
    for step in range(steps + 1):
        results, entry = plan_task_set(planner_for, tasks, learned)
        entry["step"] = step
        entry["weights_max"] = float(np.max(learned.matrix.weights))
        curve.append(entry)
        matrices.append(learned.matrix)
        if progress is not None:
            progress.update(1)
        if step == steps:
            break
        used = [r for r in results if r.matrix == "adaptive"]
        if not used:
            break  # nothing to learn from: every task failed or fell back to the initial matrix
        try:
            learned = learned.update(results)
        except AAStarError:
            break  # the rule produced an unusable matrix; keep what was measured so far
    best_step = min(range(len(curve)), key=lambda i: (_score(curve[i]), i))
    return LearningRun(rule=rule, best=matrices[best_step], best_step=best_step, curve=tuple(curve),
                       learning_time=time.perf_counter() - t0, final=learned)


#: Rules compared by default (chosen by measurement, see the README): the paper's rule and variants.
DEFAULT_RULES = {
    "paper": LearningRule(increment=1.0, top_k=1),
    "top2": LearningRule(increment=1.0, top_k=2),
    "all_prop": LearningRule(increment=2.0, top_k=None, proportional=True),
    "all_prop_cap": LearningRule(increment=4.0, top_k=None, proportional=True, max_weight=6.0),
    "top3_decay": LearningRule(increment=1.0, top_k=3, decay=0.25, max_weight=8.0),
    "all_unit_cap": LearningRule(increment=1.0, top_k=None, max_weight=5.0),
}


def rule_label(rule: LearningRule) -> str:
    """Return a short description of a rule's parameters."""
    parts = [f"inc={rule.increment:g}", f"top_k={rule.top_k}"]
    if rule.proportional:
        parts.append("proportional")
    if rule.decay:
        parts.append(f"decay={rule.decay:g}")
    if rule.max_weight is not None:
        parts.append(f"max_w={rule.max_weight:g}")
    if rule.min_share:
        parts.append(f"min_share={rule.min_share:g}")
    return ", ".join(parts)


def ratio(a: float, b: float) -> float:
    """Return a / b, or NaN when b is 0."""
    return a / b if b else math.nan
