"""The roadmap on disk: one SQLite file per robot and joint set, shared safely by threads and processes.

Schema (format "aastar_ros/roadmap", version 1)::

    meta(key TEXT PRIMARY KEY, value TEXT)       format, version, robot, joints (JSON), dof, generation,
                                                 tick, paths_added, created
    nodes(id INTEGER PRIMARY KEY AUTOINCREMENT,  q: dof float64 values, little-endian (ids are never reused)
          q BLOB, uses, last_used, created)
    edges(a, b REFERENCES nodes ON DELETE CASCADE, length REAL [rad], uses, last_used, created,
          PRIMARY KEY (a, b), CHECK (a < b))

`tick` counts the transactions that added a path; `last_used` and `created` are ticks. Every addition is one
transaction (BEGIN IMMEDIATE ... COMMIT) in WAL mode with synchronous=FULL: a SIGKILL or a power cut at any
moment leaves the last committed state, so at most the addition in flight is lost and the file is never
mixed. Writers of several processes take turns (SQLite's write lock, busy timeout); before writing, a store
re-reads the file when another connection changed it (PRAGMA data_version), so no addition is overwritten.

At opening (under `<file>.lock`, so that processes never quarantine a file at once) the file is checked
(PRAGMA quick_check, the foreign keys, the meta fields, every row); a file that fails is moved aside to
`<file>.corrupt-<UTC time>` (with its -wal and -shm), a file of another robot or joint set to
`<file>.foreign-<UTC time>`, reported through `log`, and a fresh store starts.
"""

from __future__ import annotations

import logging
import math
import os
import sqlite3
import threading
import time
import uuid
from contextlib import contextmanager
from pathlib import Path
from typing import Callable, Iterable, Sequence

import numpy as np

from ..core.persistence import aside_name, exclusive_lock, utc_stamp
from .errors import RoadmapStoreError
from .roadmap import Roadmap, RoadmapOptions
from .rows import (FORMAT, VERSION, Added, Foreign, check_meta, new_meta, opened, plan_addition,
                   recent_or_refreshed, roadmap_of)
SCHEMA = """
CREATE TABLE IF NOT EXISTS meta (key TEXT PRIMARY KEY, value TEXT NOT NULL);
CREATE TABLE IF NOT EXISTS nodes (
    id INTEGER PRIMARY KEY AUTOINCREMENT,
    q BLOB NOT NULL,
    uses INTEGER NOT NULL DEFAULT 0,
    last_used INTEGER NOT NULL DEFAULT 0,
    created INTEGER NOT NULL DEFAULT 0
);
CREATE TABLE IF NOT EXISTS edges (
    a INTEGER NOT NULL REFERENCES nodes(id) ON DELETE CASCADE,
    b INTEGER NOT NULL REFERENCES nodes(id) ON DELETE CASCADE,
    length REAL NOT NULL,
    uses INTEGER NOT NULL DEFAULT 0,
    last_used INTEGER NOT NULL DEFAULT 0,
    created INTEGER NOT NULL DEFAULT 0,
    PRIMARY KEY (a, b),
    CHECK (a < b)
) WITHOUT ROWID;
CREATE INDEX IF NOT EXISTS edges_b ON edges(b);
"""


def default_roadmap_file(robot_name: str) -> Path:
    """Return $ROS_HOME/aastar_ros/<robot>_roadmap.sqlite ($ROS_HOME defaults to ~/.ros)."""
    home = os.environ.get("ROS_HOME") or os.path.join(os.path.expanduser("~"), ".ros")
    return Path(home) / "aastar_ros" / f"{robot_name}_roadmap.sqlite"


def roadmap_file_beside(matrix_file: str | os.PathLike) -> Path:
    """Return the roadmap file next to a matrix file: <name>_matrix.json -> <name>_roadmap.sqlite."""
    path = Path(matrix_file)
    stem = path.stem[:-len("_matrix")] if path.stem.endswith("_matrix") else path.stem
    return path.with_name(f"{stem}_roadmap.sqlite")


