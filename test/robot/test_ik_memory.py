"""The IK memory of pose goals asked again (pipeline/ik_memory.py) and the pipeline answering from it.

Real Pinocchio IK and real Coal checks: a remembered solution is reused only after it passed the request's own
checks again, a pose asked after an obstacle was put where a remembered solution lies never gets that solution,
the memory stays within its capacity, and concurrent requests share it safely.
"""

from __future__ import annotations

import threading

import numpy as np
import pinocchio as pin
import pytest

from aastar_ros.pipeline import codes
from aastar_ros.pipeline.ik_memory import IKMemory
from aastar_ros.pipeline.requests import PlanRequest, PoseTarget
from aastar_ros.robot.ik import IKOptions, IKSolver, pose_error
from aastar_ros.robot.scene import Obstacle, Scene

from pipeline_harness import make_pipeline

TOOL = "load_point"
GOAL = np.array([0.6, 0.5, 1.0, 0.0, 0.8, 0.0])
OPTIONS = IKOptions()


def _rng():
    return np.random.default_rng(0)


def _ask(memory, r2, target, explain=lambda q: None, world="w", seeds=(), options=OPTIONS):
    return memory.solve(IKSolver(r2, TOOL), target, list(seeds), options, explain=explain, scene=world,
                        rng_factory=_rng)


def _same(a, b):
    return len(a.solutions) == len(b.solutions) and all(
        np.array_equal(x.q, y.q) for x, y in zip(a.solutions, b.solutions))


def test_a_pose_asked_again_gets_the_remembered_solutions_checked_without_random_seeds(r2):
    memory = IKMemory()
    target = r2.frame_placement(GOAL, TOOL)
    first = _ask(memory, r2, target)
    assert first.how == "solved" and len(first.result.solutions) >= 2
    assert first.result.attempts == OPTIONS.random_seeds        # every random seed ran
    again = _ask(memory, r2, target)
    assert again.how == "remembered" and _same(first.result, again.result)
    # Only the remembered solutions were tried (each within the tolerance already: no step taken).
    assert again.result.attempts == len(first.result.solutions) == again.checked == again.still_valid
    assert all(s.seed.startswith("remembered solution") for s in again.result.solutions)
    # A pose a few micrometres away (within a tenth of the tolerance) is the same goal; each answer is within the
    # request's tolerance of the pose asked now.
    near = pin.SE3(target.rotation, target.translation + np.array([5e-5, 0.0, 0.0]))
    close = _ask(memory, r2, near)
    assert close.how == "remembered"
    for s in close.result.solutions:
        distance, angle = pose_error(r2.frame_placement(s.q, TOOL), near)
        assert distance <= OPTIONS.position_tolerance and angle <= OPTIONS.orientation_tolerance
        assert np.all(s.q >= r2.lower) and np.all(s.q <= r2.upper)
    # Further than that: another goal, solved in full. Other tolerances: another goal too.
    far = pin.SE3(target.rotation, target.translation + np.array([0.01, 0.0, 0.0]))
    assert _ask(memory, r2, far).how == "solved"
    assert _ask(memory, r2, target, options=IKOptions(position_tolerance=2e-3)).how == "solved"
    assert (memory.hits, memory.misses) == (2, 3)


def test_a_remembered_solution_refused_now_is_never_returned(r2):
    memory = IKMemory()
    target = r2.frame_placement(GOAL, TOOL)
    first = _ask(memory, r2, target)
    refused = first.result.solutions[0].q

    def explain(q):
        return "link_3 collides with obstacle 'post'" if np.max(np.abs(q - refused)) < 0.05 else None

    again = _ask(memory, r2, target, explain=explain)
    assert again.how == "refreshed" and again.checked == len(first.result.solutions)
    assert again.still_valid == again.checked - 1
    assert again.result.solutions, "the other branches are still valid"
    assert all(np.max(np.abs(s.q - refused)) >= 0.05 for s in again.result.solutions)
    # Nothing valid at all: no solution, and the entry is asked again (re-checked) next time, never trusted.
    none = _ask(memory, r2, target, explain=lambda q: "link_6 collides with obstacle 'plate'")
    assert none.result.solutions == () and none.how == "refreshed" and none.still_valid == 0


def test_another_world_reuses_only_what_a_full_solve_could_not_extend(r2):
    """An answer whose solve refused some attempts may grow in another world: there it is solved again."""
    memory = IKMemory()
    target = r2.frame_placement(GOAL, TOOL)
    def elbow_down_refused(q):
        return "link_3 collides with obstacle 'post'" if q[2] < 0 else None

    first = _ask(memory, r2, target, explain=elbow_down_refused, world="post")
    assert first.result.invalid > 0 and first.result.solutions
    assert _ask(memory, r2, target, explain=elbow_down_refused, world="post").how == "remembered"
    # The post is gone (another world): the refused branch may be valid now, so a full solve runs.
    freed = _ask(memory, r2, target, world="no post")
    assert freed.how == "refreshed" and len(freed.result.solutions) > len(first.result.solutions)
    # That solve refused nothing: its answer is reused in any world where every solution passes the check.
    assert freed.result.invalid == 0
    assert _ask(memory, r2, target, world="a third world").how == "remembered"


