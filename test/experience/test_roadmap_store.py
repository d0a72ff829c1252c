"""The roadmap's stores: round trips, two writers on one store, reset, caps on both backends (SQLite and
PostgreSQL, the `place` fixture of conftest.py); bad files moved aside and SIGKILL on SQLite; a foreign or bad
schema refused and an unreachable server on PostgreSQL."""

import json
import random
import signal
import sqlite3
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from aastar_ros.experience import (RoadmapOptions, RoadmapStore, RoadmapStoreError, default_roadmap_file,
                                   open_roadmap_store, roadmap_file_beside)

JOINTS = [f"joint_{i}" for i in range(1, 7)]
HERE = Path(__file__).resolve().parent
REPO = HERE.parents[1]


def store_at(path, log=None, **options):
    """A store of the manutec r2's joints; segments are not split unless max_edge_length says so."""
    options.setdefault("max_edge_length", 10.0)
    return RoadmapStore(path, "manutec_r2", JOINTS, RoadmapOptions(**options), log=log or (lambda *a: None))


def path6(*rows):
    return np.array([list(r) + [0.0] * (6 - len(r)) for r in rows], dtype=float)


def test_file_names_beside_the_matrix_and_under_ros_home(monkeypatch, tmp_path):
    assert roadmap_file_beside("/x/manutec_r2_matrix.json") == Path("/x/manutec_r2_roadmap.sqlite")
    assert roadmap_file_beside("/x/kill.json") == Path("/x/kill_roadmap.sqlite")
    monkeypatch.setenv("ROS_HOME", str(tmp_path))
    assert default_roadmap_file("manutec_r2") == tmp_path / "aastar_ros" / "manutec_r2_roadmap.sqlite"


def test_a_path_round_trips_with_ids_usage_and_counters(place):
    store = place.open()
    first = store.add_path(path6((0, 0), (1, 0), (1, 1)))
    assert first.path_nodes == (1, 2, 3) and (first.created, first.nodes, first.edges) == (3, 3, 2)
    again = store.add_path(path6((1.01, 1.0), (2, 2)), used_nodes=[2], used_edges=[(1, 2)])
    assert again.path_nodes == (3, 4) and again.created == 1   # (1.01, 1) merged into node 3
    snap = store.snapshot()
    assert (snap.tick, snap.paths_added) == (2, 2)
    assert snap.usage(3).uses == 2 and snap.usage(3).last_used == 2 and snap.usage(2).uses == 2
    assert snap.edge_usage[(1, 2)].uses == 2 and snap.edge_usage[(2, 3)].uses == 1
    assert snap.holds_path(path6((0, 0))[0], path6((2, 2))[0]) and not snap.holds_path(path6((0, 0))[0],
                                                                                       path6((5, 5))[0])
    store.close()
    back = place.open()
    snap2 = back.snapshot()
    assert np.array_equal(snap2.positions, snap.positions) and snap2.edges == snap.edges
    assert snap2.node_usage == snap.node_usage and snap2.edge_usage == snap.edge_usage
    assert (snap2.tick, snap2.paths_added, snap2.generation) == (2, 2, snap.generation)
    meta = place.meta()
    assert meta["format"] == "aastar_ros/roadmap" and json.loads(meta["joints"]) == JOINTS
    if place.backend == "sqlite":
        with sqlite3.connect(place.file) as conn:
            assert conn.execute("PRAGMA journal_mode").fetchone()[0] == "wal"
    back.close()


def test_two_stores_on_one_place_see_and_keep_each_others_paths(place):
    one, two = place.open(), place.open()
    for k in range(5):
        one.add_path(path6((k, 0), (k, 1)))
        two.add_path(path6((k, 2), (k, 3)))
    for store in (one, two):
        snap = store.snapshot()
        assert snap.paths_added == 10 and snap.node_count == 20
        assert all(snap.holds_path(path6((k, y))[0], path6((k, y + 1))[0]) for k in range(5) for y in (0, 2))
        assert store.snapshot() is snap   # nothing written since: not read again
    # One merges into a node the other added: the id is shared, not duplicated.
    assert one.add_path(path6((4, 3.01), (9, 9))).path_nodes[0] == two.snapshot().within(path6((4, 3))[0], 0.05)[0]
    assert place.count("nodes") == 21
    one.close()
    two.close()


