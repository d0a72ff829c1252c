"""The roadmap of a fleet node: the PostgreSQL store behind a worker thread, so a plan never waits on the server.

A plan reads the copy in memory (`snapshot()` never touches the network); the worker keeps that copy current
by polling the store's revision every `poll_s` and reading only the rows that changed (pg_store's change feed).
An addition is handed to the worker, which writes it with an idempotency key; the caller waits at most
`db_timeout_s` for the commit. When the commit is not back by then (the server is away, slow or partitioned),
the addition is appended to a local spool file (flushed and fsync'ed) before add_path returns Added(queued=True):
it is then acknowledged as queued, and the worker writes it when the server is back, in the order of the
additions, at most once (a retry of a write whose commit was lost is a no-op: its key is stored). At start-up the
spool's entries not marked done are queued first, so a node restart loses nothing it acknowledged.

While the server cannot be reached the store is degraded: reported once per change through `log`, in `status()`
and in `Added.queued`; the node answers from its last copy. The copy is also kept on the node's disk (LocalCopy,
`copy_file`): a thread of its own writes it behind (when the copy changed, at most every `copy_s`, and at
close), so a node that starts while the server is away loads it and answers from the fleet's experience as it
last saw it (no copy file, or one moved aside: an empty roadmap). The file names the store it is a copy of (server and database,
schema, robot, joints) and carries its generation: a copy of another store is moved aside; when the server is
back, the copy is replaced by the server's state (a reset meanwhile: another generation, the old rows are gone)
and the queued paths are written with their keys (none twice). A spool line torn by a crash is skipped and
reported; a spool with bad lines is copied aside (kept).
"""

from __future__ import annotations

import fcntl
import itertools
import json
import os
import shutil
import threading
import time
import uuid
from collections import deque
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable, Iterable, Sequence

import numpy as np

from ..core.errors import InvalidInputError
from ..core.persistence import aside_name, write_atomically
from .errors import RoadmapStoreError
from .pg_store import DEFAULT_PREFIX, PostgresRoadmapStore, StoreUnavailable, describe_url, schema_name
from .roadmap import GrownIndex, Roadmap, RoadmapOptions
from .rows import Added


@dataclass
class _Entry:
    """One addition on its way to the server."""

    key: str
    path: np.ndarray
    used_nodes: tuple
    used_edges: tuple
    generation: str
    spooled: bool = False
    fresh: bool = False   # never tried in a transaction (nor from a spool): may join one without a key check
    done: threading.Event = field(default_factory=threading.Event)
    result: Added | None = None
    error: str | None = None

    def line(self) -> str:
        return json.dumps({"key": self.key, "path": self.path.tolist(), "used_nodes": list(self.used_nodes),
                           "used_edges": [list(e) for e in self.used_edges], "generation": self.generation})


