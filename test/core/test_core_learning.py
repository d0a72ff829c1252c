"""The learning rule step by step, pruning under a seed, the best matrix, and the fallback.

Unit rows (AdaptiveMatrix.unit, the paper's A_0 order): 0 = -x, 1 = +x, 2 = -y, 3 = +y.
"""


import numpy as np
import pytest

from aastar_ros.core import (CONNECT, AdaptiveMatrix, BudgetExceededError, LearnedMatrix, LearningRule, MatrixError,
                             PlanResult, SearchExhaustedError, SearchOptions, contributions, plan,
                             plan_learned)
from aastar_ros.core.lattice import Lattice
from core_support import GridWorld, check_path, positively_spans

MX, PX, MY, PY = 0, 1, 2, 3
UNIT = AdaptiveMatrix.unit([1.0, 1.0])


def result(rows, matrix="adaptive", path_points=None, expansions=10, cost=1.0):
    """A PlanResult carrying the given rows (the learning rule reads rows, scores and `matrix`)."""
    n = len(rows) + 1
    return PlanResult(path=np.zeros((n, 2)), rows=tuple(rows), cost=cost, epsilon=1.0,
                      path_points=n if path_points is None else path_points, reference_points=n,
                      expansions=expansions, state_checks=n, motion_checks=n, time=0.0, matrix=matrix)


def weights_after(rule, *results):
    return LearnedMatrix.fresh(UNIT, rule).update(list(results)).matrix.weights


def test_fresh_state():
    weighted = UNIT.with_weights(np.full((4, 3), 2.0))
    lm = LearnedMatrix.fresh(weighted)
    assert np.all(lm.matrix.weights == 1.0) and lm.initial == UNIT and lm.best == UNIT
    assert lm.step == 0 and lm.history == () and lm.names == ("x0", "x1")


def test_the_initial_matrix_of_unit_weights_is_the_matrix_itself():
    """initial() resets the weights; a matrix whose weights are all 1.0 is its own initial matrix (immutable, so
    the planner's start builds nothing for it)."""
    weighted = UNIT.with_weights(np.full((4, 3), 2.0))
    assert UNIT.initial() is UNIT and weighted.initial() == UNIT and weighted.initial() is not weighted
    assert np.all(weighted.initial().weights == 1.0) and np.all(weighted.weights == 2.0)


def test_contributions_count_rows_not_the_connect_step():
    uses, shares = contributions([result([PX, PX, PY, CONNECT])], 4)
    assert uses.tolist() == [0, 2, 0, 1]
    assert np.allclose(shares, [0, 2 / 3, 0, 1 / 3])


def test_top_k_one_rewards_the_largest_share():
    """rows +x +x +y (+connect): +x has share 2/3, +y 1/3; top_k 1 -> +x gains 1 on every entry."""
    w = weights_after(LearningRule(), result([PX, PX, PY, CONNECT]))
    assert w.tolist() == [[1, 1, 1], [2, 2, 2], [1, 1, 1], [1, 1, 1]]


def test_top_k_none_rewards_every_used_row():
    w = weights_after(LearningRule(top_k=None), result([PX, PX, PY, CONNECT]))
    assert w.tolist() == [[1, 1, 1], [2, 2, 2], [1, 1, 1], [2, 2, 2]]


def test_min_share_excludes_small_contributions():
    w = weights_after(LearningRule(top_k=None, min_share=0.5), result([PX, PX, PY]))
    assert w.tolist() == [[1, 1, 1], [2, 2, 2], [1, 1, 1], [1, 1, 1]]


def test_proportional_increment():
    """increment 3 * share: +x 1 + 3 * 2/3 = 3, +y 1 + 3 * 1/3 = 2."""
    w = weights_after(LearningRule(top_k=None, proportional=True, increment=3.0), result([PX, PX, PY]))
    assert np.allclose(w, [[1, 1, 1], [3, 3, 3], [1, 1, 1], [2, 2, 2]])


def test_max_weight_caps_the_reward():
    w = weights_after(LearningRule(increment=5.0, max_weight=2.5), result([PX]))
    assert w.tolist() == [[1, 1, 1], [2.5, 2.5, 2.5], [1, 1, 1], [1, 1, 1]]


def test_decay_of_unused_rows():
    """+x rewarded (2), +y used but not rewarded (1), -x and -y unused (1 - 0.25)."""
    w = weights_after(LearningRule(decay=0.25), result([PX, PX, PY]))
    assert w.tolist() == [[0.75] * 3, [2, 2, 2], [0.75] * 3, [1, 1, 1]]


def test_decay_never_reaches_zero():
    w = weights_after(LearningRule(decay=5.0), result([PX]))
    assert np.all(w > 0) and w[MX].tolist() == [1e-3] * 3


