"""The `aastar plan` and `aastar learn` commands, run in-process on the real planner and checker."""

import json
import re

import numpy as np
import pytest
import yaml

from aastar_ros import cli
from aastar_ros.core import load_matrix
from aastar_ros.robot.checker import CollisionChecker
from aastar_ros.robot.scene import load_scene
from aastar_ros.robot.tasks import load_tasks
from aastar_ros.robot.verify import verify_path


@pytest.fixture(scope="module")
def table(r2, tasks_dir):
    """The table training tasks and a checker in their scene."""
    taskset = load_tasks(tasks_dir / "table_train.yaml", r2)
    return taskset, CollisionChecker(r2, taskset.scene())


@pytest.fixture()
def tiny_tasks(tmp_path, table):
    """A task file with two quick table tasks."""
    taskset, _ = table
    picked = [t for t in taskset.tasks if t.name in ("train_b", "train_d")]
    path = tmp_path / "tiny.yaml"
    path.write_text(yaml.safe_dump({"scene": str(taskset.scene_path),
                                    "tasks": [{"name": t.name, "start": list(t.start), "goal": list(t.goal)}
                                              for t in picked]}))
    return path


def test_plan_table_task_prints_stats_and_rechecks(tmp_path, tasks_dir, table, capsys, r2):
    taskset, checker = table
    out = tmp_path / "plan.json"
    code = cli.main(["plan", "--tasks", str(tasks_dir / "table_train.yaml"), "--task", "train_b",
                     "--json", str(out)])
    text = capsys.readouterr().out
    assert code == 0
    for label in ("success", "expansions", "#r_C", "#P_opt", "cost", "epsilon proved", "matrix used",
                  "state checks", "motion checks", "termination", "dense re-check"):
        assert label in text
    record = json.loads(out.read_text())
    task = [t for t in taskset.tasks if t.name == "train_b"][0]
    path = np.array(record["path"])
    assert record["success"] and record["verify"]["ok"]
    assert np.array_equal(path[0], task.start) and np.array_equal(path[-1], task.goal)
    lattice = np.array(record["lattice_path"])
    assert record["stats"]["path_points"] == len(lattice) >= len(path)
    assert np.array_equal(lattice[0], path[0]) and np.array_equal(lattice[-1], path[-1])
    assert f"{record['stats']['expansions']}" in text
    assert re.search(r"found by +the search from the start\n", text)   # 35 expansions: within the first turn
    assert record["stats"]["direction"] == "forward"
    # Independent of the command's own re-check: a fresh checker, twice as fine.
    fresh = CollisionChecker(r2, load_scene(taskset.scene_path))
    assert verify_path(fresh, path, step=checker.resolution / 8).ok


def test_plan_scene_start_goal_with_matrix_file_and_bare_scene_name(tmp_path, table, capsys, tiny_tasks):
    taskset, _ = table
    task = taskset.tasks[1]
    matrix = tmp_path / "m.json"
    assert cli.main(["learn", "--tasks", str(tiny_tasks), "--steps", "1", "--out", str(matrix),
                     "--no-progress"]) == 0
    capsys.readouterr()
    code = cli.main(["plan", "--scene", "table.yaml", "--start", *map(str, task.start),
                     "--goal", *map(str, task.goal), "--matrix", str(matrix)])
    text = capsys.readouterr().out
    assert code == 0
    assert f"{matrix}: 1 steps learned" in text


@pytest.mark.parametrize("start, reason", [
    ((3.5, -0.02, 1.64, 0.33, 1.34, -0.32), "joint_1 = 3.500 rad is above its upper limit"),
    ((0.0, 1.5, 0.5, 0.0, 0.0, 0.0), None),   # the arm is folded into the floor
])
def test_plan_invalid_start_names_the_reason(table, capsys, start, reason):
    taskset, checker = table
    why = checker.explain(start)
    assert why is not None
    if reason:
        assert reason in why
    else:
        assert "collides with" in why and "obstacle" in why
    goal = taskset.tasks[0].goal
    code = cli.main(["plan", "--scene", str(taskset.scene_path), "--start", *map(str, start),
                     "--goal", *map(str, goal)])
    err = capsys.readouterr().err
    assert code == 1
    assert f"start is not a valid state: {why}" in err


def test_plan_usage_errors_exit_2(table, capsys):
    taskset, _ = table
    scene = str(taskset.scene_path)
    assert cli.main(["plan", "--scene", scene, "--start", "0", "0.3", "--goal", *["0.1"] * 6]) == 2
    assert "--start needs 6 values (joint_1" in capsys.readouterr().err
    assert cli.main(["plan", "--scene", scene]) == 2
    assert cli.main(["plan", "--tasks", str(taskset.source)]) == 2
    assert "train_a" in capsys.readouterr().err
    for option, value, message in [("--epsilon", "0.5", "--epsilon must be >= 1"),
                                   ("--guide-turns", "0", "--guide-turns must be an integer >= 1"),
                                   ("--guide-lever", "-0.1", "--guide-lever must be > 0 m/rad, got -0.1"),
                                   ("--bidirectional-slice", "0", "--bidirectional-slice must be an integer >= 1, got 0"),
                                   ("--bidirectional-after", "-1",
                                    "--bidirectional-after must be an integer >= 0, got -1"),
                                   ("--goal-connect-steps", "nan", "--goal-connect-steps must be > 0")]:
        assert cli.main(["plan", "--tasks", str(taskset.source), "--task", "train_a", option, value]) == 2, option
        assert message in capsys.readouterr().err
    with pytest.raises(SystemExit) as exc:
        cli.main(["plan", "--start", "zero"])
    assert exc.value.code == 2