class Spool:
    """An append-only file of queued additions and their done marks (JSON lines), held by one process."""

    def __init__(self, path: str | os.PathLike, log: Callable[[str, str], None]):
        self.path = Path(path)
        self.log = log
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._fd = os.open(self.path, os.O_RDWR | os.O_CREAT | os.O_APPEND, 0o600)
        try:
            fcntl.flock(self._fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            os.close(self._fd)
            raise RoadmapStoreError(self.path, "the spool file is held by another running node; give each node "
                                               "its own (experience.spool)") from None
        self._lock = threading.Lock()
        self.lines = 0

    def pending(self, dof: int) -> list[_Entry]:
        """Return the entries not marked done, in order; report and copy aside a spool with bad lines."""
        def entry(item):
            q = np.asarray(item["path"], dtype=float)
            if q.ndim != 2 or q.shape[1] != dof or not np.all(np.isfinite(q)):
                raise ValueError(f"path of shape {q.shape}")
            return _Entry(str(item["key"]), q, tuple(int(i) for i in item["used_nodes"]),
                          tuple((int(a), int(b)) for a, b in item["used_edges"]), str(item.get("generation", "")),
                          spooled=True)

        return self.read(entry)

    def read(self, parse: Callable[[dict], object], what: str = "roadmap spool") -> list:
        """Return parse(line) of the lines not marked done (each has a "key"), in order; report and copy aside
        a spool with bad lines (parse raises ValueError, KeyError or TypeError for a bad one)."""
        with open(self.path, "r", encoding="utf-8", errors="replace") as f:
            raw = f.read().split("\n")
        entries, done, bad = {}, set(), []
        for n, text in enumerate(raw, 1):
            if not text.strip():
                continue
            try:
                item = json.loads(text)
                if "done" in item:
                    done.add(str(item["done"]))
                    continue
                entries[str(item["key"])] = parse(item)
            except (ValueError, KeyError, TypeError) as exc:
                bad.append((n, str(exc)))
        self.lines = sum(1 for t in raw if t.strip())
        if bad:
            numbered = [n for n, t in enumerate(raw, 1) if t.strip()]
            last = len(numbered)
            torn = len(bad) == 1 and bad[0][0] == numbered[-1]
            copy = aside_name(self.path, "corrupt")
            shutil.copy2(self.path, copy)
            self.log("error", f"{what} {self.path}: {len(bad)} unreadable line(s) (first: line {bad[0][0]}, "
                              f"{bad[0][1]}){' - a write torn by a crash' if torn else ''}; copied to {copy} "
                              f"(kept); the {len(entries)} readable entries of {last} lines are used")
        return [e for k, e in entries.items() if k not in done]

    def _append(self, text: str) -> None:
        with self._lock:
            os.write(self._fd, (text + "\n").encode())
            os.fsync(self._fd)
            self.lines += 1

    def add(self, entry) -> None:
        """Append a queued entry (its `line()`; durable when this returns)."""
        self._append(entry.line())
        entry.spooled = True

    def mark_done(self, *keys: str) -> None:
        """Mark entries done (one append, one fsync)."""
        self._append("\n".join(json.dumps({"done": key}) for key in keys))

    def clear(self) -> None:
        """Empty the file (every entry in it is done)."""
        with self._lock:
            os.ftruncate(self._fd, 0)
            os.fsync(self._fd)
            self.lines = 0

    def close(self) -> None:
        with self._lock:
            if self._fd is not None:
                os.close(self._fd)   # releases the flock
                self._fd = None


#: The local copy's file format (LocalCopy).
COPY_FORMAT = "aastar_ros/roadmap-copy"
COPY_VERSION = 1


class LocalCopy:
    """The fleet node's copy of the shared roadmap on its own disk, for a start while the server is away.

    One NumPy .npz file (no pickles): `meta` (JSON: format, version, the store it is a copy of - server and
    database, schema, robot, joints - its generation, tick, paths_added, the revision read and the time written)
    and the rows (ids, positions, usage, edges). Written atomically as the matrix file is: a temporary file in the
    same folder, flushed and fsync'ed, renamed over the old one, the folder fsync'ed; a crash leaves the old copy
    or the new one. A file that cannot be read is moved aside (`.corrupt-<UTC time>`), a copy of another store
    (`.foreign-<UTC time>`), both reported and kept."""

    def __init__(self, path: str | os.PathLike, identity: dict, options: RoadmapOptions,
                 log: Callable[[str, str], None]):
        self.path = Path(path)
        self.identity = dict(identity)
        self.options = options
        self.log = log
        self.quarantined: list[Path] = []

    def save(self, roadmap: Roadmap, revision: int | None) -> None:
        """Write `roadmap` (as of `revision`) over the file, atomically."""
        ids = roadmap.ids.astype(np.int64)
        edges = sorted(roadmap.edges)
        nu = [roadmap.node_usage.get(int(i)) for i in ids.tolist()]
        eu = [roadmap.edge_usage.get(k) for k in edges]
        meta = dict(format=COPY_FORMAT, version=COPY_VERSION, **self.identity, generation=roadmap.generation,
                    tick=roadmap.tick, paths_added=roadmap.paths_added, revision=revision, written=time.time())
        arrays = dict(
            meta=np.array(json.dumps(meta)), ids=ids, positions=roadmap.positions.astype(float),
            node_uses=np.array([u.uses if u else 0 for u in nu], dtype=np.int64),
            node_last=np.array([u.last_used if u else 0 for u in nu], dtype=np.int64),
            edges=np.array(edges, dtype=np.int64).reshape(-1, 2),
            lengths=np.array([roadmap.edges[k] for k in edges], dtype=float),
            edge_uses=np.array([u.uses if u else 0 for u in eu], dtype=np.int64),
            edge_last=np.array([u.last_used if u else 0 for u in eu], dtype=np.int64))
        write_atomically(self.path, lambda handle: np.savez(handle, **arrays))

    def _move_aside(self, kind: str, problem: str, then: str) -> None:
        moved = aside_name(self.path, kind)
        os.replace(self.path, moved)
        self.quarantined.append(moved)
        self.log("error", f"roadmap copy {self.path}: {problem}; moved aside to {moved} (kept); {then}")

    def load(self, dof: int) -> tuple[Roadmap, dict] | None:
        """Return (roadmap, meta) of the file, or None when there is none or it was moved aside (reported)."""
        from .roadmap import Usage

        if not self.path.exists():
            return None
        try:
            with np.load(self.path, allow_pickle=False) as data:
                meta = json.loads(str(data["meta"]))
                if meta.get("format") != COPY_FORMAT or meta.get("version") != COPY_VERSION:
                    raise ValueError(f"not a roadmap copy of version {COPY_VERSION} "
                                     f"(format {meta.get('format')!r}, version {meta.get('version')!r})")
                ids, positions = data["ids"], data["positions"]
                edges, lengths = data["edges"], data["lengths"]
                if positions.shape != (len(ids), dof) or not np.all(np.isfinite(positions)):
                    raise ValueError(f"positions of shape {positions.shape} for {len(ids)} nodes of {dof} joints")
                if edges.shape != (len(lengths), 2) or not np.all(np.isfinite(lengths)):
                    raise ValueError(f"edges of shape {edges.shape} for {len(lengths)} lengths")
                nodes = {int(i): positions[r] for r, i in enumerate(ids.tolist())}
                node_usage = {int(i): Usage(int(u), int(t)) for i, u, t in
                              zip(ids.tolist(), data["node_uses"].tolist(), data["node_last"].tolist())}
                keys = [(int(a), int(b)) for a, b in edges.tolist()]
                edge_usage = {k: Usage(int(u), int(t)) for k, u, t in
                              zip(keys, data["edge_uses"].tolist(), data["edge_last"].tolist())}
                roadmap = Roadmap(dof, nodes, dict(zip(keys, lengths.tolist())), node_usage, edge_usage,
                                  int(meta["tick"]), str(meta["generation"]), int(meta["paths_added"]),
                                  self.options)
        except Exception as exc:  # noqa: BLE001 - any unreadable file: zip, JSON, shapes, an edge without a node
            self._move_aside("corrupt", f"unreadable ({type(exc).__name__}: {exc})", "starting with an empty copy")
            return None
        other = {k: (meta.get(k), v) for k, v in self.identity.items() if meta.get(k) != v}
        if other:
            said = ", ".join(f"{k} {a!r}, not {b!r}" for k, (a, b) in other.items())
            self._move_aside("foreign", f"a copy of another store ({said})", "starting with an empty copy")
            return None
        return roadmap, meta


class FleetRoadmapStore:
    """A fleet node's roadmap: PostgresRoadmapStore written and polled by a worker; plans never wait on it.

    Args:
        url, robot, joints, options, log, prefix: as PostgresRoadmapStore.
        spool: the local file of queued additions (None: in memory only; a node restart then loses the queue).
        db_timeout_s: the longest add_path waits for the commit before it queues the addition [s]; 0 = never
            waits: every addition is spooled (durable locally) and written behind the answer.
        poll_s: the worker's interval between two looks at the revision [s]: another node's path is seen
            within about poll_s plus the read of its rows.
        retry_s: the interval between two attempts while the server is away [s].
        batch: queued additions written in one transaction at most (they queue up when the plans answer faster
            than one commit each; after a failed write, one at a time until one succeeds).
        connect_timeout_s, statement_timeout_s: as PostgresRoadmapStore (the worker's waits, never a plan's).
        copy_file: the local copy of the roadmap (LocalCopy; None: none, a start while the server is away then
            starts empty). A thread of its own writes it when the copy changed, at most every `copy_s` [s], and close()
            at the end; a start that cannot reach the server within connect_timeout_s loads it.
    """

    def __init__(self, url: str, robot: str, joints: Sequence[str], options: RoadmapOptions = RoadmapOptions(),
                 log: Callable[[str, str], None] | None = None, spool: str | os.PathLike | None = None,
                 db_timeout_s: float = 0.0, poll_s: float = 0.2, retry_s: float = 0.5,
                 connect_timeout_s: float = 2.0, statement_timeout_s: float = 5.0, batch: int = 32,
                 copy_file: str | os.PathLike | None = None, copy_s: float = 5.0, **store_options):
        import logging

        self.log = log or (lambda level, msg: logging.getLogger("aastar_ros").log(
            {"info": logging.INFO, "warn": logging.WARNING, "error": logging.ERROR}[level], msg))
        if not (0 <= db_timeout_s < 3600):
            raise ValueError(f"db_timeout_s must be a time >= 0 s (0: every addition spooled, written behind), "
                             f"got {db_timeout_s!r}")
        for name, value in (("poll_s", poll_s), ("retry_s", retry_s), ("copy_s", copy_s)):
            if not (value > 0 and value < 3600):
                raise ValueError(f"{name} must be a time > 0 s, got {value!r}")
        self.robot, self.joints, self.options = str(robot), tuple(joints), options
        self.dof = len(self.joints)
        self.db_timeout_s, self.poll_s, self.retry_s = float(db_timeout_s), float(poll_s), float(retry_s)
        #: Queued additions written in one transaction at most (one lock turn and one commit for all).
        self.batch = int(batch)
        self._args = (url, robot, joints, options)
        self._kwargs = dict(store_options, connect_timeout_s=connect_timeout_s,
                            statement_timeout_s=statement_timeout_s, log=self.log)
        server, _ = describe_url(url)
        self.quarantined: list = []
        self._queue: deque[_Entry] = deque()
        self._wake = threading.Condition()
        self._closed = False
        self.degraded: str | None = None
        self.stored = self.duplicates = self.queued_total = 0
        self.spool = Spool(spool, self.log) if spool is not None else None
        schema = store_options.get("schema") or schema_name(store_options.get("prefix", DEFAULT_PREFIX), self.robot)
        self.copy = None if copy_file is None else LocalCopy(
            copy_file, {"server": server, "schema": schema, "robot": self.robot, "joints": list(self.joints)},
            options, self.log)
        self.copy_s = float(copy_s)
        #: Where the copy plans read came from: "server", the local copy loaded at a start without the server, or
        #: "empty" (a start without the server and without a usable local copy).
        self.copy_from = "server"
        self._loaded_generation: str | None = None
        self._store: PostgresRoadmapStore | None = None
        try:
            self._store = PostgresRoadmapStore(*self._args, **self._kwargs)
            self.path = self._store.path
            self._snapshot = self._store.cached
        except StoreUnavailable as exc:
            self.path = f"{server} schema {schema} (not reached yet)"
            self._snapshot = Roadmap(self.dof, options=options)
            self.copy_from = "empty"
            loaded = self.copy.load(self.dof) if self.copy is not None else None
            if loaded is not None:
                self._snapshot, meta = loaded
                if self._snapshot.node_count:
                    self._snapshot._kdtree()   # its kd-tree, here, not in a plan
                self._loaded_generation = self._snapshot.generation
                stamp = time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime(float(meta.get("written", 0))))
                self.copy_from = (f"local copy {self.copy.path} (revision {meta.get('revision')}, written "
                                  f"{stamp})")
            self._set_degraded(exc.problem)
            if loaded is not None:
                self.log("warn", f"roadmap store {self.path} not reached at start-up: plans use the {self.copy_from}: "
                                 f"{self._snapshot.node_count} nodes, {self._snapshot.edge_count} edges, "
                                 f"{self._snapshot.paths_added} paths added; it is replaced by the server's state "
                                 "when the server is back")
        except BaseException:
            if self.spool is not None:
                self.spool.close()
            raise
        if self.spool is not None:
            backlog = self.spool.pending(self.dof)
            if backlog:
                self.log("info", f"roadmap spool {self.spool.path}: {len(backlog)} queued path(s) from before, "
                                 "written first")
            self._queue.extend(backlog)
        self._saved = self._snapshot     # the copy as last written to the local copy file
        self._saved_at = time.monotonic()
        self._copy_failed = False
        self._copy_lock = threading.Lock()   # one write of the local copy at a time
        self._worker = threading.Thread(target=self._work, name="aastar-roadmap-store", daemon=True)
        self._worker.start()
        self._copier = None
        if self.copy is not None:   # its own thread: a write of a large copy never holds up the worker's writes
            self._copier = threading.Thread(target=self._copy_work, name="aastar-roadmap-copy", daemon=True)
            self._copier.start()

    # -- what a plan uses ---------------------------------------------------------------------------------------

    def snapshot(self, max_age: float = 0.0) -> Roadmap:
        """Return the copy in memory (never waits on the server; the worker keeps it current; max_age is not
        needed)."""
        return self._snapshot

    @property
    def cached(self) -> Roadmap:
        return self._snapshot

    def status(self) -> dict:
        """Return the store's state: degraded (reason or None), queued additions, stored, duplicates skipped."""
        return {"degraded": self.degraded, "queued": len(self._queue), "stored": self.stored,
                "duplicates": self.duplicates, "revision": None if self._store is None else self._store.revision,
                "copy": self.copy_from}

    def add_path(self, path, used_nodes: Iterable[int] = (), used_edges: Iterable[tuple[int, int]] = (),
                 key: str | None = None) -> Added:
        """Hand the path to the worker; return its Added when committed within db_timeout_s, else queue it
        durably (the spool) and return Added(queued=True). key: the addition's idempotency key (default a fresh
        random one); an addition whose key is stored already is not stored again (Added.duplicate). Raises
        InvalidInputError for a malformed path."""
        path = np.array(path, dtype=float)
        if path.ndim != 2 or path.shape[1] != self.dof or len(path) == 0:
            raise InvalidInputError(f"a path must have shape (n, {self.dof}), got {path.shape}")
        if not np.all(np.isfinite(path)):
            raise InvalidInputError("a path has a non-finite value")
        entry = _Entry(uuid.uuid4().hex if key is None else str(key), path, tuple(int(i) for i in used_nodes),
                       tuple((int(a), int(b)) for a, b in used_edges), self._snapshot.generation, fresh=True)
        with self._wake:
            if self._closed:
                raise RoadmapStoreError(self.path, "the store is closed")
            self._queue.append(entry)
            self._wake.notify_all()
        if entry.done.wait(0.0 if self.degraded else self.db_timeout_s):   # known away: queued at once
            return self._outcome(entry)
        with self._wake:   # the worker marks done under this lock: spooled exactly when still pending
            if not entry.done.is_set():
                if self.spool is not None:
                    self.spool.add(entry)
                self.queued_total += 1
        if entry.done.is_set():
            return self._outcome(entry)
        snap = self._snapshot
        return Added((), 0, 0, 0, snap.node_count, snap.edge_count, queued=True)

    def _outcome(self, entry: _Entry) -> Added:
        if entry.error is not None:
            raise RoadmapStoreError(self.path, entry.error)
        return entry.result

    def flush(self, timeout: float) -> bool:
        """Wait until the queue is empty (True) or `timeout` [s] passed (False)."""
        end = time.monotonic() + timeout
        with self._wake:
            while self._queue and not self._closed:
                left = end - time.monotonic()
                if left <= 0:
                    return False
                self._wake.wait(min(left, 0.05))
            return not self._queue

    def reset(self):
        """Empty the shared roadmap (PostgresRoadmapStore.reset; needs the server, waits on it)."""
        store = self._store
        if store is None:
            raise RoadmapStoreError(self.path, f"the server is away ({self.degraded}); nothing was reset")
        backup = store.reset()
        self._snapshot = store.cached
        self._save_copy(force=True)   # a copy of the old generation is never loaded again
        return backup

    def close(self, drain_s: float = 0.0) -> None:
        """Stop the worker (after up to drain_s [s] of writing the queue); queued entries stay in the spool."""
        if drain_s > 0:
            self.flush(drain_s)
        with self._wake:
            self._closed = True
            self._wake.notify_all()
        self._worker.join(timeout=max(5.0, self._kwargs["statement_timeout_s"] + 1))
        if self._copier is not None:
            self._copier.join(timeout=30.0)
        with self._wake:
            if self.spool is not None:
                for entry in self._queue:
                    if not entry.spooled:
                        self.spool.add(entry)
                self.spool.close()
        self._save_copy(force=True)
        if self._store is not None:
            self._store.close()

    # -- the worker ---------------------------------------------------------------------------------------------

    def _publish(self, snapshot: Roadmap) -> None:
        """Make `snapshot` the copy plans read, its nearest-node index built first (here, not in a plan)."""
        if snapshot is not self._snapshot and snapshot.node_count and snapshot._tree is None:
            grown = GrownIndex.for_roadmap(self._snapshot, snapshot)
            if grown is not None:
                snapshot._tree = grown   # the last copy's tree and one over the rows added since
            else:
                snapshot._kdtree()   # the snapshot's kd-tree, built here and not in a plan
        self._snapshot = snapshot

    def _save_copy(self, force: bool = False) -> None:
        """Write the copy to the local copy file when it changed since the last write (at most every copy_s
        unless `force`); a failure is reported once and retried later (the copy in memory is unchanged)."""
        with self._copy_lock:
            snap, store = self._snapshot, self._store
            if self.copy is None or snap is self._saved:
                return
            if not force and time.monotonic() - self._saved_at < self.copy_s:
                return
            try:
                self.copy.save(snap, None if store is None else store.revision)
            except OSError as exc:
                if not self._copy_failed:
                    self.log("error", f"roadmap copy {self.copy.path}: cannot write it ({exc}); retried later")
                self._copy_failed = True
                self._saved_at = time.monotonic()
                return
            self._copy_failed = False
            self._saved, self._saved_at = snap, time.monotonic()

    def _copy_work(self) -> None:
        """The local copy's writer: looks every copy_s / 4 whether the copy changed (written at most every copy_s)."""
        while not self._closed:
            try:
                self._save_copy()
            except Exception as exc:  # noqa: BLE001 - the writer must outlive any one failure
                self.log("error", f"roadmap copy writer: {type(exc).__name__}: {exc}")
            self._sleep(min(self.copy_s / 4, 1.0))

    def _set_degraded(self, reason: str | None) -> None:
        if reason == self.degraded:
            return
        if reason is None:
            self.log("info", f"roadmap store {self.path} reachable again: {len(self._queue)} queued path(s) to "
                             "write, the copy in memory is brought up to date")
        elif self.degraded is None:
            self.log("warn", f"roadmap store degraded, server away: {reason}; plans use the copy in memory "
                             f"(copy from: {self.copy_from}), additions are queued"
                             + (f" in {self.spool.path}" if self.spool else " (in memory)"))
        self.degraded = reason

    def _sleep(self, seconds: float) -> None:
        with self._wake:
            if not self._closed:
                self._wake.wait(seconds)

    def _work(self) -> None:
        failures = 0
        last_poll = 0.0
        while not self._closed:
            entry = None
            try:
                if self._store is None:
                    self._store = PostgresRoadmapStore(*self._args, **self._kwargs)
                    self.path = self._store.path
                    fresh = self._store.cached
                    if self._loaded_generation is not None and fresh.generation != self._loaded_generation:
                        self.log("warn", f"roadmap store {self.path}: the server's roadmap is of another generation "
                                         "than the local copy (reset while this node was away): the copy is "
                                         "dropped, queued paths are added without their roadmap nodes")
                    self._publish(fresh)
                    self.copy_from = "server"
                    self._set_degraded(None)
                with self._wake:
                    entry = self._queue[0] if self._queue else None
                    batch = list(itertools.islice(self._queue, self.batch if failures == 0 else 1))
                if entry is not None:
                    self._write(batch, grow=failures == 0)
                    failures = 0
                    self._set_degraded(None)
                    continue
                if self.spool is not None and self.spool.lines:
                    with self._wake:
                        if not self._queue:
                            self.spool.clear()
                now = time.monotonic()
                if now - last_poll >= self.poll_s:
                    self._publish(self._store.snapshot())
                    last_poll = now
                    self._set_degraded(None)
                with self._wake:
                    if not self._queue and not self._closed:
                        self._wake.wait(max(0.0, self.poll_s - (time.monotonic() - last_poll)))
            except StoreUnavailable as exc:
                self._set_degraded(exc.problem)
                self._sleep(self.retry_s)
            except RoadmapStoreError as exc:   # e.g. a statement timeout: the server is slow, or a bad entry
                failures += 1
                self._set_degraded(exc.problem)
                if failures >= 20 and entry is not None and self._queue and self._queue[0] is entry:
                    self._give_up(entry, exc)
                    failures = 0
                self._sleep(self.retry_s)
            except Exception as exc:  # noqa: BLE001 - the worker must outlive any one failure
                self.log("error", f"roadmap store worker: {type(exc).__name__}: {exc}")
                self._sleep(self.retry_s)

    def _write(self, entries: list[_Entry], grow: bool = True) -> None:
        """Write the queue's first entries in one transaction; mark them done (spool: one append, one fsync).
        grow: the fresh entries queued behind them while the worker waited for the writers' lock join the
        transaction (up to `batch` in all)."""
        store = self._store
        generation = store.cached.generation

        def item(e):
            e.fresh = False   # tried from now on: a retry looks its key up
            same = e.generation == generation
            return e.path, e.used_nodes if same else (), e.used_edges if same else (), e.key

        def more():
            with self._wake:
                extra = []
                for e in itertools.islice(self._queue, len(entries), self.batch):
                    if not e.fresh:
                        break
                    extra.append(e)
                entries.extend(extra)
                return [item(e) for e in extra]

        first = [item(e) for e in entries]
        results = store.add_paths(first, more if grow else None)
        self._publish(store.cached)
        with self._wake:
            for entry, result in zip(entries, results):
                if self._queue and self._queue[0] is entry:
                    self._queue.popleft()
                entry.result = result
                if result.duplicate:
                    self.duplicates += 1
                else:
                    self.stored += 1
            spooled = [e.key for e in entries if e.spooled]
            if spooled and self.spool is not None:
                self.spool.mark_done(*spooled)
            for entry in entries:
                entry.done.set()
            self._wake.notify_all()

    def _give_up(self, entry: _Entry, exc: RoadmapStoreError) -> None:
        """An entry the server refuses again and again is set aside (kept in the spool's copy), not retried."""
        with self._wake:
            self._queue.popleft()
            kept = ""
            if self.spool is not None:
                copy = aside_name(self.spool.path, "refused")
                copy.write_text(entry.line() + "\n")
                self.spool.mark_done(entry.key)
                kept = f"; kept in {copy}"
            entry.error = f"the server refused the path 20 times: {exc.problem}"
            self.log("error", f"roadmap store {self.path} refused a queued path 20 times ({exc.problem}): set "
                              f"aside{kept}")
            entry.done.set()
