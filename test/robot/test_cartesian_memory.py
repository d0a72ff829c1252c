"""The straight-move memory (pipeline/cartesian_memory.py): a move asked again reuses its path only after the path
passes every check in the request's current world; an obstacle or an attached part on the remembered path makes
it computed afresh; the memory is bounded."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from aastar_ros.pipeline import codes
from aastar_ros.pipeline.cartesian import CartesianRequest, serve_cartesian
from aastar_ros.pipeline.cartesian_memory import CartesianMemory
from aastar_ros.robot.cartesian import CartesianPath
from aastar_ros.robot.model import RobotModel
from aastar_ros.robot.scene import AttachedBody, Obstacle, Scene

from test_cartesian import START, TOOL, _pipeline

OFFSET = np.array([0.0, 0.3, 0.0])


@pytest.fixture(scope="module")
def robot():
    return RobotModel.manutec_r2()


def _move(robot, start=START):
    here = robot.frame_placement(START, TOOL)
    there = pin.SE3(here.rotation, here.translation + OFFSET)
    return here, lambda: CartesianRequest(waypoints=(there,), start=np.array(start, dtype=float), max_step=0.005)


def test_a_repeated_move_returns_the_remembered_path_and_trajectory_checked_again(robot):
    pipeline = _pipeline(robot)
    _, request = _move(robot)
    first = serve_cartesian(pipeline, request)
    assert first.code == codes.SUCCESS and first.fraction == 1.0, first.message
    memory = pipeline.straight_answers
    assert (memory.misses, memory.hits, len(memory)) == (1, 0, 1)
    again = serve_cartesian(pipeline, request)
    assert again.code == codes.SUCCESS and again.fraction == 1.0, again.message
    assert (memory.hits, memory.trajectory_hits) == (1, 1)
    assert np.array_equal(again.states, first.states)
    assert np.array_equal(again.trajectory.positions, first.trajectory.positions)
    assert again.tool_deviation == first.tool_deviation and "remembered" in again.message


def test_a_start_within_the_tolerance_reuses_the_path_from_the_start_asked_now(robot):
    pipeline = _pipeline(robot)
    _, request = _move(robot)
    first = serve_cartesian(pipeline, request)
    near = START + np.array([0.0, 0.0, 0.0, 0.0, 0.0, 5e-7])
    _, near_request = _move(robot, near)
    out = serve_cartesian(pipeline, near_request)
    assert out.code == codes.SUCCESS and out.fraction == 1.0, out.message
    memory = pipeline.straight_answers
    assert memory.hits == 1 and memory.trajectory_hits == 0    # the trajectory timed again from the new start
    assert np.array_equal(out.trajectory.positions[0], near)
    assert np.array_equal(out.states[0], near) and np.array_equal(out.states[1:], first.states[1:])


def test_an_obstacle_on_the_remembered_path_makes_it_computed_afresh(robot):
    pipeline = _pipeline(robot)
    here, request = _move(robot)
    first = serve_cartesian(pipeline, request)
    assert first.fraction == 1.0
    wall = Obstacle("wall", "box", (0.5, 0.02, 0.5), tuple(here.translation + [0.0, 0.13, 0.0]), (0.0, 0.0, 0.0))
    pipeline.world.update(lambda scene: Scene(obstacles=(wall,), attached=scene.attached))
    out = serve_cartesian(pipeline, request)
    assert out.code == codes.SUCCESS, out.message
    assert out.fraction < 1.0 and len(out.states) < len(first.states)
    memory = pipeline.straight_answers
    assert (memory.hits, memory.refreshes) == (0, 1)
    assert "remembered" not in out.message
    # The new answer is what a memory-less pipeline gives in this world.
    fresh = serve_cartesian(_pipeline(robot, Scene(obstacles=(wall,))), request)
    assert np.array_equal(out.states, fresh.states) and out.fraction == fresh.fraction
    # And the wall taken away again: the short path is not reused in the other world (a new one goes further).
    pipeline.world.update(lambda scene: Scene(obstacles=(), attached=scene.attached))
    whole = serve_cartesian(pipeline, request)
    assert whole.fraction == 1.0 and memory.hits == 0


def test_a_part_attached_that_hits_makes_the_remembered_path_computed_afresh(robot):
    here, request = _move(robot)
    # A post 0.2 m beside the middle of the line (world x): clear of the arm, in the way of a part held there.
    side = here.rotation.T @ np.array([0.2, 0.0, 0.0])      # that offset in the tool frame (constant on the line)
    post = Obstacle("post", "box", (0.06, 0.06, 0.06), tuple(here.translation + 0.5 * OFFSET + [0.2, 0.0, 0.0]),
                    (0.0, 0.0, 0.0))
    pipeline = _pipeline(robot, Scene(obstacles=(post,)))
    first = serve_cartesian(pipeline, request)
    assert first.code == codes.SUCCESS and first.fraction == 1.0, first.message
    part = AttachedBody("part", TOOL, (Obstacle("part", "sphere", (0.03,), tuple(side), (0.0, 0.0, 0.0)),))
    pipeline.world.update(lambda scene: Scene(obstacles=scene.obstacles, attached=(part,)))
    out = serve_cartesian(pipeline, request)
    assert out.code == codes.SUCCESS, out.message
    assert out.fraction < 1.0, "the remembered path, through the post with the part, was returned"
    assert pipeline.straight_answers.hits == 0 and "remembered" not in out.message


def test_the_memory_is_bounded_least_recently_used_first(robot):
    memory = CartesianMemory(capacity=3)
    states = np.vstack([START, START + 0.01])
    path = CartesianPath(states, 1.0, 1, [pin.SE3.Identity(), pin.SE3.Identity()])
    waypoints = [pin.SE3(np.eye(3), np.array([0.1 * k, 0.0, 0.5])) for k in range(5)]
    for k in range(3):
        memory.remember(("tool",), START, [waypoints[k]], path, states, None)
    assert memory.lookup(("tool",), START, [waypoints[0]]) is not None     # used: now the most recent
    for k in (3, 4):
        memory.remember(("tool",), START, [waypoints[k]], path, states, None)
    assert len(memory) == 3
    assert memory.lookup(("tool",), START, [waypoints[1]]) is None
    assert memory.lookup(("tool",), START, [waypoints[2]]) is None
    for k in (0, 3, 4):
        assert memory.lookup(("tool",), START, [waypoints[k]]) is not None
    assert memory.lookup(("other",), START, [waypoints[0]]) is None                 # another key
    assert memory.lookup(("tool",), START + 1e-3, [waypoints[0]]) is None           # another start
    with pytest.raises(ValueError, match="capacity"):
        CartesianMemory(capacity=-1)


def test_a_full_memory_finds_a_move_as_the_entry_by_entry_test_does(robot):
    # 40 moves of one key and one start (the memory's pre-filter over starts and first waypoints at work): each
    # found within the tolerances, none beyond them, and moves of two waypoints told apart by the second.
    memory = CartesianMemory(capacity=64)
    states = np.vstack([START, START + 0.01])
    path = CartesianPath(states, 1.0, 1, [pin.SE3.Identity(), pin.SE3.Identity()])
    ends = [pin.SE3(np.eye(3), np.array([0.1, 1e-5 * k, 0.5])) for k in range(40)]
    for end in ends:
        memory.remember(("tool",), START, [end], path, states, None)
    second = pin.SE3(np.eye(3), np.array([0.3, 0.0, 0.5]))
    memory.remember(("tool",), START, [ends[0], second], path, states * 2, None)
    for k in (0, 17, 39):
        near = pin.SE3(np.eye(3), ends[k].translation + [5e-7, 0.0, 0.0])
        found = memory.lookup(("tool",), START + 5e-7, [near])
        assert found is not None and np.array_equal(found.waypoints[0].translation, ends[k].translation)
        assert memory.lookup(("tool",), START, [pin.SE3(np.eye(3), ends[k].translation + [2e-6, 0, 0])]) is None
        assert memory.lookup(("tool",), START + 2e-6, [ends[k]]) is None
    found = memory.lookup(("tool",), START, [ends[0], second])
    assert found is not None and np.array_equal(found.corners, states * 2)
    assert memory.lookup(("tool",), START, [ends[0], pin.SE3(np.eye(3), np.array([0.3, 1e-3, 0.5]))]) is None
