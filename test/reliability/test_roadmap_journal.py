"""The roadmap write after the answer (pipeline/roadmap_writer.py): journaled before the answer, in the store after;
a killed process loses no acknowledged path, the next one adds what the store did not hold, nothing twice."""

from __future__ import annotations

import json
import random
import signal
import subprocess
import sys
import time
from pathlib import Path
from types import SimpleNamespace

import numpy as np

from aastar_ros.experience import RoadmapOptions, RoadmapStore
from aastar_ros.pipeline.roadmap_writer import JOURNAL_INFIX, RoadmapWriter, read_journal

HERE = Path(__file__).parent
REPO = HERE.parent.parent
JOINTS = [f"joint_{i}" for i in range(1, 7)]


def store_at(file):
    return RoadmapStore(file, "manutec_r2", JOINTS, RoadmapOptions(max_nodes=100000), log=lambda *a: None)


def answer(points):
    return SimpleNamespace(final_path=np.asarray(points, dtype=float), extra={})


def test_paths_reach_the_store_in_order_after_submit_and_the_journal_empties(tmp_path):
    store = store_at(tmp_path / "r.sqlite")
    logged = []
    writer = RoadmapWriter(SimpleNamespace(store=store), store.path, lambda level, text: logged.append(text))
    rng = np.random.default_rng(3)
    paths = [rng.uniform(-2.0, 2.0, (3, 6)) for _ in range(20)]
    for p in paths:
        writer.submit(answer(p))
    assert writer.near_pending(paths[-1][0], paths[-1][-1], 1e-9) or writer.pending() == 0
    assert writer.drain(10.0) and writer.pending() == 0 and writer.failed == 0, logged
    snap = store.snapshot()
    assert snap.paths_added == 20 and all(snap.holds_path(p[0], p[-1]) for p in paths)
    assert writer.path.stat().st_size == 0       # everything journaled is in the store
    assert not writer.near_pending(paths[0][0], paths[0][-1], 1.0)
    writer.close()
    assert not writer.path.exists()
    store.close()


def test_a_journal_left_by_a_dead_process_is_added_once_and_removed(tmp_path):
    store = store_at(tmp_path / "r.sqlite")
    rng = np.random.default_rng(4)
    held, missing = rng.uniform(-2.0, 2.0, (3, 6)), rng.uniform(-2.0, 2.0, (4, 6))
    store.add_path(held)
    journal = tmp_path / f"r.sqlite{JOURNAL_INFIX}999999"
    lines = [json.dumps({"path": p.tolist(), "nodes": [], "edges": []}) for p in (held, missing)]
    journal.write_text("\n".join(lines) + '\n{"path": [[0.1, 0.2')      # a torn last line: never acknowledged
    assert read_journal(journal) == ([json.loads(line) for line in lines], 1)
    logged = []
    writer = RoadmapWriter(SimpleNamespace(store=store), store.path, lambda level, text: logged.append(text))
    assert writer.recovered == 1 and not journal.exists(), logged
    snap = store.snapshot()
    assert snap.paths_added == 2 and snap.holds_path(missing[0], missing[-1])
    assert any("1 torn line" in text for text in logged), logged
    writer.close()
    store.close()


def test_a_live_processes_journal_is_left_alone(tmp_path):
    store = store_at(tmp_path / "r.sqlite")
    first = RoadmapWriter(SimpleNamespace(store=store), store.path)
    first.submit(answer(np.zeros((2, 6)) + [[0.0], [1.0]]))
    second = RoadmapWriter(SimpleNamespace(store=store), store.path, lambda *a: None)
    assert second.recovered == 0     # the first one's journal is locked: its process lives
    first.close()
    second.close()
    assert store.snapshot().paths_added == 1
    store.close()


def test_sigkill_after_acknowledgements_loses_none_of_them(tmp_path):
    """Kill a child that acknowledges paths as soon as they are journaled, 8 times; each restart adds the rest."""
    file = tmp_path / "kill.sqlite"
    rng = random.Random(11)
    acked = []
    recovered = 0
    for trial in range(8):
        child = subprocess.Popen([sys.executable, str(HERE / "journal_writer_child.py"), str(file), str(trial)],
                                 stdout=subprocess.PIPE, text=True, cwd=REPO)
        ready = child.stdout.readline().split()
        assert ready[0] == "ready", ready
        recovered += int(ready[1])
        time.sleep(rng.uniform(0.05, 0.3))
        child.send_signal(signal.SIGKILL)
        out, _ = child.communicate()
        acked += [json.loads(line[6:]) for line in out.splitlines() if line.startswith("acked ")]
    store = store_at(file)
    writer = RoadmapWriter(SimpleNamespace(store=store), store.path, lambda *a: None)   # the last kill's journal
    recovered += writer.recovered
    snap = store.snapshot()
    assert len(acked) >= 16, "too few paths acknowledged to test anything"
    assert recovered > 0, "no kill left a journaled path behind: the test did not test the journal"
    lost = [p for p in acked if not snap.holds_path(p[0], p[1])]
    assert lost == [], f"{len(lost)} of {len(acked)} acknowledged paths lost"
    assert snap.paths_added <= len(acked) + 8     # nothing added twice (a path in flight per kill at most)
    assert not list(tmp_path.glob(f"kill.sqlite{JOURNAL_INFIX}*"))[1:]    # only this writer's own journal
    writer.close()
    store.close()