def test_the_memory_is_bounded_least_recently_used_first(r2):
    memory = IKMemory(capacity=3)
    poses = [r2.frame_placement(GOAL + np.array([0.1 * k, 0, 0, 0, 0, 0]), TOOL) for k in range(5)]
    for pose in poses:
        _ask(memory, r2, pose, options=IKOptions(random_seeds=2))
    assert len(memory) == 3
    assert _ask(memory, r2, poses[4], options=IKOptions(random_seeds=2)).how == "remembered"
    assert _ask(memory, r2, poses[0], options=IKOptions(random_seeds=2)).how == "solved"   # evicted
    assert len(memory) == 3
    with pytest.raises(ValueError, match="capacity"):
        IKMemory(capacity=-1)
    off = IKMemory(capacity=0)
    _ask(off, r2, poses[0], options=IKOptions(random_seeds=2))
    assert len(off) == 0 and _ask(off, r2, poses[0], options=IKOptions(random_seeds=2)).how == "solved"


def test_concurrent_requests_share_the_memory(r2):
    memory = IKMemory(capacity=4)
    poses = [r2.frame_placement(GOAL + np.array([0.05 * k, 0, 0, 0, 0, 0]), TOOL) for k in range(6)]
    errors = []

    def worker(offset):
        try:
            for k in range(12):
                pose = poses[(k + offset) % len(poses)]
                recall = _ask(memory, r2, pose, options=IKOptions(random_seeds=2))
                for s in recall.result.solutions:
                    distance, _ = pose_error(r2.frame_placement(s.q, TOOL), pose)
                    assert distance <= 1e-3
        except Exception as exc:  # noqa: BLE001 - reported below
            errors.append(exc)

    threads = [threading.Thread(target=worker, args=(k,)) for k in range(4)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert not errors, errors
    assert len(memory) <= 4 and memory.hits + memory.refreshes + memory.misses == 48


# -- the pipeline: a pose asked again after an obstacle was added where the remembered solution lies ---------------


def _pipeline(robot):
    return make_pipeline(robot)


def test_the_pipeline_never_answers_with_a_remembered_solution_now_in_collision(r2):
    pipeline = _pipeline(r2)
    start = np.array([-1.0, 0.2, 1.5, 0.5, 0.5, 0.5])
    target = r2.frame_placement(GOAL, TOOL)
    request = PlanRequest(start=start, pose_goals=(PoseTarget(target, TOOL),), timeout=10.0)
    first = pipeline.serve(lambda: request)
    assert first.code == codes.SUCCESS, first.message
    again = pipeline.serve(lambda: request)
    assert again.code == codes.SUCCESS and pipeline.ik_answers.hits == 1
    np.testing.assert_array_equal(again.goal, first.goal)      # the same goals: the same path and motion time
    assert again.ik_solutions == first.ik_solutions and again.trajectory.duration == first.trajectory.duration

    # A small obstacle on the forearm of the answered solution (midway from link_4's origin to link_5's): that
    # solution collides now; the other branch does not.
    forearm = (r2.frame_placement(first.goal, "link_4").translation +
               r2.frame_placement(first.goal, "link_5").translation) / 2
    post = Obstacle("post", "sphere", (0.06,), tuple(float(v) for v in forearm), (0.0, 0.0, 0.0))
    pipeline.world.update(lambda scene: Scene(obstacles=scene.obstacles + (post,), attached=scene.attached))
    _, checker = pipeline.world.checker()
    assert checker.explain(first.goal) is not None
    third = pipeline.serve(lambda: request)
    assert third.code == codes.SUCCESS, third.message
    assert np.max(np.abs(third.goal - first.goal)) >= 0.1
    assert checker.explain(third.goal) is None
    distance, angle = pose_error(r2.frame_placement(third.goal, TOOL), target)
    assert distance <= 1e-3 and angle <= 1e-2
    assert pipeline.ik_answers.refreshes == 1

    # The tool's own place blocked: every solution collides, NO_IK_SOLUTION (never the remembered answer).
    block = Obstacle("block", "sphere", (0.06,), tuple(float(v) for v in target.translation), (0.0, 0.0, 0.0))
    pipeline.world.update(lambda scene: Scene(obstacles=scene.obstacles + (block,), attached=scene.attached))
    fourth = pipeline.serve(lambda: request)
    assert fourth.code == codes.NO_IK_SOLUTION, fourth.message
    assert fourth.trajectory is None