def test_a_snapshot_with_a_max_age_looks_again_only_after_it_and_never_waits_behind_a_write(place):
    """Experience.snapshot's way (robot/experience.py SNAPSHOT_MAX_AGE_S): another store's path is seen once the
    age has passed; while this store's own write holds its mutex, the roadmap before it comes back at once."""
    import threading

    one, two = place.open(), place.open()
    one.add_path(path6((0, 0), (0, 1)))
    before = two.snapshot()
    assert before.paths_added == 1
    one.add_path(path6((1, 0), (1, 1)))
    assert two.snapshot(max_age=3600.0) is before          # looked at just now: not again
    time.sleep(0.05)
    assert two.snapshot(max_age=0.01).paths_added == 2     # older than the age: looked again, the path is seen
    seen = two.snapshot()
    one.add_path(path6((2, 0), (2, 1)))
    held, release = threading.Event(), threading.Event()

    def write_under_way():
        with two._mutex:                                   # what add_path holds through its transaction
            held.set()
            release.wait(30.0)

    writer = threading.Thread(target=write_under_way)
    writer.start()
    try:
        assert held.wait(30.0)
        time.sleep(0.02)
        assert two.snapshot(max_age=0.01) is seen          # no waiting: the roadmap before the write
    finally:
        release.set()
        writer.join(30.0)
    assert two.snapshot(max_age=0.01).paths_added == 3 and two.snapshot().paths_added == 3
    one.close()
    two.close()


def test_a_reader_never_sees_half_of_another_writers_commit(place):
    """Nodes and edges are read in one transaction: read one by one, a commit in between gave edges whose nodes
    were not read (the 50-kill soak once moved a sound file aside for it)."""
    import threading

    reader, writer = place.open(), place.open()
    stop, errors = threading.Event(), []

    def write():
        rng = np.random.default_rng(1)
        while not stop.is_set():
            writer.add_path(rng.uniform(-2, 2, (6, 6)))

    thread = threading.Thread(target=write)
    thread.start()
    reads = 0
    try:
        deadline = time.monotonic() + 3.0
        while time.monotonic() < deadline:
            try:
                snap = reader.snapshot()
            except RoadmapStoreError as exc:
                errors.append(str(exc))
                break
            reads += 1
            assert all(a in snap and b in snap for a, b in snap.edges)
            reader._data_version = None   # read again, whether or not the writer committed since
    finally:
        stop.set()
        thread.join()
    assert errors == [] and reads > 20, (errors, reads)
    assert reader.snapshot().paths_added == writer.snapshot().paths_added > 0
    reader.close()
    writer.close()


def test_a_store_that_is_not_sqlite_is_moved_aside_reported_and_replaced(tmp_path):
    file = tmp_path / "r.sqlite"
    file.write_bytes(b"this is not a database, it is a note" * 100)
    logged = []
    store = store_at(file, log=lambda level, msg: logged.append((level, msg)))
    assert len(store.quarantined) == 1 and store.quarantined[0].name.startswith("r.sqlite.corrupt-")
    assert store.quarantined[0].read_bytes().startswith(b"this is not a database")   # kept, never deleted
    assert any(level == "error" and "moved" in msg and "corrupt" in msg for level, msg in logged), logged
    assert store.add_path(path6((0, 0), (1, 1))).nodes == 2
    store.close()


def test_a_damaged_page_fails_the_integrity_check(tmp_path):
    file = tmp_path / "r.sqlite"
    store = store_at(file)
    rng = np.random.default_rng(0)
    for _ in range(60):
        store.add_path(rng.uniform(-2, 2, (4, 6)))
    store.close()
    data = bytearray(file.read_bytes())
    page = 4096
    assert len(data) > 4 * page
    data[2 * page + 8: 2 * page + 600] = bytes(range(256)) * 2 + bytes(80)   # scribble over a b-tree page
    file.write_bytes(bytes(data))
    logged = []
    back = store_at(file, log=lambda level, msg: logged.append(msg))
    assert back.quarantined and back.snapshot().node_count == 0
    assert any("unusable" in m for m in logged), logged
    back.close()


