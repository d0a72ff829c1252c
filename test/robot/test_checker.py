"""Collision checker: limits as obstacles, self-collision with the SRDF pairs, obstacles, margins, motions."""

import re

import numpy as np
import pytest

from aastar_ros.robot.checker import CollisionChecker
from aastar_ros.robot.model import RobotModel, data_path
from aastar_ros.robot.scene import Scene, load_scene


def wall(x=0.9, thickness=0.02):
    return Scene.from_dict({"obstacles": [{"name": "wall", "box": {"size": [thickness, 3.0, 3.0]},
                                           "pose": {"xyz": [x, 0.0, 1.5]}}]})


def test_explanations_name_the_joint_limit_or_the_bodies(r2):
    c = CollisionChecker(r2, load_scene(data_path("config", "scenes", "table.yaml")))
    assert c.explain([0, 0, 0, 0, 0, 0]) is None
    assert c.explain([0, 2.3, 0, 0, 0, 0]) == "joint_2 = 2.300 rad is above its upper limit 2.010 rad"
    assert c.explain([0, 0, 2.8, 0, 0, 0]) == "link_1 collides with link_4"
    assert c.explain([0, 1.0, 0.6, 0, 0, 0]) == "link_4 collides with obstacle 'box_tall'"
    assert not c.is_state_valid(np.array([0, 2.3, 0, 0, 0, 0.0]))
    assert not c.is_state_valid(np.array([0, 0, 2.8, 0, 0, 0.0]))


def test_state_validity_agrees_with_explain_on_random_states(r2, scenes_dir):
    c = CollisionChecker(r2, load_scene(scenes_dir / "shelf.yaml"))
    rng = np.random.default_rng(1)
    qs = rng.uniform(r2.lower - 0.1, r2.upper + 0.1, (300, 6))
    valid = c.states_valid(qs)
    assert 0.2 < valid.mean() < 0.9
    assert all((c.explain(q) is None) == v for q, v in zip(qs, valid))
    assert c.state_checks == 300


def test_adjacent_links_do_not_count_but_a_robot_without_srdf_collides_with_itself():
    bare = CollisionChecker(RobotModel.manutec_r2(srdf=False))
    assert bare.explain(np.zeros(6)) == "base_link collides with link_1"
    assert CollisionChecker(RobotModel.manutec_r2()).explain(np.zeros(6)) is None


def test_margin_makes_near_states_invalid_and_says_how_near(r2):
    q = np.array([0, 0.5, 0, 0, 0, 0.0])   # tool about 0.04 m in front of a wall at x = 0.95
    tool_x = r2.frame_position(q, "load_point")[0] + 0.025 * np.cos(0.5)
    scene = wall(x=tool_x + 0.04 + 0.01)
    assert CollisionChecker(r2, scene).is_state_valid(q)
    near = CollisionChecker(r2, scene, margin=0.1)
    assert not near.is_state_valid(q)
    assert re.fullmatch(r"link_\d is 0\.0\d\d m from obstacle 'wall', inside the 0\.100 m safety margin",
                        near.explain(q))


def test_motion_through_a_thin_wall_is_invalid_at_any_step(r2):
    plate = Scene.from_dict({"obstacles": [{"name": "plate", "box": {"size": [0.6, 0.01, 0.6]},
                                            "pose": {"xyz": [1.2, 0.0, 1.3]}}]})
    c = CollisionChecker(r2, plate, resolution=0.05)
    front, back = np.array([-0.2, 0.9, 0, 0, 0, 0.0]), np.array([0.2, 0.9, 0, 0, 0, 0.0])
    assert c.is_state_valid(front) and c.is_state_valid(back)
    assert not c.is_motion_valid(front, back)
    assert c.motion_checks == 1
    # Without the displacement bound, one long joint step skips the 1 cm wall between two samples.
    coarse = CollisionChecker(r2, plate, resolution=1.0, max_displacement=None)
    assert coarse.is_motion_valid(front, back)


def test_interior_samples_respect_both_step_bounds(r2):
    c = CollisionChecker(r2, resolution=0.05, max_displacement=0.02)
    q0, q1 = np.zeros(6), np.array([0.0, 0.3, 0.0, 0.0, 0.0, 0.0])
    pts = c.interior_samples(q0, q1)
    ordered = np.vstack([q0, pts[np.argsort(pts[:, 1])], q1])
    assert np.max(np.abs(np.diff(ordered, axis=0))) <= 0.05 + 1e-12
    assert np.max(np.abs(np.diff(ordered, axis=0)) @ c.levers) <= 0.02 + 1e-12
    # The midpoint comes first (coarse-to-fine order finds collisions early).
    assert abs(pts[0][1] - 0.15) <= 0.01
    assert len(c.interior_samples(q0, np.full(6, 0.001))) == 0


def test_with_scene_builds_a_new_consistent_checker(r2, scenes_dir):
    c = CollisionChecker(r2, margin=0.02, resolution=0.04)
    q = np.array([0, 1.0, 0.6, 0, 0, 0.0])
    assert c.is_state_valid(q)
    t = c.with_scene(load_scene(scenes_dir / "table.yaml"))
    assert (t.margin, t.resolution, t.robot) == (0.02, 0.04, r2)
    assert not t.is_state_valid(q) and c.is_state_valid(q)
    assert t.state_checks == 1 and c.state_checks == 2


def test_bad_settings_are_refused(r2):
    with pytest.raises(ValueError, match="margin"):
        CollisionChecker(r2, margin=-0.1)
    with pytest.raises(ValueError, match="resolution"):
        CollisionChecker(r2, resolution=0)


@pytest.mark.parametrize("name", ["ur5", "panda"])
def test_example_robot_checkers_are_consistent(name):
    robot = RobotModel.example_robot(name)
    c = CollisionChecker(robot, wall(x=0.5))
    rng = np.random.default_rng(2)
    qs = rng.uniform(robot.lower, robot.upper, (100, robot.dof))
    valid = c.states_valid(qs)
    assert 0 < valid.sum() < 100
    assert all((c.explain(q) is None) == v for q, v in zip(qs, valid))


def test_broad_phase_answers_like_every_pair_at_the_margins(r2, scenes_dir):
    # States just outside contact, where only the margins decide: the broad phase (is_state_valid) must give
    # the answer of the narrow phase on every pair (explain), for obstacle and self-collision margins alike.
    scene = load_scene(scenes_dir / "shelf.yaml")
    touching = CollisionChecker(r2, scene)
    c = CollisionChecker(r2, scene, margin=0.011, self_margin=0.006)
    rng = np.random.default_rng(3)
    near = []
    while len(near) < 150:
        a, b = rng.uniform(r2.lower, r2.upper, (2, 6))
        if not touching.is_state_valid(a) or touching.is_state_valid(b):
            continue
        ts = np.linspace(0.0, 1.0, 400)
        first_bad = next(t for t in ts if not touching.is_state_valid(a + t * (b - a)))
        near.append(a + (first_bad - ts[1]) * (b - a))   # the last contact-free state before contact
    valid = c.states_valid(np.array(near))
    assert all((c.explain(q) is None) == v for q, v in zip(near, valid))
    margin_only = [why for q, why in zip(near, map(c.explain, near)) if why and "safety margin" in why]
    assert len(margin_only) > 20 and any("obstacle" not in why for why in margin_only)
