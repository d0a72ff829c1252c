"""Obstacles replaced while a plan runs: the plan keeps the scene it started with, the next plan sees the new one."""

from __future__ import annotations

import threading
import time

import numpy as np
from geometry_msgs.msg import Pose
from shape_msgs.msg import SolidPrimitive

from aastar_interfaces.srv import PlanPath, SetObstacles
from aastar_ros.node.client import call, connect, obstacles_probe_request
from aastar_ros.bench.soak import Clients, NodeChild, plan_request
from aastar_ros.robot.planner import JointSpacePlanner
from aastar_ros.robot.scene import Obstacle, Scene
from rel_helpers import Oracle

R = PlanPath.Response
START = (-1.2, 0.3, 1.2, 0.0, 0.5, 0.0)
GOAL = (1.2, 0.3, 1.2, 0.0, 0.5, 0.0)
FLOOR = Obstacle(name="floor", shape="box", params=(4.0, 4.0, 0.1), xyz=(0.0, 0.0, -0.05), rpy=(0.0, 0.0, 0.0))


def _box(obstacle: Obstacle):
    pose = Pose()
    pose.position.x, pose.position.y, pose.position.z = obstacle.xyz
    pose.orientation.w = 1.0
    return SolidPrimitive(type=SolidPrimitive.BOX, dimensions=list(obstacle.params)), pose


def _scene_yaml(scene: Scene) -> str:
    lines = ["obstacles:"]
    for o in scene.obstacles:
        lines += [f"  - name: {o.name}", f"    box: {{size: {list(o.params)}}}", f"    pose: {{xyz: {list(o.xyz)}}}"]
    return "\n".join(lines) + "\n"


def test_plan_keeps_its_scene_while_obstacles_are_replaced(domain_id, work):
    free = Oracle(Scene((FLOOR,)))
    # A blocker where the free-space path's load point passes halfway: the path of one scene is invalid in the other.
    path = JointSpacePlanner(free.robot, free.checker).plan(START, GOAL).final_path
    dense = np.concatenate([np.linspace(a, b, 16, endpoint=False) for a, b in zip(path[:-1], path[1:])] + [path[-1:]])
    centre = free.robot.frame_position(dense[len(dense) // 2], "load_point")
    blocked = free.with_scene(Scene((FLOOR, Obstacle(name="blocker", shape="box", params=(0.3, 0.3, 0.3),
                                                     xyz=tuple(float(v) for v in centre), rpy=(0.0, 0.0, 0.0)))))
    assert blocked.checker.is_state_valid(np.array(START)) and blocked.checker.is_state_valid(np.array(GOAL))
    assert not all(blocked.checker.is_state_valid(q) for q in dense)
    scene_file = work / "blocked.yaml"
    scene_file.write_text(_scene_yaml(blocked.scene))

    # A fine resolution makes the plan around the blocker take seconds: long enough to swap the scene under it.
    node = NodeChild(domain_id, work / "swap_node.log", work / "swap_matrix.json", str(scene_file), 60.0,
                     extra=("-p", "resolution:=0.03", "-p", "epsilon:=1.5"))
    pool = Clients(domain_id, 1)
    try:
        pool.connect(node)
        setter = pool.nodes[0].create_client(SetObstacles, "/aastar_planner/set_obstacles")
        connect(setter, 10.0, probe=obstacles_probe_request())
        first, times = {}, {}

        def long_plan():
            times["sent"] = time.monotonic()
            first["r"] = call(pool.clients[0], plan_request(START, GOAL, False, 60.0), 90.0)
            times["answered"] = time.monotonic()

        th = threading.Thread(target=long_plan)
        th.start()
        time.sleep(0.5)
        primitive, pose = _box(FLOOR)
        swap = call(setter, SetObstacles.Request(names=["floor"], primitives=[primitive], poses=[pose]), 30.0)
        times["swapped"] = time.monotonic()
        th.join(120)
        assert swap is not None and swap.success, swap and swap.message
        p1 = first["r"]
        assert p1 is not None and p1.error_code == R.SUCCESS, p1 and p1.message
        assert times["swapped"] < times["answered"], (
            f"the plan ({p1.planning_time:.2f} s) ended before the swap: the test did not overlap them")
        assert blocked.recheck(p1.trajectory, START, GOAL) is None, "the plan must keep the scene it started in"

        p2 = call(pool.clients[0], plan_request(START, GOAL, False, 60.0), 90.0)
        assert p2 is not None and p2.error_code == R.SUCCESS, p2 and p2.message
        assert free.recheck(p2.trajectory, START, GOAL) is None
        assert blocked.recheck(p2.trajectory) is not None, "the next plan must use the new scene (no blocker)"
        print(f"\nplan over the swap: {p1.planning_time:.2f} s, {p1.expansions} expansions; "
              f"swap acknowledged {times['swapped'] - times['sent']:.2f} s after it began; "
              f"next plan {p2.planning_time:.2f} s, {p2.expansions} expansions")
    finally:
        pool.close()
        code = node.stop()
    assert code == 0, node.output()[-2000:]