def test_ties_go_to_the_lower_row_index():
    w = weights_after(LearningRule(), result([PY, PX]))
    assert w[PX].tolist() == [2, 2, 2] and w[PY].tolist() == [1, 1, 1]


def test_task_set_shares_are_averaged():
    """Task A +x +x +x +y (shares 3/4, 1/4); task B +y +y (0, 1): mean +x 3/8 < +y 5/8 -> +y rewarded."""
    lm = LearnedMatrix.fresh(UNIT).update([result([PX, PX, PX, PY]), result([PY, PY])])
    assert lm.matrix.weights[PY].tolist() == [2, 2, 2] and lm.matrix.weights[PX].tolist() == [1, 1, 1]
    entry = lm.history[-1]
    assert entry["tasks"] == 2 and entry["rewarded"] == [PY] and entry["path_points"] == [5, 3]
    assert entry["score"] == 8.0


def test_history_entry_fields():
    lm = LearnedMatrix.fresh(UNIT).update(result([PX, PX, CONNECT], expansions=42, cost=2.5))
    assert lm.step == 1 and len(lm.history) == 1
    entry = lm.history[0]
    assert entry == {"step": 1, "tasks": 1, "failed": 0, "score": 4.0, "path_points": [4], "expansions": [42],
                     "cost": [2.5], "matrix_used": ["adaptive"], "rewarded": [PX], "pruned": []}
    assert LearnedMatrix.fresh(UNIT, LearningRule(keep_best_by="expansions")).update(
        result([PX], expansions=42)).history[0]["score"] == 42.0


def test_fallback_results_are_recorded_but_do_not_reward():
    keep = LearningRule(on_fallback="keep")
    lm = LearnedMatrix.fresh(UNIT, keep).update(result([PX, PX], matrix="initial"))
    assert np.all(lm.matrix.weights == 1.0)
    assert lm.step == 1 and lm.history[0]["matrix_used"] == ["initial"] and lm.history[0]["rewarded"] == []
    assert lm.history[0]["failed"] == 1
    mixed = LearnedMatrix.fresh(UNIT, keep).update([result([PY, PY, PY], matrix="initial"),
                                                     result([PX, PY, PX])])
    assert mixed.history[0]["rewarded"] == [PX]
    assert mixed.history[0]["matrix_used"] == ["initial", "adaptive"]


def test_a_fallback_rolls_back_to_the_best_matrix_by_default():
    """Step 1 rewards +x (best so far is A_0 with 10 points); a fallback at step 2 rolls back to A_0."""
    lm1 = LearnedMatrix.fresh(UNIT).update(result([PX], path_points=10))
    assert lm1.matrix != UNIT
    lm2 = lm1.update([result([PX], path_points=4, matrix="initial"), result([PX], path_points=3)])
    assert lm2.matrix == UNIT and lm2.history[-1]["rewarded"] == [] and lm2.history[-1]["rolled_back_to"] == 0
    # With the best equal to the current matrix, the rollback goes to the initial matrix.
    lm3 = lm2.update(result([PX], path_points=2), failures=1)
    assert lm3.matrix == UNIT and lm3.history[-1]["failed"] == 1


def test_unsolved_tasks_count_against_the_best_matrix():
    """A step that solves fewer tasks never becomes the best, whatever its score."""
    lm1 = LearnedMatrix.fresh(UNIT, LearningRule(on_fallback="keep")).update(result([PX], path_points=10))
    lm2 = lm1.update(result([PX], path_points=1), failures=1)
    assert lm2.best == UNIT and lm2.best_step == 0 and lm2.best_failed == 0


def test_best_matrix_kept_and_rollback():
    """Scores (path points) 10, 5, 8: the matrix of step 1 (score 5) is the best; rollback restores it."""
    lm0 = LearnedMatrix.fresh(UNIT)
    lm1 = lm0.update(result([PX], path_points=10))
    assert lm1.best == lm0.matrix and lm1.best_step == 0 and lm1.best_score == 10
    lm2 = lm1.update(result([PX], path_points=5))
    lm3 = lm2.update(result([PY], path_points=8))
    assert lm3.best == lm1.matrix and lm3.best_step == 1 and lm3.best_score == 5
    assert lm3.matrix != lm1.matrix
    back = lm3.rollback()
    assert back.matrix == lm1.matrix and back.step == lm3.step and back.history == lm3.history
    # a step whose plans needed the fallback never becomes the best
    lm4 = lm3.update([result([PX], path_points=1, matrix="initial")])
    assert lm4.best == lm1.matrix and lm4.best_step == 1
    assert lm4.reset().matrix == UNIT and lm4.reset().step == 0


def corridor_world():
    """One row of cells y = 0, x = 0 .. 20."""
    return GridWorld((0, 0), (20, 0))


