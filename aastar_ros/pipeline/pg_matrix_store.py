"""The learned matrix of a fleet in its PostgreSQL database, versioned: every learning step is a new version.

Table `matrix_versions` in the roadmap's schema (`<prefix>_<robot>`, experience/pg_store.py)::

    matrix_versions(lineage TEXT, version BIGINT, parent BIGINT, step INT, body TEXT (the matrix file's JSON,
                    core/persistence.py), writer TEXT, at TIMESTAMPTZ, PRIMARY KEY (lineage, version))

`lineage` names the initial matrix (its moves, costs and joint names): nodes of another resolution learn in
another lineage and never mix. A node applies a learning step to the version it read, v, and inserts version
v + 1 with `ON CONFLICT DO NOTHING`: the primary key is the compare-and-set. When another node wrote v + 1 first,
nothing is overwritten: the node reads the newest version and applies its step to that one (its result is kept
in memory for this), so every node's step lands, one after the other. A reset inserts a fresh matrix as a new
version (the old versions stay: they are the backup). Only the newest KEEP versions are kept.

    matrix_steps(lineage TEXT, key TEXT, version BIGINT, PRIMARY KEY (lineage, key))

A plan never waits on the server beyond `db_timeout_s`: the step is applied to the copy in memory at once and
handed to a worker thread, which writes it (in order) when the server answers. A step not written within
db_timeout_s is appended to the local spool (`spool`, one JSON line per step with its key and the plan's figures
the step reads, flushed and fsync'ed, as the roadmap's spool: experience/fleet.py) before update() returns, so a
node restarted while the server is away loses none: at start the spool's steps not marked done are applied to the
copy in order and written when the server answers. Each step has a random key, inserted into `matrix_steps` in
the transaction of the version it produced: a step whose key is stored already (its version committed, the node
killed before it marked the step done in the spool) is not applied again. `matrix_steps` is not pruned (one
short row per learning step).
The worker also polls the newest version every `poll_s`, so the node learns from the others' steps.

A local copy (`copy`, one JSON file: the newest version held, its number, and the store it came from) is written
behind by the worker (at most every `copy_s`, and at close), atomically as the matrix file is. A node started
while the server is away learns on from that copy instead of from the initial matrix; when the server answers,
the newest version there replaces it (the spooled steps go on top). A copy that cannot be read is moved aside
(`.corrupt-<UTC time>`), a copy of another store or lineage (`.foreign-<UTC time>`), both reported and kept.
"""

from __future__ import annotations

import hashlib
import json
import logging
import os
import socket
import threading
import time
import uuid
from collections import deque
from dataclasses import replace
from pathlib import Path
from typing import Callable

import numpy as np
import psycopg

from ..core import AdaptiveMatrix, LearnedMatrix, LearningRule, PlanResult
from ..core.persistence import aside_name, dumps, from_dict, write_atomically
from ..experience.errors import RoadmapStoreError
from ..experience.pg_store import DEFAULT_PREFIX, StoreUnavailable, connect, describe_url, schema_name
from .matrix_store import MatrixStoreClosed

TABLE = """
CREATE TABLE IF NOT EXISTS matrix_versions (
    lineage TEXT NOT NULL,
    version BIGINT NOT NULL,
    parent BIGINT,
    step INTEGER NOT NULL,
    body TEXT NOT NULL,
    writer TEXT NOT NULL,
    at TIMESTAMPTZ NOT NULL DEFAULT now(),
    PRIMARY KEY (lineage, version)
)
"""
STEPS = """
CREATE TABLE IF NOT EXISTS matrix_steps (
    lineage TEXT NOT NULL,
    key TEXT NOT NULL,
    version BIGINT NOT NULL,
    PRIMARY KEY (lineage, key)
)
"""
#: Versions kept per lineage (older ones are deleted as new ones come).
KEEP = 200
#: The local copy's file format.
COPY_FORMAT = "aastar_ros/matrix-copy"
COPY_VERSION = 1


#: The PlanResult fields a learning step reads (LearnedMatrix.update), kept in the spool.
_FIELDS = ("cost", "epsilon", "path_points", "reference_points", "expansions", "state_checks", "motion_checks",
           "time", "termination", "matrix", "direction", "goal_index")