class RoadmapStore:
    """The roadmap of one robot and joint set in an SQLite file: a snapshot in memory, every change on disk.

    Args:
        path: the SQLite file (created with its folder when missing).
        robot: robot name, and joints: joint names in planning order; a file of others is moved aside.
        options: merge radius, caps and candidate edges (RoadmapOptions).
        log: callable(level, message), level one of "info", "warn", "error".
        busy_timeout_s: how long a writer waits for another process's write [s].
    """

    def __init__(self, path: str | os.PathLike, robot: str, joints: Sequence[str],
                 options: RoadmapOptions = RoadmapOptions(), log: Callable[[str, str], None] | None = None,
                 busy_timeout_s: float = 30.0):
        self.path = Path(path)
        self.robot = str(robot)
        self.joints = tuple(str(j) for j in joints)
        self.dof = len(self.joints)
        self.options = options
        self.busy_timeout_s = float(busy_timeout_s)
        self.log = log or (lambda level, msg: logging.getLogger("aastar_ros").log(
            {"info": logging.INFO, "warn": logging.WARNING, "error": logging.ERROR}[level], msg))
        self.quarantined: list[Path] = []
        self._mutex = threading.RLock()
        self._conn: sqlite3.Connection | None = None
        self._data_version = None
        self._checked = -math.inf   # time.monotonic() of the last look at the file (_refresh)
        self._inode = None
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self.lock_path = self.path.with_name(self.path.name + ".lock")
        with self._file_lock():
            self._snapshot = self._open()

    # -- opening ------------------------------------------------------------------------------------------------

    def _file_lock(self):
        return exclusive_lock(self.lock_path)

    def _connect(self) -> sqlite3.Connection:
        conn = sqlite3.connect(self.path, timeout=self.busy_timeout_s, isolation_level=None,
                               check_same_thread=False)
        try:
            mode = conn.execute("PRAGMA journal_mode=WAL").fetchone()[0]
            if str(mode).lower() != "wal":
                raise RoadmapStoreError(self.path, f"cannot use WAL mode (journal mode {mode!r})")
            conn.execute("PRAGMA synchronous=FULL")
            conn.execute("PRAGMA foreign_keys=ON")
        except BaseException:
            conn.close()
            raise
        return conn

    def _open(self, attempt: int = 0) -> Roadmap:
        """Open, check and load the file (the caller holds the file lock); move a bad file aside."""
        existed = self.path.exists() and self.path.stat().st_size > 0
        conn = None
        try:
            conn = self._connect()
            self._create(conn)
            check = conn.execute("PRAGMA quick_check").fetchall()
            if [tuple(r) for r in check] != [("ok",)]:
                raise RoadmapStoreError(self.path, f"integrity check failed: {'; '.join(str(r[0]) for r in check[:3])}")
            bad_keys = conn.execute("PRAGMA foreign_key_check").fetchall()
            if bad_keys:
                raise RoadmapStoreError(self.path, f"{len(bad_keys)} edges refer to missing nodes")
            self._conn = conn
            snapshot, version = self._read()
        except (sqlite3.DatabaseError, RoadmapStoreError) as exc:
            if conn is not None:
                conn.close()
            self._conn = None
            if attempt > 0:
                raise RoadmapStoreError(self.path, f"a fresh store cannot be created: {exc}") from exc
            foreign = isinstance(exc, Foreign)
            problem = exc.problem if isinstance(exc, RoadmapStoreError) else f"not a readable SQLite file ({exc})"
            moved = self._move_aside("foreign" if foreign else "corrupt")
            self.log("error", f"roadmap file unusable: {problem}; moved {self.path} aside to {moved} (kept) "
                               "and starting an empty roadmap")
            return self._open(attempt + 1)
        self._data_version = version
        self._inode = self._file_inode()
        self.log("info", opened(self.path, snapshot, existed))
        return snapshot

    def _create(self, conn: sqlite3.Connection) -> None:
        """Create the schema and the meta rows of a new file; check the meta rows of an existing one."""
        tables = {r[0] for r in conn.execute("SELECT name FROM sqlite_master WHERE type = 'table'")}
        if "meta" not in tables:
            if tables - {"sqlite_sequence"}:
                raise RoadmapStoreError(self.path, f"an SQLite file, but not a roadmap (tables {sorted(tables)})")
            conn.execute("BEGIN IMMEDIATE")
            try:
                for statement in SCHEMA.split(";"):
                    if statement.strip():
                        conn.execute(statement)
                meta = new_meta(self.robot, self.joints, uuid.uuid4().hex, utc_stamp())
                conn.executemany("INSERT OR IGNORE INTO meta (key, value) VALUES (?, ?)", meta.items())
                conn.execute("COMMIT")
            except BaseException:
                conn.execute("ROLLBACK")
                raise
        meta = dict(conn.execute("SELECT key, value FROM meta").fetchall())
        check_meta(meta, self.robot, self.joints, lambda problem: RoadmapStoreError(self.path, problem),
                   lambda problem: Foreign(self.path, problem))

    def _move_aside(self, kind: str) -> Path:
        moved = aside_name(self.path, kind)
        if self.path.exists():
            os.replace(self.path, moved)
        for suffix in ("-wal", "-shm"):
            side = self.path.with_name(self.path.name + suffix)
            if side.exists():
                os.replace(side, moved.with_name(moved.name + suffix))
        self.quarantined.append(moved)
        return moved

    def _file_inode(self) -> int | None:
        try:
            return os.stat(self.path).st_ino
        except FileNotFoundError:
            return None

    def _follow_file(self) -> None:
        """Reopen the path when another process moved the file aside (the caller holds the mutex).

        The open connection would go on reading and writing the moved file; a store shared by several processes
        follows the one that found the file unusable.
        """
        if self._conn is None or self._file_inode() == self._inode:
            return
        self.log("warn", f"roadmap file {self.path} was moved or replaced by another process: reopening it")
        self._conn.close()
        self._conn = None
        with self._file_lock():
            self._snapshot = self._open()

    def _version(self) -> int:
        return int(self._conn.execute("PRAGMA data_version").fetchone()[0])

    def _read(self) -> tuple[Roadmap, int]:
        """Return (snapshot, data_version) from one read transaction (or the write transaction under way).

        Its statements see one state of the file: read one by one, the nodes and the edges of another process's
        commit in between would not match. The version is taken first, so that the state read is at least as new.
        """
        conn = self._conn
        own = not conn.in_transaction
        if own:
            conn.execute("BEGIN")
        try:
            version = self._version()
            snapshot = self._load()
        finally:
            if own and conn.in_transaction:
                conn.execute("COMMIT")
        return snapshot, version

    def _load(self) -> Roadmap:
        """Read the whole file into a snapshot; raise RoadmapStoreError naming the first bad row."""
        conn = self._conn
        meta = dict(conn.execute("SELECT key, value FROM meta").fetchall())
        return roadmap_of(meta, conn.execute("SELECT id, q, uses, last_used FROM nodes"),
                          conn.execute("SELECT a, b, length, uses, last_used FROM edges"), self.dof, self.options,
                          lambda problem: RoadmapStoreError(self.path, problem))

    # -- use ----------------------------------------------------------------------------------------------------

    def close(self) -> None:
        """Close the connection (a committed state is on disk already)."""
        with self._mutex:
            if self._conn is not None:
                self._conn.close()
                self._conn = None

    def _need(self) -> sqlite3.Connection:
        if self._conn is None:
            raise RoadmapStoreError(self.path, "the store is closed")
        return self._conn

    def _refresh(self) -> None:
        """Re-read the file if another connection committed since (the caller holds the mutex)."""
        self._need()
        if not self._conn.in_transaction:
            self._follow_file()
        if self._version() != self._data_version:
            self._snapshot, self._data_version = self._read()
        self._checked = time.monotonic()

    def snapshot(self, max_age: float = 0.0) -> Roadmap:
        """Return the current roadmap (re-read when another process changed the file).

        max_age [s]: when the file was last looked at less than this long ago, or this store's own write is under way
        in another thread, the roadmap as last read or written, without looking at the file (and without waiting).
        """
        return recent_or_refreshed(self, max_age, self._refresh)

    @property
    def cached(self) -> Roadmap:
        """Return the snapshot as last read or written, without looking at the file."""
        return self._snapshot

    @contextmanager
    def _write(self):
        self._need()
        self._follow_file()
        conn = self._need()
        conn.execute("BEGIN IMMEDIATE")
        try:
            self._refresh()
            yield conn
            conn.execute("COMMIT")
        except BaseException:
            if conn.in_transaction:
                conn.execute("ROLLBACK")
            raise

    def add_path(self, path, used_nodes: Iterable[int] = (), used_edges: Iterable[tuple[int, int]] = ()) -> Added:
        """Add a solved path (n, dof) [rad]: merge its points, store its motions as edges, evict above the caps.

        used_nodes, used_edges: roadmap nodes and edges the answer came through; their usage is counted too.
        The addition is committed before this returns. Raises RoadmapStoreError / sqlite3.Error on a failed write.
        """
        with self._mutex, self._write() as conn:
            def insert(points, tick):
                return [int(conn.execute("INSERT INTO nodes (q, uses, last_used, created) VALUES (?, 1, ?, ?)",
                                         (np.asarray(q, dtype="<f8").tobytes(), tick, tick)).lastrowid)
                        for q in points]

            step = plan_addition(self._snapshot, path, self.options, used_nodes, used_edges, insert)
            tick = step.tick
            conn.executemany("UPDATE nodes SET uses = uses + 1, last_used = ? WHERE id = ?",
                             [(tick, i) for i in step.node_updates])
            conn.executemany("INSERT INTO edges (a, b, length, uses, last_used, created) VALUES (?, ?, ?, 1, ?, ?)",
                             [(a, b, length, tick, tick) for (a, b), length in step.edge_rows])
            conn.executemany("UPDATE edges SET uses = uses + 1, last_used = ? WHERE a = ? AND b = ?",
                             [(tick, a, b) for a, b in step.edge_updates])
            if step.gone_nodes:
                conn.executemany("DELETE FROM nodes WHERE id = ?", [(i,) for i in sorted(step.gone_nodes)])
            if step.gone_edges:
                conn.executemany("DELETE FROM edges WHERE a = ? AND b = ?", sorted(step.gone_edges))
            conn.executemany("UPDATE meta SET value = ? WHERE key = ?",
                             [(str(tick), "tick"), (str(step.new.paths_added), "paths_added")])
        self._snapshot = step.new
        return step.added

    def reset(self) -> Path | None:
        """Empty the roadmap (a new generation); return the backup copy of the old content (or None if empty)."""
        with self._mutex:
            self._refresh()
            backup = None
            if self._snapshot.node_count:
                backup = aside_name(self.path, "backup")
                target = sqlite3.connect(backup)
                try:
                    self._need().backup(target)
                finally:
                    target.close()
            with self._write() as conn:
                conn.execute("DELETE FROM edges")
                conn.execute("DELETE FROM nodes")
                generation = uuid.uuid4().hex
                conn.executemany("UPDATE meta SET value = ? WHERE key = ?",
                                 [("0", "tick"), ("0", "paths_added"), (generation, "generation")])
            self._snapshot = Roadmap(self.dof, tick=0, generation=generation, options=self.options)
            return backup
