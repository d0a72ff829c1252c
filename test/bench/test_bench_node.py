"""``aastar bench --node``: the real node as a child process, called through ~/plan, beside the in-process planners."""

import json
import os

import ros_domains
from bench_support import SEEDS, aastar


def _domain_id() -> int:
    """A domain of this module's own, from the run's domain (as the node tests pick theirs)."""
    return ros_domains.claim(__name__)


def test_the_node_answers_what_the_in_process_planner_answers(workcells, tmp_path):
    assert os.environ.get("ROS_AUTOMATIC_DISCOVERY_RANGE") == "LOCALHOST"
    proc = aastar("bench", workcells, "--planners", "aastar_unit,rrtconnect", "--node", "--domain-id", _domain_id(),
                  "--repetitions", "1", "--budget", "10", "--simplify-time", "0.1", "--no-progress", "--out", tmp_path,
                  timeout=600)
    lines = [json.loads(line) for line in (tmp_path / "records.jsonl").read_text().splitlines()]
    assert lines[-1]["stopped"] == "done"
    assert set(lines[0]["planners"]) == {"aastar_unit", "rrtconnect", "node", "node_free"}
    plans = [line for line in lines if line["kind"] == "plan"]
    node = {(r["task_set"], r["task"]): r for r in plans if r["planner"] == "node"}
    unit = {(r["task_set"], r["task"]): r for r in plans if r["planner"] == "aastar_unit"}
    assert len(node) == len(unit) == 2 * len(SEEDS)
    for key, rec in node.items():
        assert rec["success"] is True and rec["error_code"] == "SUCCESS", rec["error"]
        assert rec["trajectory_valid"] is True and rec["trajectory_points"] >= 2
        assert rec["roundtrip"] == rec["time"] > rec["node_planning_time"] > 0
        # The node plans with the robot planner's defaults: the same search as in this process.
        assert (rec["expansions"], rec["path_points"]) == (unit[key]["expansions"], unit[key]["path_points"]), key
    free = [r for r in plans if r["planner"] == "node_free"]
    assert len(free) == len(SEEDS) and all(r["success"] and r["trajectory_valid"] for r in free)
    assert all(r["expansions"] <= 1 for r in free)              # the straight line: no search
    page = (tmp_path / "bench.md").read_text()
    for words in ("whole request through the node", "service round trip, task whose straight line is free",
                  "node trajectories failing the dense replay re-check", "| 0 of 6 | 0 | yes |"):
        assert words in page, words
    # The fixed-cost rows: the echo and the node's free, new and repeated requests, each node one with its phases.
    fixed = [line for line in lines if line["kind"] == "fixed"]
    assert {r["which"] for r in fixed} == {"echo", "free", "new", "repeated"} and all(r["success"] for r in fixed)
    for r in fixed:
        if r["which"] != "echo":
            assert r["phases"] and r["phases"]["callback"] < r["roundtrip"] and "trajectory" in r["phases"], r
    assert any(r["answered_by"] == "roadmap" for r in fixed if r["which"] == "repeated")
    assert "## Fixed cost of a request" in page and "## Targets (issue 22)" in page
    assert (tmp_path / "ros_log").is_dir() and any((tmp_path / "ros_log").glob("aastar_planner_*.log"))
    assert "aastar bench:" not in proc.stderr