class _Step:
    """One learning step on its way to the server: the plan's result, its key, whether it is in the spool."""

    __slots__ = ("result", "key", "done", "spooled")

    def __init__(self, result: PlanResult, key: str | None = None, spooled: bool = False):
        self.result, self.key, self.spooled = result, key or uuid.uuid4().hex, spooled
        self.done = threading.Event()

    def line(self) -> str:
        r = self.result
        data = {name: getattr(r, name) for name in _FIELDS}
        data.update(path=np.asarray(r.path, dtype=float).tolist(), rows=[int(i) for i in r.rows])
        if "portfolio" in r.extra:
            data["extra"] = {"portfolio": r.extra["portfolio"]}
        return json.dumps({"key": self.key, "result": data})

    @classmethod
    def of(cls, item: dict) -> "_Step":
        data = dict(item["result"])
        path = np.asarray(data.pop("path"), dtype=float)
        if path.ndim != 2:
            raise ValueError(f"path of shape {path.shape}")
        rows = tuple(int(i) for i in data.pop("rows"))
        extra = data.pop("extra", {})
        if set(data) != set(_FIELDS) or not isinstance(extra, dict):
            raise ValueError(f"fields {sorted(data)}")
        return cls(PlanResult(path=path, rows=rows, extra=extra, **data), str(item["key"]), spooled=True)


def lineage_of(initial: AdaptiveMatrix) -> str:
    """Return the name of the initial matrix's lineage: a hash of its moves, costs and joint names."""
    data = {"moves": initial.base_moves.tolist(), "costs": initial.base_costs.tolist(), "names": list(initial.names)}
    return hashlib.sha256(json.dumps(data, sort_keys=True).encode()).hexdigest()[:16]


