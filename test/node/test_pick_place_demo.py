"""`aastar demo --pick-place` headless for 2 cycles: the node as move_group and the mock controller as child
processes, pymoveit2 as the user; every step of both cycles succeeds, the part is carried upright and attached
while it is carried."""

from __future__ import annotations

import os
import re
import subprocess
import sys

import pytest

from node_harness import module_domain_id

pytest.importorskip("pymoveit2")


def test_two_pick_and_place_cycles_run_headless(tmp_path):
    env = dict(os.environ)
    env["ROS_DOMAIN_ID"] = str(module_domain_id(__name__))
    env["ROS_LOG_DIR"] = str(tmp_path / "log")
    assert env.get("ROS_AUTOMATIC_DISCOVERY_RANGE") == "LOCALHOST"
    proc = subprocess.run([sys.executable, "-m", "aastar_ros.cli", "demo", "--pick-place", "--cycles", "2"],
                          env=env, capture_output=True, text=True, timeout=600)
    out = proc.stdout
    assert proc.returncode == 0, out[-4000:] + proc.stderr[-4000:]
    assert "2/2 cycles done" in out
    for k in (1, 2):
        assert f"cycle {k}: done" in out
    for step in ("approach", "grasp", "lift", "transfer", "place", "release", "retreat", "back"):
        assert len(re.findall(rf"^  {step} ", out, re.M)) == 2, step
    # The straight moves went through compute_cartesian_path and kept the tool pointing down; the transfer was
    # planned under the upright constraint (0.3 rad about the tool's x and y axes).
    assert len(re.findall(r"^  (approach|lift|place|retreat)\s+cartesian ", out, re.M)) == 8
    for tilt in re.findall(r"^  transfer\s+planned, upright\s+\S+\s+\S+\s+(\S+)$", out, re.M):
        assert float(tilt) <= 17.2 + 0.1
    log = next((tmp_path / "log").glob("aastar_planner_pick_place_*.log")).read_text()
    assert len(re.findall(r"attached collision object 'part' applied: \d+ world objects, 1 attached", log)) == 2
    assert "ratio to cycle 1" in out and "median of the moves' ratios" in out
    # Cycle 2's back move starts where cycle 1's did (the place and retreat repeat cycle 1's): the node answers it
    # from the plan memory, its remembered path and trajectory checked again, no search.
    assert re.search(r"plan: SUCCESS, 0 expansions, \d+ points, answered by plan_memory", log), log[-4000:]


def test_the_step_ratio_is_the_median_of_the_moves_own_ratios():
    from aastar_ros.node.pick_place import CycleResult, StepResult

    def cycle(*times):
        steps = [StepResult(name, True, t, 0.5, "scene" if name == "grasp" else "cartesian")
                 for name, t in zip(("approach", "grasp", "lift", "transfer"), times)]
        return CycleResult(steps)

    first = cycle(0.05, 0.2, 0.05, 0.4)
    later = cycle(0.02, 0.9, 0.03, 0.04)                 # the scene change (grasp) does not count
    assert later.step_ratio(first) == pytest.approx(0.4)  # the median of 0.4, 0.6 and 0.1
    assert later.planning / first.planning == pytest.approx(0.09 / 0.5)
    assert CycleResult().step_ratio(first) is None
