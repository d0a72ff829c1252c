"""Two planner nodes share one roadmap on a real PostgreSQL server: node A (its own process and ROS domain) solves
the table task set, node B (another process, another domain, its own scene copy with the tall box moved 2 cm)
answers the same tasks from the shared roadmap where its own checks allow, and every answer of B is checked again
densely in B's scene (aastar_ros/node/fleet_demo.py, which `aastar fleet-demo` runs with three nodes)."""

import os

from aastar_ros import paths
from aastar_ros.experience.pg_local import LocalPostgres
from aastar_ros.node.fleet_demo import run_fleet
from aastar_ros.robot.tasks import load_tasks

import ros_domains


def domain(name: str) -> int:
    """A ROS_DOMAIN_ID from the run's domain and a name (as test/node/node_harness.module_domain_id)."""
    return ros_domains.claim(name)


def test_node_b_answers_node_as_tasks_from_the_shared_roadmap_and_never_collides_in_its_own_scene(tmp_path):
    assert os.environ.get("ROS_AUTOMATIC_DISCOVERY_RANGE") == "LOCALHOST"
    tasks = load_tasks(paths.config_dir() / "tasks" / "table.yaml")
    a = domain("test_fleet_nodes_a")
    b = domain("test_fleet_nodes_b")
    b = b if b != a else (a - 9) % 90 + 10
    with LocalPostgres() as server:
        answers = run_fleet(tasks, [a, b], server.url(), tmp_path, shift=0.02, fixture="box_tall", timeout=10.0,
                            print_row=lambda row: None)
    by_node = {k: [x for x in answers if x.node == k] for k in (0, 1)}
    assert len(by_node[0]) == len(by_node[1]) == len(tasks.tasks)
    assert all(x.code == "SUCCESS" and x.valid for x in answers), [x for x in answers if not x.valid]
    assert all(x.answered_by != "roadmap" for x in by_node[0])   # A started from an empty store
    reused = [x.task for x in by_node[1] if x.answered_by == "roadmap"]
    assert len(reused) >= 2, f"node B answered only {reused} from the shared roadmap"


def test_a_fleet_node_keeps_answering_with_the_server_killed_reports_it_and_writes_its_queue_later(tmp_path):
    """The server SIGKILLed under a running node: plans still answer (from the copy), the answers and /diagnostics
    say degraded, and after the restart the paths answered meanwhile reach the store."""
    import threading
    import time

    from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus

    from aastar_interfaces.srv import PlanPath
    from aastar_ros.node.client import call, connect, spinning_node
    from aastar_ros.node.conversions import joint_state
    from aastar_ros.node.fleet_demo import start_node, wait_for_paths

    tasks = load_tasks(paths.config_dir() / "tasks" / "table.yaml")
    d = domain("test_fleet_nodes_fault")
    joints = [f"joint_{i}" for i in range(1, 7)]
    with LocalPostgres() as server:
        node = start_node(0, d, server.url(), tasks.scene_path, tmp_path, 10.0)
        try:
            with spinning_node("fleet_fault_client", d) as client_node:
                seen, lock = [], threading.Lock()

                def on_diagnostics(msg):
                    with lock:
                        seen.extend((s.name, s.level, s.message) for s in msg.status)

                client_node.create_subscription(DiagnosticArray, "/diagnostics", on_diagnostics, 10)
                client = client_node.create_client(PlanPath, "/aastar_planner/plan")
                connect(client, 90.0, lambda: None if node.alive() else node.tail())

                def ask(task):
                    return call(client, PlanPath.Request(start=joint_state(joints, task.start),
                                                         goal=joint_state(joints, task.goal), timeout=10.0), 60.0)

                first = [ask(t) for t in tasks.tasks[:2]]
                assert all(r.error_code == PlanPath.Response.SUCCESS for r in first), [r.message for r in first]
                assert wait_for_paths(server.url(), 2, 30.0) == 2
                server.kill()
                during = [ask(t) for t in tasks.tasks[2:]]
                assert all(r is not None and r.error_code == PlanPath.Response.SUCCESS for r in during)
                deadline = time.monotonic() + 20.0
                while time.monotonic() < deadline:
                    with lock:
                        if any(level == DiagnosticStatus.WARN and "roadmap store" in name and "degraded" in message
                               for name, level, message in seen):
                            break
                    time.sleep(0.1)
                else:
                    raise AssertionError(f"no degraded roadmap store on /diagnostics: {seen[-4:]}")
                late = ask(tasks.tasks[0])   # asked again while the server is away: answered, and says so
                assert late.error_code == PlanPath.Response.SUCCESS and "roadmap store degraded" in late.message
                server.start()
                assert wait_for_paths(server.url(), 2 + len(during) + 1, 30.0) == 2 + len(during) + 1
        finally:
            node.stop()
        assert "roadmap store degraded" in node.log_path.read_text()
