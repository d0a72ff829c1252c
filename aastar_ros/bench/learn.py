"""The learning rules the benchmark compares; the learning runs themselves are core.task_set_learning's."""

from ..core.task_set_learning import DEFAULT_RULES, LearningRun, learn, plan_task_set, rule_label

#: Rules `aastar bench` compares by default (its report names the rule it chose).
BENCH_RULES = ("all_inc2_cap10", "paper")

__all__ = ["BENCH_RULES", "DEFAULT_RULES", "LearningRun", "learn", "plan_task_set", "rule_label"]
