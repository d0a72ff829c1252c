"""The roadmap store survives SIGKILL of a node while two nodes share it (`aastar roadmap-bench --sections kills`
kills 50 times)."""

from __future__ import annotations

import argparse

from aastar_ros.bench.roadmap import run_kills
from aastar_ros.robot.model import RobotModel

KILLS = 3


def test_sigkill_of_one_of_two_nodes_sharing_a_roadmap_loses_no_acknowledged_path(domain_id, work):
    args = argparse.Namespace(kills=KILLS, timeout=5.0, seed=5, domain_id=domain_id)
    report = run_kills(work, RobotModel.manutec_r2(), args, log=lambda message: None)
    assert report.problems == [], report.problems
    assert report.kills == KILLS and report.corrupt == 0 and report.lost == 0
    assert report.acked >= 2 * KILLS, f"only {report.acked} paths acknowledged: too few to test anything"
    # Every acknowledged path was committed before its answer; each kill, and the stop of the other node, may
    # leave one whose answer never left.
    assert report.acked <= report.paths_added <= report.acked + KILLS + 1
    logs = [f.read_text() for f in sorted(work.glob("kill_*.log"))]
    assert any("loaded roadmap" in text for text in logs), "no restarted node loaded the shared roadmap"
    assert not any("roadmap file unusable" in text for text in logs)