def test_plan_budget_exceeded_exits_1(table, capsys):
    taskset, _ = table
    code = cli.main(["plan", "--tasks", str(taskset.source), "--task", "train_a", "--max-expansions", "3"])
    captured = capsys.readouterr()
    assert code == 1
    assert "max_expansions" in captured.out and "no path found" in captured.err


def test_learn_writes_loadable_matrix_and_png_then_resumes(tmp_path, tiny_tasks, capsys, r2):
    out = tmp_path / "learn" / "tiny_matrix.json"
    code = cli.main(["learn", "--tasks", str(tiny_tasks), "--steps", "2", "--out", str(out)])
    text = capsys.readouterr().out
    assert code == 0
    learned = load_matrix(out, names=r2.joint_names)
    assert learned.step == 2 and len(learned.history) == 2
    assert 0 <= learned.best_step < 2 and f"best matrix: step {learned.best_step}" in text
    assert learned.matrix == learned.best   # rolled back
    png = out.with_name("tiny_matrix_curve.png")
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    rows = [line.split() for line in text.splitlines() if line.split()[:1] in (["0"], ["1"])]
    assert [r[0] for r in rows] == ["0", "1"] and all(r[1] == "2/2" for r in rows)
    # The table's expansions are the file's history (solved tasks: sum of their expansions).
    assert int(rows[0][3]) == sum(learned.history[0]["expansions"])

    code = cli.main(["learn", "--tasks", str(tiny_tasks), "--steps", "1", "--out", str(out), "--no-progress"])
    text = capsys.readouterr().out
    assert code == 0
    assert "resuming at step 2" in text
    resumed = load_matrix(out, names=r2.joint_names)
    assert resumed.step == 3 and resumed.history[:2] == learned.history[:2]
    assert [line.split()[0] for line in text.splitlines() if line.split()[:1] == ["2"]] == ["2"]


def test_learn_refuses_other_joints_and_other_rule(tmp_path, tiny_tasks, capsys):
    out = tmp_path / "m.json"
    assert cli.main(["learn", "--tasks", str(tiny_tasks), "--steps", "1", "--out", str(out), "--no-progress"]) == 0
    capsys.readouterr()
    data = json.loads(out.read_text())
    data["names"][0] = "shoulder"
    other = tmp_path / "other.json"
    other.write_text(json.dumps(data))
    before = other.read_text()
    assert cli.main(["learn", "--tasks", str(tiny_tasks), "--steps", "1", "--out", str(other),
                     "--no-progress"]) == 1
    err = capsys.readouterr().err
    assert str(other) in err and "'shoulder'" in err and "'joint_1'" in err
    assert other.read_text() == before
    assert cli.main(["learn", "--tasks", str(tiny_tasks), "--steps", "1", "--out", str(out), "--top-k", "3",
                     "--no-progress"]) == 2
    assert "top_k = 3 (file: None)" in capsys.readouterr().err  # the default rule rewards every used row


@pytest.mark.parametrize("command, units", [("plan", ("[rad]", "[s]", "[m]")), ("learn", ("[rad]", "[s]", "[m]"))])
def test_help_explains_options_with_units(command, units, capsys):
    with pytest.raises(SystemExit) as exc:
        cli.main([command, "--help"])
    assert exc.value.code == 0
    text = capsys.readouterr().out
    for unit in units:
        assert unit in text
    for option in ("--epsilon", "--timeout", "--resolution", "--no-guide", "--guide-turns", "--guide-lever",
                   "--goal-connect-steps", "--forward-only", "--bidirectional-slice",
                   "--bidirectional-after", "--urdf"):
        assert option in text


def test_direction_options_reach_the_planner():
    import argparse

    from aastar_ros.robot.planner import PlannerOptions

    from aastar_ros.robot import cli_plan

    parser = argparse.ArgumentParser()
    cli_plan.add_arguments(parser)
    default = cli_plan.planner_options(parser.parse_args(["--scene", "free"])).search_options()
    assert default.bidirectional is True and default.bidirectional_slice == 100
    assert default.bidirectional_after == PlannerOptions().bidirectional_after
    chosen = cli_plan.planner_options(parser.parse_args(["--scene", "free", "--forward-only", "--bidirectional-slice",
                                                         "40", "--bidirectional-after", "0"])).search_options()
    assert chosen.bidirectional is False and chosen.bidirectional_slice == 40 and chosen.bidirectional_after == 0
