"""``aastar trajbench`` end to end on a tiny task set, and its settings against the node's."""

import json
import os
import subprocess
import sys
from pathlib import Path

from aastar_ros.bench import trajectory_bench
from aastar_ros.node.planner_node import PARAMETERS

ROOT = Path(__file__).resolve().parents[2]
TINY = Path(__file__).parent / "data" / "tiny.yaml"


def test_the_benchmark_plans_and_times_as_the_node_does():
    assert trajectory_bench.NODE_TIMEOUT_S == PARAMETERS["timeout"][0]
    assert trajectory_bench.NODE_MOTION_CHECK_STEP == PARAMETERS["motion_check_step"][0]
    assert trajectory_bench.NODE_VELOCITY_SCALING == PARAMETERS["velocity_scaling"][0]
    assert trajectory_bench.NODE_ACCELERATION_SCALING == PARAMETERS["acceleration_scaling"][0]


def test_generated_task_sets_are_grouped_by_workcell_type():
    assert trajectory_bench.workcell_group("shelf_9004") == "shelf workcells"
    assert trajectory_bench.workcell_group("random table (seed 2)") == "random table (seed 2)"
    assert trajectory_bench.workcell_group("window_train") == "window_train"


def test_trajbench_prints_both_steps_side_by_side(tmp_path):
    env = dict(os.environ)
    env.pop("_ROS_WHEELS_BOOTSTRAP_COMPLETE", None)   # a child must bootstrap its own library path
    out = tmp_path / "records.json"
    proc = subprocess.run([sys.executable, "-m", "aastar_ros.cli", "trajbench", str(TINY), "--repetitions", "2",
                           "--max-deviation", "0,0.011", "--json", str(out)], cwd=ROOT, env=env,
                          capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr[-3000:]
    rows = {line.split("|")[1].strip(): [c.strip() for c in line.split("|")[2:-1]]
            for line in proc.stdout.splitlines() if line.startswith("| ") and "requests" not in line}
    assert set(rows) == {"blends 0 mm", "blends 11 mm", "toppra (former)"}, proc.stdout
    for label, cells in rows.items():
        requests, refused = cells[0], cells[9]
        assert requests == "2" and refused == "0", (label, cells)
        assert cells[8] == "0, 0" if label.startswith("blends") else cells[8].startswith("0,"), (label, cells)
    assert rows["blends 11 mm"][4] == "2/2"
    assert "blends 11 mm / toppra (former), time per request (median of paired ratios):" in proc.stdout
    records = json.loads(out.read_text())
    assert len(records) == 2 * 2 * 3 and all(r["time"] > 0 for r in records)


def test_a_variant_may_check_the_straight_parts_again():
    """checked_segments is the node's default for planned paths; the variant key turns it off for a comparison and
    stays out of the TrajectoryOptions overrides."""
    variants = trajectory_bench.parse_variants("checked_segments=0,compiled=0;")
    assert variants == [{"checked_segments": False, "compiled": False}, {}]
    labels = [impl.label for impl in trajectory_bench.implementations(old=False, variants=variants)]
    assert labels == ["blends 11 mm checked_segments=False compiled=False", "blends 11 mm"]
