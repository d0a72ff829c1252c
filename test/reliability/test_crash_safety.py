"""The learned matrix survives SIGKILL at random moments while the node learns, and two nodes sharing one file."""

from __future__ import annotations

import os
import random
import threading
import time

from aastar_interfaces.srv import PlanPath
from aastar_ros.core import load_matrix
from aastar_ros.node.client import call
from aastar_ros.bench.soak import Clients, NodeChild, format_kills, load_mix, matrix_problems, plan_request, run_kills

R = PlanPath.Response
KILLS = 15     # `aastar soak --kills N` runs more


def test_sigkill_while_learning_never_loses_or_mixes_the_matrix(domain_id, work):
    mix, scene = load_mix("free.yaml", timeout_s=5.0, invalid_share=0.0, seed=3)
    matrix = work / "kill.json"
    report = run_kills(work, domain_id, mix, scene, KILLS, seed=11, window_s=1.5, matrix=matrix)
    print("\n" + format_kills(report))
    assert report.problems == []
    assert report.kills == KILLS and report.survived == KILLS
    assert report.acked_steps >= KILLS // 2, "too few learning steps acknowledged to test anything"
    learned, problems = matrix_problems(matrix)
    assert problems == [] and learned.step == report.file_step >= report.acked_steps
    assert not list(work.glob("kill.json.corrupt-*")), "no start-up may find the file corrupt"
    # Every node that answered continued from the file: its start-up log names the step it loaded.
    loaded = [line for f in sorted(work.glob("kill_node_*.log")) for line in f.read_text().splitlines()
              if "loaded matrix file" in line]
    assert loaded, "no node logged loading the matrix file"


def _learn_loop(client, mix, acks, stop, count=None):
    tasks = mix.tasks + [(g, s) for s, g in mix.tasks]
    k = 0
    while not stop.is_set() and (count is None or k < count):
        start, goal = tasks[k % len(tasks)]
        k += 1
        response = call(client, plan_request(start, goal, True, mix.timeout_s), mix.timeout_s + 20.0,
                                abort=stop if count is None else None)
        if response is None:
            return
        if response.error_code == R.SUCCESS:
            acks.append(int(response.learning_step))


def test_two_nodes_on_one_file_share_it_and_survive_a_kill(domain_id, work):
    mix, scene = load_mix("free.yaml", timeout_s=5.0, invalid_share=0.0, seed=4)
    matrix = work / "shared.json"
    one = NodeChild(domain_id, work / "shared_one.log", matrix, str(scene), 5.0, extra=("-r", "__ns:=/one"))
    pools = []
    two = None
    try:
        pools.append(Clients(domain_id, 1, "/one/aastar_planner/plan"))
        pools[0].connect(one)
        two = NodeChild(domain_id, work / "shared_two.log", matrix, str(scene), 5.0, extra=("-r", "__ns:=/two"))
        pools.append(Clients(domain_id, 1, "/two/aastar_planner/plan"))
        pools[1].connect(two)
        assert "shared with another running process" in two.output(), two.output()[-2000:]
        assert "shared with another" not in one.output()

        acks_one, acks_two, stop_one = [], [], threading.Event()
        t1 = threading.Thread(target=_learn_loop, args=(pools[0].clients[0], mix, acks_one, stop_one))
        t2 = threading.Thread(target=_learn_loop, args=(pools[1].clients[0], mix, acks_two, threading.Event(), 10))
        t1.start()
        t2.start()
        time.sleep(random.Random(5).uniform(1.0, 2.5))   # both learn at once, then one dies mid-stream
        one.kill()
        stop_one.set()
        t1.join(30)
        t2.join(120)
        assert not t2.is_alive()
        assert len(acks_two) == 10, "the surviving node must answer every request, the dead one's lock is gone"
        assert two.alive()
    finally:
        for pool in pools:
            pool.close()
        if one.alive():
            one.kill()
        code = two.stop() if two else 0
    assert code == 0, two.output()[-2000:]
    acks = acks_one + acks_two
    assert len(set(acks)) == len(acks), f"a learning step was acknowledged twice: {sorted(acks)}"
    learned, problems = matrix_problems(matrix)
    assert problems == []
    # The killed node may have saved one step whose answer never left it.
    assert len(acks) <= learned.step <= len(acks) + 1, (learned.step, sorted(acks))
    assert max(acks) <= learned.step
    assert sorted(acks_two) == acks_two, "one node's own steps increase"
    assert load_matrix(matrix).step == learned.step
    assert not list(work.glob("shared.json.corrupt-*"))


def test_temporary_files_of_interrupted_saves_are_removed_at_start_up(tmp_path):
    from aastar_ros.core import AdaptiveMatrix, LearningRule
    from aastar_ros.pipeline.matrix_store import MatrixStore

    matrix = tmp_path / "m.json"
    old, fresh = tmp_path / ".m.json.abc123.tmp", tmp_path / ".m.json.def456.tmp"
    for f in (old, fresh):
        f.write_text('{"format": "aastar_ros/learn')   # a torn write, as SIGKILL leaves it
    os.utime(old, (time.time() - 120, time.time() - 120))
    logged = []
    store = MatrixStore(matrix, AdaptiveMatrix.unit([0.1] * 6), LearningRule(), log=lambda lv, m: logged.append(m))
    store.close()
    assert not old.exists(), "an old temporary file is an orphan of a crash"
    assert fresh.exists(), "a recent one may belong to a save in progress elsewhere"
    assert any("removed 1 temporary file" in m for m in logged), logged