def test_bad_rows_and_meta_are_named(tmp_path):
    file = tmp_path / "r.sqlite"
    store = store_at(file)
    store.add_path(path6((0, 0), (1, 1)))
    store.close()
    with sqlite3.connect(file) as conn:
        conn.execute("UPDATE nodes SET q = ? WHERE id = 1", (b"\x00" * 8,))
    logged = []
    back = store_at(file, log=lambda level, msg: logged.append(msg))
    assert back.quarantined and any("node 1: q has 8 bytes, expected 48" in m for m in logged), logged
    back.close()
    other = tmp_path / "o.sqlite"
    store_at(other).close()
    with sqlite3.connect(other) as conn:
        conn.execute("UPDATE meta SET value = '7' WHERE key = 'version'")
    logged = []
    store_at(other, log=lambda level, msg: logged.append(msg)).close()
    assert any("format version '7' is not supported" in m for m in logged), logged


def test_a_store_follows_a_file_another_process_moved_aside(tmp_path):
    file = tmp_path / "r.sqlite"
    logged = []
    sharer = store_at(file, log=lambda level, msg: logged.append(msg))
    sharer.add_path(path6((0, 0), (1, 1)))
    for suffix in ("", "-wal", "-shm"):   # what a process that found the file unusable does
        side = file.with_name(file.name + suffix)
        if side.exists():
            side.rename(tmp_path / f"aside{suffix}")
    assert sharer.snapshot().node_count == 0, "the store went on reading the moved file"
    assert any("moved or replaced by another process" in m for m in logged), logged
    sharer.add_path(path6((2, 2), (3, 3)))
    with sqlite3.connect(file) as conn:
        assert conn.execute("SELECT COUNT(*) FROM nodes").fetchone()[0] == 2   # written to the new file
    with sqlite3.connect(tmp_path / "aside") as conn:
        assert conn.execute("SELECT COUNT(*) FROM nodes").fetchone()[0] == 2   # the moved one is as it was
    sharer.close()


def test_a_file_of_another_joint_set_is_moved_aside_as_foreign(tmp_path):
    file = tmp_path / "r.sqlite"
    store_at(file).add_path(path6((0, 0), (1, 1)))
    logged = []
    store = RoadmapStore(file, "manutec_r2", JOINTS[:5], log=lambda level, msg: logged.append(msg))
    assert store.quarantined[0].name.startswith("r.sqlite.foreign-")
    assert any("joints" in m and "joint_6" in m for m in logged), logged
    store.close()


def test_an_unusable_folder_raises_a_store_error(tmp_path):
    blocker = tmp_path / "file"
    blocker.write_text("x")
    with pytest.raises((RoadmapStoreError, OSError)):
        store_at(blocker / "r.sqlite")


def test_reset_keeps_a_backup_and_starts_a_new_generation(place):
    store = place.open()
    store.add_path(path6((0, 0), (1, 1)))
    generation = store.snapshot().generation
    other = place.open()
    backup = store.reset()
    assert backup is not None
    if place.backend == "sqlite":
        assert backup.name.startswith("r.sqlite.backup-")
    else:
        assert place.schema in backup and "_backup_" in backup
    assert place.backup_count(backup, "nodes") == 2 and place.backup_count(backup, "edges") == 1
    snap = other.snapshot()
    assert snap.node_count == 0 and snap.generation != generation and snap.paths_added == 0
    assert place.count("nodes") == 0
    # Ids are never reused, not even after a reset.
    assert store.add_path(path6((0, 0), (1, 1))).path_nodes == (3, 4)
    assert store.reset() is not None and store.reset() is None   # an empty roadmap needs no backup
    store.close()
    other.close()


def test_the_caps_evict_the_least_used_and_spare_the_new_path(place):
    store = place.open(max_nodes=10, evict_to=0.5)
    for k in range(5):
        store.add_path(path6((k, 0), (k, 1)))
    hot = store.snapshot().within(path6((0, 0))[0], 0.05)
    store.add_path(path6((0, 0), (0, 1)))   # the first path is used again
    added = store.add_path(path6((9, 0), (9, 1)))   # 12 nodes > 10: down to 5
    snap = store.snapshot()
    assert added.evicted_nodes == 7 and snap.node_count == 5 == added.nodes
    assert snap.holds_path(path6((9, 0))[0], path6((9, 1))[0]), "the path being added was evicted"
    assert snap.holds_path(path6((0, 0))[0], path6((0, 1))[0]) and hot[0] in snap
    assert not snap.holds_path(path6((1, 0))[0], path6((1, 1))[0])
    assert place.count("edges") == snap.edge_count and place.count("nodes") == snap.node_count
    store.close()


