"""The benchmark command end to end on a tiny task set, OMPL seeding, and the summary statistics."""

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from aastar_ros.bench.run import PLANNERS, summarise

ROOT = Path(__file__).resolve().parents[2]
TINY = Path(__file__).parent / "data" / "tiny.yaml"
PYTHON = sys.executable


def _env():
    env = dict(os.environ)
    env.pop("_ROS_WHEELS_BOOTSTRAP_COMPLETE", None)  # a child must bootstrap its own library path
    env["MPLBACKEND"] = "Agg"
    return env


@pytest.fixture(scope="module")
def quick_report(tmp_path_factory):
    out = tmp_path_factory.mktemp("bench")
    proc = subprocess.run([PYTHON, "-m", "aastar_ros.cli", "bench", str(TINY), "--quick", "--save-paths",
                           "--no-progress", "--out", str(out)], cwd=ROOT, env=_env(), capture_output=True,
                          text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr[-3000:]
    return out, json.loads((out / "bench.json").read_text()), proc.stdout


def test_quick_run_writes_json_markdown_and_plots(quick_report):
    out, report, stdout = quick_report
    for name in ("bench.json", "bench.md", "times.png", "learning.png", "time_vs_length.png"):
        assert (out / name).stat().st_size > 0, name
    assert (out / "times.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    md = (out / "bench.md").read_text()
    assert "Command: `aastar bench" in md and "cores" in md and "ompl 2.0.1" in md
    assert "| OMPL RRTConnect |" in md
    assert report["machine"]["nproc"] >= 1 and report["machine"]["cpu"]
    assert report["seeds"]["ompl"] == report["options"]["seed"]
    assert "AA* trained" in " ".join(t["target"] for t in report["targets"])


def test_every_planner_has_sane_records(quick_report):
    _, report, _ = quick_report
    tasks = report["task_sets"]["tiny"]["tasks"]
    # The bundled-style run measures every in-process planner; the node only with --node.
    assert list(report["planners"]) == [k for k in PLANNERS if not k.startswith("node")]
    for key in report["planners"]:
        recs = [r for r in report["records"] if r["planner"] == key]
        assert len(recs) == len(tasks) * report["options"]["repetitions"], key
        for r in recs:
            assert isinstance(r["success"], bool)
            assert r["time"] is not None and r["time"] > 0, (key, r)
            if r["success"]:
                assert r["state_checks"] > 0 and r["path_length"] > 0 and r["path_points"] >= 2
                assert r["path_valid"] is True and r["simplified_valid"] is True
                path = np.array(r["path"])
                task = next(t for t in report["learning"]["tiny"]["training_tasks"] + _tasks()
                            if t["name"] == r["task"])
                np.testing.assert_allclose(path[0], task["start"], atol=1e-9)
                np.testing.assert_allclose(path[-1], task["goal"], atol=1e-9)
            else:
                assert r["error"]
    aa = [r for r in report["records"] if r["planner"] == "aastar_unit"]
    assert all(r["success"] for r in aa), "the tiny tasks are easy for AA*"


def _tasks():
    from aastar_ros.robot.tasks import load_tasks

    return [{"name": t.name, "start": t.start, "goal": t.goal} for t in load_tasks(TINY).tasks]


def test_ompl_paths_pass_an_independent_dense_recheck(quick_report):
    from aastar_ros.robot.checker import CollisionChecker
    from aastar_ros.robot.model import RobotModel
    from aastar_ros.robot.tasks import load_tasks
    from aastar_ros.robot.verify import verify_path

    _, report, _ = quick_report
    robot = RobotModel.manutec_r2()
    checker = CollisionChecker(robot, load_tasks(TINY).scene())
    checked = 0
    for r in report["records"]:
        if r["planner"] in ("rrtconnect", "ompl_optimal") and r["success"]:
            for key in ("path", "simplified"):
                result = verify_path(checker, np.array(r[key]), step=checker.resolution / 8)
                assert result.ok, (r["planner"], r["task"], key, result.reason)
                checked += 1
    assert checked >= 4


def test_learning_records_every_rule_and_step(quick_report):
    _, report, _ = quick_report
    steps = report["options"]["learning_steps"]
    info = report["learning"]["tiny"]
    assert set(info["rules"]) == set(report["options"]["rules"])
    assert report["chosen_rule"] in info["rules"]
    for run in info["rules"].values():
        assert [c["step"] for c in run["curve"]] == list(range(len(run["curve"])))
        assert len(run["curve"]) <= steps + 1
        # The core's choice: fewest failed tasks (unsolved or solved only by the fallback), then fewest
        # expansions of the solved ones.
        best = run["curve"][run["best_step"]]
        for c in run["curve"]:
            assert c["failed"] == c["tasks"] - c["solved"] + c["fallback"]
            assert (best["failed"], best["score"]) <= (c["failed"], c["score"])
    # Training tasks are never the measured ones.
    measured = {(tuple(t["start"]), tuple(t["goal"])) for t in _tasks()}
    assert not measured & {(tuple(t["start"]), tuple(t["goal"])) for t in info["training_tasks"]}


SEED_SCRIPT = r"""
import sys, hashlib, numpy as np
from aastar_ros.bench.ompl_planners import OmplJointPlanner, OmplOptions, seed_ompl
from aastar_ros.robot.checker import CollisionChecker
from aastar_ros.robot.model import RobotModel
from aastar_ros.robot.scene import load_scene
seed_ompl(int(sys.argv[1]))
robot = RobotModel.manutec_r2()
checker = CollisionChecker(robot, load_scene(sys.argv[2]))
planner = OmplJointPlanner(checker)
start, goal = [-0.37, 0.12, 1.77, 0.98, 0.71, 0.63], [0.38, -0.24, 2.3, 0.61, -0.15, 1.19]
res = [planner.plan(start, goal, OmplOptions("rrtconnect", time_limit_s=5.0, simplify_time_s=0.2)) for _ in range(2)]
assert all(r.success for r in res)
try:
    seed_ompl(int(sys.argv[1]) + 1)
    print("RESEEDED")
except RuntimeError:
    pass
print(" ".join(hashlib.sha1(np.ascontiguousarray(p).tobytes()).hexdigest() for r in res for p in (r.path, r.simplified)))
"""


def test_ompl_seed_reproduces_the_same_paths():
    scene = str(ROOT / "config" / "scenes" / "table.yaml")

    def run(seed):
        proc = subprocess.run([PYTHON, "-c", SEED_SCRIPT, str(seed), scene], cwd=ROOT, env=_env(),
                              capture_output=True, text=True, timeout=60)
        assert proc.returncode == 0, proc.stderr[-2000:]
        assert "RESEEDED" not in proc.stdout
        return proc.stdout.split()

    first, again, other = run(11), run(11), run(12)
    assert first == again
    assert first[:2] != other[:2]


def test_summary_uses_successes_and_counts_failures():
    base = {"task_set": "s", "scene": "s", "task": "t", "first_time": None, "expansions": 10, "state_checks": 5,
            "path_length": 1.0, "simplified_length": None, "path_points": 3, "epsilon": None,
            "collision_time": 0.5, "path_valid": True, "simplified_valid": None}
    recs = [dict(base, planner="rrtconnect", success=True, time=t) for t in (1.0, 2.0, 3.0, 4.0)]
    recs.append(dict(base, planner="rrtconnect", success=False, time=100.0))
    row = next(r for r in summarise(recs, {"rrtconnect": ""}) if r["group"] == "all")
    assert row["runs"] == 5 and row["solved"] == 4 and row["success_rate"] == 0.8
    assert row["time_median"] == 2.5
    assert row["time_p95"] == pytest.approx(3.85)
    assert row["collision_share"] == pytest.approx(2.0 / 10.0)


def test_issue3_targets_per_scene():
    from aastar_ros.bench.run import targets_issue3

    base = {"task_set": "table", "scene": "table", "task": "t", "path_valid": True, "epsilon": 1.5, "rep": 0}
    recs = [dict(base, planner="aastar_unit", success=True, expansions=100, first_time=0.2, time=0.2),
            dict(base, planner="aastar_trained", success=True, expansions=10, first_time=0.6, time=0.6),
            dict(base, planner="aastar_trained", success=False, expansions=5, first_time=None, time=30.0),
            dict(base, planner="aastar_trained_anytime", success=True, expansions=10, first_time=0.1, time=2.0)]
    rows = {r["target"]: r for r in targets_issue3(recs, 30.0)}
    assert rows["table: median expansions unit / trained"]["met"] is True
    assert rows["AA* trained: bundled tasks solved within the 30 s budget (all runs)"]["measured"] == "1/2"
    assert rows["AA* trained: bundled tasks solved within the 30 s budget (all runs)"]["met"] is False
    assert rows["table: median time to first solution, AA* trained"]["met"] is False  # 0.6 s >= 0.5 s
    assert rows["table: median eps at the end of the anytime budget"]["measured"] == "1.50"


def test_determinism_row_leaves_out_runs_that_met_their_time_budget():
    from aastar_ros.bench.run import targets

    base = {"task_set": "shelf", "scene": "shelf", "first_time": 0.1, "time": 0.1, "path_length": 1.0,
            "lattice_length": 1.0, "collision_time": 0.05, "rep": 0, "success": True, "shortcut_cut": False}
    recs = [dict(base, planner="aastar_unit", task="a", path_sha="x"), dict(base, planner="aastar_unit", task="a",
                                                                           path_sha="x", rep=1),
            # b: one run's shortcut was stopped by the deadline, another timed out: not a determinism failure
            dict(base, planner="aastar_unit", task="b", path_sha="y"),
            dict(base, planner="aastar_unit", task="b", path_sha="z", rep=1, shortcut_cut=True),
            dict(base, planner="aastar_unit", task="b", path_sha=None, rep=2, success=False)]
    row = next(r for r in targets(recs) if r["target"].startswith("AA* paths identical"))
    assert row["met"] is True and row["measured"] == "1/1 (planner, task) pairs; 1 left out: a run ended at its time budget"
    recs.append(dict(base, planner="aastar_unit", task="a", path_sha="w", rep=2))
    row = next(r for r in targets(recs) if r["target"].startswith("AA* paths identical"))
    assert row["met"] is False and row["measured"].startswith("0/1")


def test_fixed_cost_reads_the_log_lines_of_answered_and_refused_plans():
    """Both kinds of plan line give their phases, so the fixed-cost rows pair one line with each answered plan."""
    from aastar_ros.bench.fixed_cost import parse_timings

    ok = ("[INFO] [1797569470.74] [aastar_planner]: plan: SUCCESS, 1 expansions, 2 points, answered by "
          "initial_matrix, trajectory attempt 1, 4 points, 2.97 s long; step 0; ms: convert 0.0, search 8.1, "
          "callback 12.2")
    refused = ("[INFO] [1797569470.75] [aastar_planner]: plan: TIMED_OUT: no path within 0.001 s; ms: convert 0.1, "
               "search 1.0, callback 2.5")
    assert parse_timings(ok) == pytest.approx({"convert": 0.0, "search": 8.1e-3, "callback": 12.2e-3})
    assert parse_timings(refused) == pytest.approx({"convert": 0.1e-3, "search": 1.0e-3, "callback": 2.5e-3})
    assert parse_timings("[INFO] [1.0] [aastar_planner]: ready: robot manutec_r2") is None