def learn_long_plus_x():
    """Two real plans along the corridor reward +x twice: +x steps become 3 long (cost 3)."""
    w = corridor_world()
    lm = LearnedMatrix.fresh(UNIT)
    first = plan(lm.matrix, (0, 0), (6, 0), w.is_state_valid, w.is_motion_valid)
    assert first.rows == (PX,) * 6
    lm = lm.update(first)
    second = plan(lm.matrix, (0, 0), (6, 0), w.is_state_valid, w.is_motion_valid)
    assert second.rows == (PX,) * 3 and second.path_points == 4
    lm = lm.update(second)
    assert lm.matrix.weights[PX].tolist() == [3, 3, 3]
    assert lm.history[0]["path_points"] == [7] and lm.history[1]["path_points"] == [4]
    assert lm.best_step == 1 and lm.best_score == 4
    return lm


def test_plan_learned_answers_with_the_initial_matrix_through_a_one_cell_passage():
    """+x steps of 3 overshoot the box; the connects from (0, 0) and (0, 1) cross the wall:

        y=2   . . .
        y=1   . # .        learned matrix: exhausted;  initial matrix: 6 unit steps over the top
        y=0   S # G
              0 1 2
    """
    lm = learn_long_plus_x()
    w = GridWorld((0, 0), (2, 2), blocked=[(1, 0), (1, 1)])
    with pytest.raises(SearchExhaustedError) as info:
        plan(lm.matrix, (0, 0), (2, 0), w.is_state_valid, w.is_motion_valid)
    attempt = info.value.stats
    res = plan_learned(lm, (0, 0), (2, 0), w.is_state_valid, w.is_motion_valid)
    assert res.matrix == "initial"
    assert res.rows == (PY, PY, PX, PX, MY, MY) and res.cost == 6.0
    check_path(res, UNIT, (0, 0), (2, 0), w.cell_free, w.is_motion_valid)
    assert res.extra["portfolio"]["adaptive"] == {"expansions": attempt["expansions"], "outcome": "exhausted"}
    alone = plan(UNIT, (0, 0), (2, 0), w.is_state_valid, w.is_motion_valid)
    assert res.extra["portfolio"]["initial"] == {"expansions": alone.expansions, "outcome": "answered"}
    assert res.expansions == alone.expansions + attempt["expansions"]
    # The next update records that the learned matrix could not find a path, rewards nothing and rolls back.
    after = lm.update(res)
    assert after.history[-1]["matrix_used"] == ["initial"] and after.history[-1]["rewarded"] == []
    assert after.history[-1]["failed"] == 1
    assert after.matrix == lm.best  # the default rule rolls back to the best matrix
    # A plain AdaptiveMatrix takes turns with its own rows at weights 1.
    res2 = plan_learned(lm.matrix, (0, 0), (2, 0), w.is_state_valid, w.is_motion_valid)
    assert res2.matrix == "initial" and res2.cost == 6.0


def test_plan_learned_keeps_the_adaptive_result_when_it_is_first():
    lm = learn_long_plus_x()
    w = corridor_world()
    res = plan_learned(lm, (0, 0), (9, 0), w.is_state_valid, w.is_motion_valid)
    assert res.matrix == "adaptive" and res.rows == (PX, PX, PX) and res.cost == 9.0
    assert res.extra["portfolio"]["adaptive"]["outcome"] == "answered"


def test_plan_learned_raises_when_the_initial_matrix_fails_too():
    lm = learn_long_plus_x()
    w = GridWorld((0, 0), (2, 2), blocked=[(1, 0), (1, 1), (1, 2)])
    with pytest.raises(SearchExhaustedError) as info:
        plan_learned(lm, (0, 0), (2, 0), w.is_state_valid, w.is_motion_valid)
    assert info.value.portfolio["adaptive"]["outcome"] == info.value.portfolio["initial"]["outcome"] == "exhausted"
    with pytest.raises(SearchExhaustedError):
        plan_learned(LearnedMatrix.fresh(UNIT), (0, 0), (2, 0), w.is_state_valid, w.is_motion_valid)


PRUNE = dict(decay=0.3, prune_threshold=0.5, top_k=1)


def pruning_run(seed, steps=6):
    """Learn in free space towards (5, 3) with decay and pruning; return the matrices of every step."""
    w = GridWorld((-10, -10), (10, 10))
    lm = LearnedMatrix.fresh(UNIT, LearningRule(seed=seed, **PRUNE))
    matrices = []
    for _ in range(steps):
        res = plan(lm.matrix, (0, 0), (5, 3), w.is_state_valid, w.is_motion_valid)
        lm = lm.update(res)
        matrices.append(lm.matrix)
        assert positively_spans(lm.matrix.moves)
        Lattice(lm.matrix.moves, lm.matrix.costs, 1e-6)
    return lm, matrices


