"""Several clients, each its own rclpy node, send valid and invalid requests at once with learning on."""

from __future__ import annotations

from aastar_interfaces.srv import PlanPath
from aastar_ros.core import load_matrix
from aastar_ros.bench.soak import format_load, load_mix, run_load

R = PlanPath.Response


def test_concurrent_clients_every_request_answered_no_update_lost_or_doubled(domain_id, work):
    mix, scene = load_mix("free.yaml", timeout_s=5.0, invalid_share=0.3, seed=7)
    report = run_load(work, domain_id, mix, scene, requests=60, minutes=None, clients=4, seed=7)
    print("\n" + format_load(report))
    assert report.sent == report.answered == 60, report.unanswered
    assert report.unexpected == [], report.unexpected
    assert report.node_died is None and report.exit_code == 0
    assert len(report.learn_acks) >= 15, "too few learning updates to test serialisation"
    # Independent of the report's own bookkeeping: the file against the acknowledged steps.
    saved = load_matrix(work / "load_matrix.json")
    acks = sorted(report.learn_acks)
    assert acks == list(range(1, len(acks) + 1)), f"every step exactly once: {acks}"
    assert saved.step == len(acks) and len(saved.history) == saved.step
    assert report.failures() == []
    assert report.codes[R.INVALID_ROBOT_STATE] > 0 and report.codes[R.SUCCESS] > 0
