"""`aastar plan` and the node run the same code path with the same defaults: every bundled task, both ways.

Each bundled task (config/tasks/*.yaml, training sets included) is planned by the command (its JSON record) and
sent to an in-process node of its scene (learning off, the command's default budget): the expansions, reference
points, path points, cost, proved bound and validity checks must be identical, and the node's trajectory must be
exactly the one its own trajectory step makes of the command's path.
"""

from __future__ import annotations

import json

import numpy as np
import pytest

from aastar_interfaces.srv import PlanPath
from aastar_ros import cli, paths
from aastar_ros.node.conversions import trajectory_arrays
from aastar_ros.robot.planner import PlannerOptions
from aastar_ros.robot.tasks import load_tasks
from aastar_ros.robot.trajectory import time_parameterize
from node_harness import plan_request

TASK_FILES = sorted((paths.config_dir() / "tasks").glob("*.yaml"))


def test_every_bundled_task_is_covered():
    names = {f.stem for f in TASK_FILES}
    assert {"free", "table", "window", "shelf"} <= names and {n + "_train" for n in ("table", "shelf")} <= names
    assert sum(len(load_tasks(f)) for f in TASK_FILES) >= 30


@pytest.fixture(scope="module")
def nodes(ros, tmp_path_factory):
    """One node per bundled scene, each in a namespace of its own; {scene path: (node, client)}."""
    folder = tmp_path_factory.mktemp("agree")
    out = {}
    for scene in sorted({load_tasks(f).scene_path for f in TASK_FILES}):
        # Without the roadmap: it answers tasks like the ones before it from their paths, which the command,
        # a single search, never sees (docs/roadmap.md).
        node = ros.start_planner(namespace=f"agree_{scene.stem}", scene_file=str(scene),
                                 matrix_file=str(folder / f"{scene.stem}.json"), **{"roadmap.enabled": False})
        out[scene] = (node, ros.client(PlanPath, f"/agree_{scene.stem}/aastar_planner/plan"))
    return out


@pytest.mark.parametrize("task_file", TASK_FILES, ids=lambda p: p.stem)
def test_plan_command_and_node_give_identical_answers(ros, nodes, task_file, tmp_path, capsys):
    budget = PlannerOptions().timeout                     # the command's default budget, sent to the node too
    taskset = load_tasks(task_file)
    node, client = nodes[taskset.scene_path]
    world = node.world
    for task in taskset:
        out = tmp_path / f"{task.name}.json"
        assert cli.main(["plan", "--tasks", str(task_file), "--task", task.name, "--json", str(out)]) == 0, \
            capsys.readouterr().err
        record = json.loads(out.read_text())
        stats = record["stats"]
        response = ros.call(client, plan_request(start=task.start, goal=task.goal, timeout=budget), timeout=120)
        label = f"{task_file.stem}/{task.name}"
        assert response.error_code == PlanPath.Response.SUCCESS, (label, response.message)
        assert (response.expansions, response.reference_points, response.path_points) == \
            (stats["expansions"], stats["reference_points"], stats["path_points"]), label
        assert response.path_cost == stats["cost"], label
        assert response.epsilon == (stats["epsilon"] if stats["epsilon"] is not None else np.inf), label
        assert response.validity_checks == stats["state_checks"] + stats["motion_checks"], label
        # The path: the node's trajectory is its trajectory step applied to exactly the command's path.
        checker = world.checker.with_scene(world.scene)
        expected = time_parameterize(np.array(record["path"]), node.limits, checker, node.trajectory_options)
        _times, positions, _velocities = trajectory_arrays(response.trajectory)
        np.testing.assert_array_equal(positions, expected.positions, err_msg=label)
        np.testing.assert_array_equal(positions[0], task.start)
        np.testing.assert_array_equal(positions[-1], task.goal)