def test_a_schema_of_another_joint_set_is_refused_and_kept(pg_place):
    pg_place.open().add_path(path6((0, 0), (1, 1)))
    with pytest.raises(RoadmapStoreError, match=r"joints .*joint_6.*kept as it is"):
        pg_place.open(joints=JOINTS[:5])
    assert pg_place.count("nodes") == 2 and json.loads(pg_place.meta()["joints"]) == JOINTS
    store = pg_place.open()   # still the store of its own joint set
    assert store.snapshot().node_count == 2 and store.quarantined == []
    store.close()


def test_bad_rows_and_meta_of_a_schema_are_named_and_refused(pg_place):
    pg_place.open().add_path(path6((0, 0), (1, 1)))
    pg_place.query("UPDATE nodes SET q = %s WHERE id = 1 RETURNING id", (b"\x00" * 8,))
    with pytest.raises(RoadmapStoreError, match="node 1: q has 8 bytes, expected 48"):
        pg_place.open()
    pg_place.query("UPDATE meta SET value = '7' WHERE key = 'version' RETURNING key")
    with pytest.raises(RoadmapStoreError, match="format version '7' is not supported"):
        pg_place.open()
    assert pg_place.count("nodes") == 2   # refused, never deleted


def test_the_password_stays_out_of_names_logs_and_errors(postgres_url, pg_place):
    url = postgres_url.replace("postgres:@", "postgres:s3cret-pw@")   # the socket's trust rule ignores it
    assert "s3cret-pw" in url
    logged = []
    store = open_roadmap_store(url, "manutec_r2", JOINTS, log=lambda level, msg: logged.append(msg),
                               prefix=pg_place.prefix)
    store.add_path(path6((0, 0), (1, 1)))
    assert "s3cret-pw" not in store.path and pg_place.schema in store.path and logged
    assert not any("s3cret-pw" in m for m in logged), logged
    store.close()
    with pytest.raises(RoadmapStoreError, match="closed") as closed:
        store.snapshot()
    assert "s3cret-pw" not in str(closed.value)


def test_an_unreachable_server_raises_a_store_error_naming_host_and_database_soon():
    started = time.monotonic()
    with pytest.raises(RoadmapStoreError) as caught:
        open_roadmap_store("postgresql://fleet:s3cret-pw@127.0.0.1:1/cells", "manutec_r2", JOINTS,
                           connect_timeout_s=1.0)
    message = str(caught.value)
    assert "127.0.0.1:1/cells" in message and "cannot connect" in message and "s3cret-pw" not in message
    assert time.monotonic() - started < 5.0


def test_sigkill_while_writing_never_corrupts_the_store_or_loses_an_acknowledged_path(tmp_path):
    """Kill a child that keeps adding paths, 8 times at random moments; `aastar roadmap-bench` kills more."""
    file = tmp_path / "kill.sqlite"
    rng = random.Random(7)
    acked = []
    for trial in range(8):
        child = subprocess.Popen([sys.executable, str(HERE / "roadmap_writer_child.py"), str(file), str(trial)],
                                 stdout=subprocess.PIPE, text=True, cwd=REPO)
        assert child.stdout.readline().strip() == "ready"
        time.sleep(rng.uniform(0.0, 0.4))
        child.send_signal(signal.SIGKILL)
        out, _ = child.communicate()
        acked += [json.loads(line[6:]) for line in out.splitlines() if line.startswith("acked ")]
    logged = []
    store = store_at(file, log=lambda level, msg: logged.append((level, msg)))
    assert not store.quarantined and not list(tmp_path.glob("kill.sqlite.corrupt-*")), logged
    snap = store.snapshot()
    assert len(acked) >= 8, "too few paths acknowledged to test anything"
    lost = [p for p in acked if not snap.holds_path(p[0], p[1])]
    assert lost == [], f"{len(lost)} of {len(acked)} acknowledged paths lost"
    assert len(acked) <= snap.paths_added <= len(acked) + 8   # at most the one in flight per kill
    with sqlite3.connect(file) as conn:
        assert conn.execute("PRAGMA integrity_check").fetchone()[0] == "ok"
    store.close()
