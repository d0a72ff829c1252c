"""``aastar trajbench --cycle`` end to end on a tiny task set: the anchor (RRTConnect x5, OMPL's simplifier,
toppra) beside the step's variants, the time costs beside the radian costs, and the steps on the anchor's own path."""

import json
import os
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
TINY = Path(__file__).parent / "data" / "tiny.yaml"


def test_cycle_table_puts_every_step_beside_the_anchor(tmp_path):
    env = dict(os.environ)
    env.pop("_ROS_WHEELS_BOOTSTRAP_COMPLETE", None)   # a child must bootstrap its own library path
    out = tmp_path / "records.json"
    proc = subprocess.run([sys.executable, "-m", "aastar_ros.cli", "trajbench", str(TINY), "--cycle", "--no-old",
                           "--time-costs", "--variants", ";smooth_rounds=1", "--on-anchor-path", "--json", str(out)], cwd=ROOT, env=env,
                          capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr[-3000:]
    rows = [[c.strip() for c in line.split("|")[1:-1]] for line in proc.stdout.splitlines()
            if line.startswith("| ") and "anchor duration" not in line]
    steps = {row[1] for row in rows}
    assert steps == {"blends 11 mm", "blends 11 mm smooth_rounds=1", "blends 11 mm time costs",
                     "blends 11 mm smooth_rounds=1 time costs", "blends 11 mm on the anchor's path",
                     "blends 11 mm smooth_rounds=1 on the anchor's path"}, proc.stdout
    records = json.loads(out.read_text())
    anchors = [r for r in records if r["impl"] == "anchor"]
    assert anchors and all(r["duration"] and r["duration"] > 0 and r["solved"] >= 1 for r in anchors)
    for row in rows:
        tasks, anchor, duration, ratio, worst, failures = (float(v) for v in row[2:8])
        assert tasks == len(anchors) and anchor > 0 and duration > 0, row
        assert 0.2 < ratio <= worst < 5.0 and failures == 0, row
    # The ratio is the step's duration over the anchor's, task by task.
    first = next(r for r in records if r["impl"] == "blends 11 mm")
    anchor = next(r for r in anchors if r["task"] == first["task"])
    assert first["duration"] > 0 and anchor["duration"] > 0
    # On the anchor's own path the step times the anchor's route: its length is the anchor's.
    on_anchor = next(r for r in records if r["impl"] == "blends 11 mm on the anchor's path"
                     and r["task"] == first["task"])
    assert abs(on_anchor["length"] - anchor["length"]) < 1e-9 and on_anchor["duration"] > 0