def test_pruning_is_deterministic_under_a_seed():
    lm_a, run_a = pruning_run(seed=3)
    lm_b, run_b = pruning_run(seed=3)
    lm_c, run_c = pruning_run(seed=4)
    pruned = [e["pruned"] for e in lm_a.history]
    assert any(pruned), "the run must prune at least one row"
    assert pruned == [e["pruned"] for e in lm_b.history]
    assert run_a == run_b
    assert run_a != run_c
    first = next(i for i, p in enumerate(pruned) if p)
    row = pruned[first][0]
    m_a, m_c = run_a[first], run_c[first]
    assert not np.array_equal(m_a.base_moves[row], m_c.base_moves[row])
    assert m_a.weights[row].tolist() == [1.0, 1.0, 1.0]
    assert not np.array_equal(m_a.base_moves[row], UNIT.base_moves[row])


def test_pruning_replaces_only_rows_below_the_threshold():
    """Rows -x and -y are unused: 1 - 0.6 = 0.4 < 0.5 -> replaced; +x rewarded, +y kept."""
    lm = LearnedMatrix.fresh(UNIT, LearningRule(decay=0.6, prune_threshold=0.5, seed=1))
    new = lm.update(result([PX, PX, PY]))
    assert new.history[0]["pruned"] == [MX, MY]
    assert np.array_equal(new.matrix.base_moves[[PX, PY]], UNIT.base_moves[[PX, PY]])
    assert new.matrix.weights[PX].tolist() == [2, 2, 2] and new.matrix.weights[PY].tolist() == [1, 1, 1]
    assert new.matrix.weights[MX].tolist() == [1, 1, 1]
    assert positively_spans(new.matrix.moves)
    assert np.all(new.matrix.base_costs > 0)


def test_pruning_keeps_a_positive_span_with_per_entry_weights():
    """A matrix with different weights per entry (for example loaded from a file): after reward, decay
    and pruning the rows must still positively span, or the next plan fails."""
    failures = []
    for seed in range(40):
        rng = np.random.default_rng(seed)
        m = int(rng.integers(3, 6))
        matrix = AdaptiveMatrix(np.round(rng.uniform(-1, 1, (m, 2)), 3), np.round(rng.uniform(0.5, 2, m), 3),
                                np.round(rng.uniform(0.2, 3, (m, 3)), 3))
        if not positively_spans(matrix.moves):
            continue
        rule = LearningRule(increment=2.0, top_k=None, decay=0.1, prune_threshold=0.6, seed=seed)
        lm = LearnedMatrix(initial=matrix.initial(), matrix=matrix, rule=rule, best=matrix)
        new = lm.update(result([0]))
        try:
            Lattice(new.matrix.moves, new.matrix.costs, 1e-6)
        except MatrixError as exc:
            failures.append((seed, new.history[0]["pruned"], str(exc)[:60]))
    assert not failures


def test_the_portfolio_answers_with_the_initial_matrix_while_the_learned_one_still_runs():
    """Motions longer than 1 are refused, so a learned +x row 7 long is useless and the goal (3, 0) is out of
    reach in an unbounded world: that search never runs dry. In turns of 5 expansions the unit matrix answers
    after its first turn; an update with that result is neutral (no reward, no rollback)."""
    free = lambda q: True  # noqa: E731
    short = lambda a, b: float(np.linalg.norm(np.asarray(b) - a)) <= 1.0 + 1e-9  # noqa: E731
    weights = np.ones((4, 3))
    weights[PX] = 7.0
    learned = UNIT.with_weights(weights)
    with pytest.raises(BudgetExceededError):
        plan(learned, (0, 0), (3, 0), free, short, SearchOptions(max_expansions=10))
    alone = plan(UNIT, (0, 0), (3, 0), free, short)
    res = plan_learned(learned, (0, 0), (3, 0), free, short, SearchOptions(max_expansions=20), slice_expansions=5)
    assert res.matrix == "initial" and res.cost == alone.cost == 3.0
    assert res.extra["portfolio"] == {"adaptive": {"expansions": 5, "outcome": "running"},
                                      "initial": {"expansions": alone.expansions, "outcome": "answered"}}
    assert res.expansions == 5 + alone.expansions
    lm = LearnedMatrix(initial=UNIT, matrix=learned, best=learned)
    after = lm.update(res)
    assert after.history[-1]["failed"] == 0 and after.history[-1]["rewarded"] == []
    assert after.matrix == learned
    # One budget for both: 4 expansions are not enough for either.
    with pytest.raises(BudgetExceededError) as info:
        plan_learned(learned, (0, 0), (3, 0), free, short, SearchOptions(max_expansions=4), slice_expansions=2)
    assert info.value.stats["expansions"] == 4