class PostgresMatrixStore:
    """The learned matrix in the fleet's database: MatrixStore's interface (learned, update, reset, close, path).

    Args:
        url: libpq connection string or URL (password from PGPASSWORD or a passfile; never logged).
        robot: robot name (the schema is `<prefix>_<robot>`, as the roadmap's).
        initial: the initial matrix; rule: the learning rule (replaces a stored one, as in the file store).
        log: callable(level, message).
        db_timeout_s: the longest update() waits for its version to be written [s]; poll_s: how often the worker
            looks for the others' versions [s]; retry_s: between attempts while the server is away [s].
        spool: the local file of learning steps not yet written (None: in memory only; a node restarted while
            the server is away then loses them). Held by one process (flock).
        copy: the local copy of the newest version held (None: none; a node started while the server is away
            then learns from the initial matrix until the server answers); copy_s: the longest it lags [s].
    """

    def __init__(self, url: str, robot: str, initial: AdaptiveMatrix, rule: LearningRule,
                 log: Callable[[str, str], None] | None = None, prefix: str = DEFAULT_PREFIX,
                 db_timeout_s: float = 0.25, poll_s: float = 1.0, retry_s: float = 0.5,
                 connect_timeout_s: float = 2.0, statement_timeout_s: float = 5.0, spool=None, copy=None,
                 copy_s: float = 5.0):
        self._log = log or (lambda level, msg: logging.getLogger("aastar_ros").log(
            {"info": logging.INFO, "warn": logging.WARNING, "error": logging.ERROR}[level], msg))
        self.initial = initial.initial()
        self.rule = rule
        self.schema = schema_name(prefix, robot)
        self.lineage = lineage_of(self.initial)
        server, self._password = describe_url(url)
        self._server = server
        self.path = f"{server} schema {self.schema} table matrix_versions (lineage {self.lineage})"
        self.quarantined: list = []
        self.shared = True
        self.db_timeout_s, self.poll_s, self.retry_s = float(db_timeout_s), float(poll_s), float(retry_s)
        self._url, self._timeouts = url, (float(connect_timeout_s), float(statement_timeout_s))
        self._writer = f"{socket.gethostname()}:{os.getpid()}"
        self._io = threading.Lock()         # the connection, _version and _base (the worker, reset)
        self._wake = threading.Condition()  # _pending, _learned, _closed (never held across a network call)
        self._pending: deque[_Step] = deque()   # steps not yet written, in order
        self._closed = False
        self.degraded: str | None = None
        self.conflicts = 0                  # compare-and-set attempts that found another node's version first
        self._conn = None
        self._version = 0
        self._learned = LearnedMatrix.fresh(self.initial, self.rule)
        self._base = self._learned          # the newest version read from the server
        self.copy_path = None if copy is None else Path(copy)
        self.copy_s = float(copy_s)
        self._copied: tuple[int, float] = (-1, 0.0)     # (version written to the copy, when)
        #: Where the matrix at start came from: "server", "copy" (the local copy, the server away) or "initial".
        self.loaded_from = "server"
        self.spool = None
        if spool is not None:
            from ..experience.fleet import Spool

            self.spool = Spool(spool, self._log)
        try:
            self._conn = self._connect()
            self._read_newest(announce=True)
        except StoreUnavailable as exc:
            self._set_degraded(exc.problem)
            self.loaded_from = "copy" if self._load_copy() else "initial"
        except BaseException:
            if self.spool is not None:
                self.spool.close()
            raise
        if self.spool is not None:
            backlog = self.spool.read(_Step.of, "matrix spool")
            if backlog:
                self._log("info", f"matrix spool {self.spool.path}: {len(backlog)} learning step(s) from before, "
                                  "applied to the copy and written first")
            for step in backlog:
                self._learned = self._learned.update(step.result)
                self._pending.append(step)
        self._worker = threading.Thread(target=self._work, name="aastar-matrix-store", daemon=True)
        self._worker.start()

    # -- the connection -----------------------------------------------------------------------------------------

    def _error(self, problem: str, kind=RoadmapStoreError) -> RoadmapStoreError:
        if self._password:
            problem = problem.replace(self._password, "***")
        return kind(self.path, problem)

    def _connect(self):
        conn = connect(self._url, self.schema, *self._timeouts, self.path,
                       lambda text: text.replace(self._password, "***") if self._password else text)
        try:
            with conn.transaction():
                conn.execute("SELECT pg_advisory_xact_lock(hashtext(%s))", (self.schema,))
                if not conn.execute("SELECT 1 FROM pg_namespace WHERE nspname = %s", (self.schema,)).fetchone():
                    conn.execute(f'CREATE SCHEMA "{self.schema}"')
                tables = {r[0] for r in conn.execute(
                    "SELECT table_name FROM information_schema.tables WHERE table_schema = %s AND "
                    "table_name IN ('matrix_versions', 'matrix_steps')", (self.schema,))}
                if "matrix_versions" not in tables:
                    conn.execute(TABLE)
                if "matrix_steps" not in tables:
                    conn.execute(STEPS)
        except psycopg.Error as exc:
            conn.close()
            raise self._error(f"cannot open the matrix table: {str(exc).strip()}",
                              StoreUnavailable if isinstance(exc, psycopg.OperationalError) else RoadmapStoreError) \
                from None
        return conn

    def _need(self):
        if self._conn is None or self._conn.closed or self._conn.broken:
            if self._conn is not None:
                self._conn.close()
            self._conn = None
            self._conn = self._connect()
        return self._conn

    def _read_newest(self, announce: bool = False) -> None:
        """Read the newest version when it is not the one held (the caller holds _io or is starting)."""
        conn = self._need()
        row = conn.execute("SELECT version FROM matrix_versions WHERE lineage = %s ORDER BY version DESC LIMIT 1",
                           (self.lineage,)).fetchone()
        if row is None:
            if announce:
                self._log("info", f"no learned matrix at {self.path}: starting from the initial matrix")
            return
        if int(row[0]) == self._version and not announce:
            return
        version, body = conn.execute("SELECT version, body FROM matrix_versions WHERE lineage = %s AND version = %s",
                                     (self.lineage, int(row[0]))).fetchone()
        try:
            learned = from_dict(json.loads(body), names=self.initial.names)
            if learned.initial != self.initial:
                raise ValueError("its initial matrix differs from this node's")
        except ValueError as exc:
            raise self._error(f"version {version} is unusable ({exc}); it is kept, nothing is overwritten") from None
        if learned.rule != self.rule:
            learned = replace(learned, rule=self.rule)
        self._version, self._base = int(version), learned
        with self._wake:
            if not self._pending:
                self._learned = learned
        if announce:
            self._log("info", f"loaded learned matrix {self.path} version {version} at learning step {learned.step}")

    def _set_degraded(self, reason: str | None) -> None:
        if reason == self.degraded:
            return
        if reason is None:
            self._log("info", f"matrix store {self.path} reachable again: {len(self._pending)} learning step(s) to "
                              "write")
        elif self.degraded is None:
            self._log("warn", f"matrix store degraded, server away: {reason}; learning steps wait in memory"
                              + (f" and in {self.spool.path}" if self.spool is not None else " only"))
        self.degraded = reason

    # -- use ----------------------------------------------------------------------------------------------------

    @property
    def learned(self) -> LearnedMatrix:
        """The current learned matrix (the copy in memory; never waits on the server)."""
        return self._learned

    @property
    def version(self) -> int:
        """The newest version read or written (0: none yet)."""
        return self._version

    def update(self, result: PlanResult) -> LearnedMatrix:
        """Apply one learning step from `result` to the copy at once; have the worker write it as a new version
        (waits up to db_timeout_s for that). MatrixStoreClosed after close()."""
        step = _Step(result)
        with self._wake:
            if self._closed:
                raise MatrixStoreClosed(f"the matrix store of {self.path} is closed")
            self._learned = self._learned.update(result)
            self._pending.append(step)
            self._wake.notify_all()
            learned = self._learned
        if step.done.wait(0.0 if self.degraded else self.db_timeout_s):
            return self._learned
        with self._wake:   # the worker marks done under this lock: spooled exactly when still pending
            if not step.done.is_set() and self.spool is not None:
                self.spool.add(step)
        return self._learned if step.done.is_set() else learned

    def flush(self, timeout: float) -> bool:
        """Wait until every step is written (True) or `timeout` [s] passed."""
        end = time.monotonic() + timeout
        with self._wake:
            while self._pending and time.monotonic() < end and not self._closed:
                self._wake.wait(0.05)
            return not self._pending

    def reset(self):
        """Write the initial matrix as a new version (the old versions stay); return their description."""
        with self._io:
            if self._closed:
                raise MatrixStoreClosed(f"the matrix store of {self.path} is closed")
            fresh = LearnedMatrix.fresh(self.initial, self.rule)
            try:
                self._read_newest()
                while not self._insert(fresh):
                    self._read_newest()
            except psycopg.Error as exc:
                raise self._error(f"cannot reset: {str(exc).strip()}") from None
            with self._wake:
                spooled = [s.key for s in self._pending if s.spooled]
                if spooled and self.spool is not None:
                    self.spool.mark_done(*spooled)   # the reset drops them, as it drops their version
                for step in self._pending:
                    step.done.set()
                self._pending.clear()
                self._learned = fresh
            return f"{self.path}, versions up to {self._version - 1}"

    def close(self) -> None:
        """Stop the worker (a step being written is finished); later updates raise MatrixStoreClosed."""
        with self._wake:
            self._closed = True
            self._wake.notify_all()
        self._worker.join(timeout=self._timeouts[1] + 2)
        if self._io.acquire(timeout=1.0):     # not when a worker that outlived its join holds the connection
            try:
                self._save_copy(force=True)
            finally:
                self._io.release()
        with self._wake:
            if self._pending:
                if self.spool is not None:
                    for step in self._pending:
                        if not step.spooled:
                            self.spool.add(step)
                self._log("warn", f"matrix store {self.path}: {len(self._pending)} learning step(s) not written "
                                  "(server away at shut-down)" + (f"; kept in {self.spool.path}" if self.spool
                                                                   is not None else "; lost"))
            if self.spool is not None:
                self.spool.close()
        with self._io:
            if self._conn is not None:
                self._conn.close()
                self._conn = None

    # -- the local copy -----------------------------------------------------------------------------------------

    def _identity(self) -> dict:
        return {"server": self._server, "schema": self.schema, "lineage": self.lineage}

    def _save_copy(self, force: bool = False) -> None:
        """Write the version held to the local copy when it changed and copy_s passed (or `force`); the caller
        holds _io. A write that fails is reported and tried again later: the copy only ages."""
        version, at = self._copied
        if self.copy_path is None or self._version == 0 or self._version == version:
            return
        if not force and time.monotonic() - at < self.copy_s:
            return
        text = json.dumps(dict(format=COPY_FORMAT, version=COPY_VERSION, **self._identity(),
                               matrix_version=self._version, written=time.time(), body=json.loads(dumps(self._base))))
        try:
            write_atomically(self.copy_path, lambda handle: handle.write(text.encode()))
        except OSError as exc:
            self._log("warn", f"matrix copy {self.copy_path}: cannot write it ({exc}); the copy ages")
            self._copied = (version, time.monotonic())
            return
        self._copied = (self._version, time.monotonic())

    def _move_copy_aside(self, kind: str, problem: str) -> None:
        moved = aside_name(self.copy_path, kind)
        os.replace(self.copy_path, moved)
        self.quarantined.append(moved)
        self._log("error", f"matrix copy {self.copy_path}: {problem}; moved aside to {moved} (kept); learning from "
                           "the initial matrix until the server answers")

    def _load_copy(self) -> bool:
        """At a start without the server: take the local copy as the version held; False when there is none or
        it was moved aside (reported)."""
        if self.copy_path is None or not self.copy_path.exists():
            return False
        try:
            meta = json.loads(self.copy_path.read_text(encoding="utf-8"))
            if not isinstance(meta, dict) or meta.get("format") != COPY_FORMAT or \
                    meta.get("version") != COPY_VERSION:
                raise ValueError(f"not a matrix copy of version {COPY_VERSION}")
            version = int(meta["matrix_version"])
            if version < 1:
                raise ValueError(f"matrix_version {version}")
            identity = {k: meta.get(k) for k in self._identity()}
            if identity == self._identity():
                learned = from_dict(meta["body"], names=self.initial.names)
                if learned.initial != self.initial:
                    raise ValueError("its initial matrix differs from its lineage's")
        except Exception as exc:  # noqa: BLE001 - any unreadable file: JSON, fields, the matrix itself
            self._move_copy_aside("corrupt", f"unreadable ({type(exc).__name__}: {exc})")
            return False
        if identity != self._identity():
            said = ", ".join(f"{k} {identity[k]!r}, not {v!r}" for k, v in self._identity().items()
                             if identity[k] != v)
            self._move_copy_aside("foreign", f"a copy of another store ({said})")
            return False
        if learned.rule != self.rule:
            learned = replace(learned, rule=self.rule)
        self._version, self._base, self._learned = version, learned, learned
        self._copied = (version, time.monotonic())
        self._log("info", f"matrix store {self.path}: server away; learning from the local copy {self.copy_path} "
                          f"(version {version}, learning step {learned.step})")
        return True

    # -- the worker ---------------------------------------------------------------------------------------------

    def _landed(self, key: str) -> int | None:
        """Return the version a step of this key produced, or None when it was never stored."""
        row = self._need().execute("SELECT version FROM matrix_steps WHERE lineage = %s AND key = %s",
                                   (self.lineage, key)).fetchone()
        return None if row is None else int(row[0])

    def _insert(self, learned: LearnedMatrix, key: str | None = None) -> bool:
        """Insert `learned` as version (held + 1), with the key of the step that made it; False when another node
        wrote that version first."""
        conn = self._need()
        with conn.transaction():
            row = conn.execute("INSERT INTO matrix_versions (lineage, version, parent, step, body, writer) "
                               "VALUES (%s, %s, %s, %s, %s, %s) ON CONFLICT DO NOTHING RETURNING version",
                               (self.lineage, self._version + 1, self._version or None, learned.step, dumps(learned),
                                self._writer)).fetchone()
            if row is None:
                self.conflicts += 1
                return False
            if key is not None:
                conn.execute("INSERT INTO matrix_steps (lineage, key, version) VALUES (%s, %s, %s)",
                             (self.lineage, key, self._version + 1))
            if (self._version + 1) % 20 == 0:
                conn.execute("DELETE FROM matrix_versions WHERE lineage = %s AND version <= %s",
                             (self.lineage, self._version + 1 - KEEP))
        self._version += 1
        self._base = learned
        return True

    def _work(self) -> None:
        last_poll = 0.0
        while True:
            with self._wake:
                if self._closed:
                    return
                head = self._pending[0] if self._pending else None
                if head is None and time.monotonic() - last_poll < self.poll_s:
                    self._wake.wait(self.poll_s - (time.monotonic() - last_poll))
                    continue
            try:
                with self._io:
                    self._read_newest()
                    last_poll = time.monotonic()
                    written = False
                    if head is not None:
                        if self._landed(head.key) is not None:
                            written = True   # stored before a crash (or a lost commit reply) kept it pending
                            self._log("info", f"matrix store {self.path}: a pending learning step is stored "
                                              "already (its key); not applied again")
                        else:
                            written = self._insert(self._base.update(head.result), head.key)
                self._set_degraded(None)
                with self._io:
                    self._save_copy()
                if written:
                    with self._wake:
                        if self._pending and self._pending[0] is head:
                            self._pending.popleft()
                        if not self._pending:
                            self._learned = self._base
                        if head.spooled and self.spool is not None:
                            self.spool.mark_done(head.key)
                        head.done.set()
                        self._wake.notify_all()
                elif head is None and self.spool is not None and self.spool.lines:
                    with self._wake:
                        if not self._pending:
                            self.spool.clear()
            except (psycopg.Error, RoadmapStoreError) as exc:
                self._set_degraded(exc.problem if isinstance(exc, RoadmapStoreError) else str(exc).strip())
                with self._wake:
                    if not self._closed:
                        self._wake.wait(self.retry_s)
            except Exception as exc:  # noqa: BLE001 - the worker must outlive any one failure
                self._log("error", f"matrix store worker: {type(exc).__name__}: {exc}")
                with self._wake:
                    if not self._closed:
                        self._wake.wait(self.retry_s)
