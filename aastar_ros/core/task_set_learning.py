"""Learning over a task set: steps of LearnedMatrix.update, each over the plans of every task, keeping the best.

Needs no robot: a planner is anything with plan(start, goal) -> PlanResult, and a task anything with start and
goal. `aastar learn` (robot/cli_learn.py) and `aastar bench` (bench/run.py) both learn through `learn` and
`plan_task_set`, with the rule presets of DEFAULT_RULES.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from .errors import AAStarError, BudgetExceededError, SearchExhaustedError
from .learning import LearnedMatrix, LearningRule, adaptive_failed
from .matrix import AdaptiveMatrix
from .search import PlanResult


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


def plan_task_set(planner_for, tasks, learned) -> tuple[list[PlanResult], dict]:
    """Plan every task with the current matrix of `learned`; return the results that solved and a curve entry.

    The entry: "solved", "tasks", "expansions" (sum; an unsolved task counts with the expansions it spent),
    "time" (s), "fallback" (tasks only the initial matrix could solve: the learned one exhausted its search),
    "failed" (unsolved + fallback, the
    count LearnedMatrix.update judges a matrix by) and "score" (expansions of the solved tasks).
    """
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
    fallback = sum(1 for r in results if adaptive_failed(r))
    return results, {"solved": solved, "tasks": len(tasks), "expansions": expansions, "time": spent,
                     "fallback": fallback, "failed": len(tasks) - solved + fallback,
                     "score": int(sum(r.expansions for r in results))}


def learn(planner_for, initial: AdaptiveMatrix, tasks, rule: LearningRule, steps: int,
          progress=None) -> LearningRun:
    """Run `steps` learning steps over `tasks`: plan all with the current matrix, update once with all results.

    planner_for(learned) returns an object with plan(start, goal) -> PlanResult using that matrix (with fallback to
    the initial matrix). Every step, the last one included, goes to LearnedMatrix.update with the unsolved tasks as
    `failures`, so the core picks the best matrix: fewest failed tasks (unsolved or solved only by the fallback),
    then the smallest score of rule.keep_best_by (ties: the earlier step); step 0 is the initial matrix.
    """
    t0 = time.perf_counter()
    learned = LearnedMatrix.fresh(initial, rule)
    curve = []
    for step in range(steps + 1):
        planned = learned.matrix
        results, entry = plan_task_set(planner_for, tasks, learned)
        entry["step"] = step
        entry["weights_max"] = float(np.max(planned.weights))
        curve.append(entry)
        if progress is not None:
            progress.update(1)
        try:
            learned = learned.update(results, failures=entry["tasks"] - entry["solved"])
        except AAStarError:
            break  # the rule produced an unusable matrix; keep what was measured so far
        entry["rewarded"] = list(learned.history[-1].get("rewarded", []))
        entry["rolled_back"] = learned.history[-1].get("rolled_back_to")
    best = learned.best if learned.best is not None else learned.initial
    return LearningRun(rule=rule, best=best, best_step=int(learned.best_step), curve=tuple(curve),
                       learning_time=time.perf_counter() - t0, final=learned)


#: Rule presets by name: the paper's rule and the variants compared on the training sets. all_inc2_cap10 is the
#: default of `aastar learn` and of the node; how it was chosen: docs/tuning.md#learning-rule.
DEFAULT_RULES = {
    "paper": LearningRule(increment=1.0, top_k=1),
    "top2": LearningRule(increment=1.0, top_k=2),
    "all_prop": LearningRule(increment=2.0, top_k=None, proportional=True),
    "all_prop_cap": LearningRule(increment=4.0, top_k=None, proportional=True, max_weight=6.0),
    "top3_decay": LearningRule(increment=1.0, top_k=3, decay=0.25, max_weight=8.0),
    "all_unit_cap": LearningRule(increment=1.0, top_k=None, max_weight=5.0),
    "all_unit_cap8": LearningRule(increment=1.0, top_k=None, max_weight=8.0),
    "all_inc2_cap10": LearningRule(increment=2.0, top_k=None, max_weight=10.0),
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
    if rule.on_fallback != "rollback":
        parts.append(f"on_fallback={rule.on_fallback}")
    return ", ".join(parts)
