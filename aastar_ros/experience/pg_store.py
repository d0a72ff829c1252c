"""The roadmap on a PostgreSQL server (psycopg 3): one schema per robot, shared by the nodes of a fleet.

The same rules as the SQLite store (store.py; the shared part is rows.py): one transaction per added path, the
merge rule and the eviction of roadmap.py, reset with a backup, a generation that keys the validity caches.
Schema (format "aastar_ros/roadmap", version 1), in the schema `<prefix>_<robot>`::

    meta(key TEXT PRIMARY KEY, value TEXT)       format, version, robot, joints (JSON), dof, generation, tick,
                                                 paths_added, created, revision, feed_since
    nodes(id BIGINT IDENTITY PRIMARY KEY,        q: dof float64 values, little-endian (ids are never reused);
          q BYTEA, uses, last_used, created, rev)   rev: the revision that last wrote the row
    edges(a, b REFERENCES nodes ON DELETE CASCADE, length DOUBLE PRECISION [rad], uses, last_used, created, rev,
          PRIMARY KEY (a, b), CHECK (a < b))
    removed(rev, a, b)                           what the revision `rev` evicted: node a (b NULL) or edge (a, b)
    added_paths(key TEXT PRIMARY KEY, rev, at)   the idempotency key of every stored path (a retry is a no-op)

Writers take turns on a row lock: every write transaction (READ COMMITTED) starts with
`SELECT ... FROM meta WHERE key = 'revision' FOR UPDATE`, so writers of all processes are serialised on one
row; no two write transactions run side by side, none can fail to serialise and no deadlock can form (one lock,
always taken first), so there is no retry loop. `revision` counts committed writes (additions and resets); a
write sends NOTIFY on the channel named as the schema with the new revision.

An addition of one or several paths (add_paths: a group commit) holds the lock for two round trips of one
pipeline: the first takes the lock and reads what the others committed since (the change feed below, under the
lock, so the state as last committed), the node id sequence and which of the batch's keys are stored; the paths
are then planned in memory on that state one after the other (rows.plan_batch: the merge rule of roadmap.py, as
the SQLite store's one by one); the second writes all rows of the batch (a statement per kind of row, over
arrays), the counters, the revision and the NOTIFY, and commits. New node ids are the sequence's next values,
taken under the lock and the sequence set past them, so ids grow with the revisions and are never reused.

The change feed: a store that read revision r reads only the rows with rev > r and the `removed` rows above r
(in one REPEATABLE READ READ ONLY transaction, so never half of a commit and never waiting on a writer), and
applies them to its snapshot; a new generation (a reset), or r below `feed_since` (older `removed` rows are
pruned), reads everything again.

A schema of another robot or joint set is refused (RoadmapStoreError), never deleted or moved; so is a schema
whose rows fail the checks. The password of the connection string never appears in `name`, logs or errors.
A connection that broke (server restarted) is made again at the next use.
"""

from __future__ import annotations

import logging
import math
import re
import threading
import time
import uuid
from contextlib import contextmanager
from typing import Callable, Iterable, Sequence

import numpy as np
import psycopg
from psycopg.conninfo import conninfo_to_dict

from ..core.persistence import utc_stamp
from .errors import RoadmapStoreError
from .roadmap import Change, Layered, Roadmap, RoadmapOptions, Usage
from .rows import (Added, check_meta, edges_of, new_meta, nodes_of, opened, plan_batch, recent_or_refreshed,
                   roadmap_of)

SCHEMA = """
CREATE TABLE IF NOT EXISTS meta (key TEXT PRIMARY KEY, value TEXT NOT NULL);
CREATE TABLE IF NOT EXISTS nodes (
    id BIGINT GENERATED ALWAYS AS IDENTITY PRIMARY KEY,
    q BYTEA NOT NULL,
    uses BIGINT NOT NULL DEFAULT 0,
    last_used BIGINT NOT NULL DEFAULT 0,
    created BIGINT NOT NULL DEFAULT 0,
    rev BIGINT NOT NULL DEFAULT 0
);
CREATE TABLE IF NOT EXISTS edges (
    a BIGINT NOT NULL REFERENCES nodes(id) ON DELETE CASCADE,
    b BIGINT NOT NULL REFERENCES nodes(id) ON DELETE CASCADE,
    length DOUBLE PRECISION NOT NULL,
    uses BIGINT NOT NULL DEFAULT 0,
    last_used BIGINT NOT NULL DEFAULT 0,
    created BIGINT NOT NULL DEFAULT 0,
    rev BIGINT NOT NULL DEFAULT 0,
    PRIMARY KEY (a, b),
    CHECK (a < b)
);
CREATE INDEX IF NOT EXISTS edges_b ON edges(b);
"""

#: Tables and columns of the change feed and the idempotency keys (also added to a schema made before them).
FEED_SCHEMA = """
CREATE TABLE IF NOT EXISTS removed (rev BIGINT NOT NULL, a BIGINT NOT NULL, b BIGINT);
CREATE INDEX IF NOT EXISTS removed_rev ON removed(rev);
CREATE INDEX IF NOT EXISTS nodes_rev ON nodes(rev);
CREATE INDEX IF NOT EXISTS edges_rev ON edges(rev);
CREATE TABLE IF NOT EXISTS added_paths (
    key TEXT PRIMARY KEY,
    rev BIGINT NOT NULL,
    at TIMESTAMPTZ NOT NULL DEFAULT now()
);
"""

DEFAULT_PREFIX = "aastar_roadmap"
#: Revisions of `removed` rows kept for the change feed; a store further behind reads everything again.
FEED_KEEP = 2000
_IDENTIFIER = re.compile(r"^[a-z_][a-z0-9_]{0,62}$")


def schema_name(prefix: str, robot: str) -> str:
    """Return the schema of a robot's roadmap: `<prefix>_<robot>`, lower case, other characters as '_'."""
    name = re.sub(r"[^a-z0-9_]", "_", f"{prefix}_{robot}".lower())
    if not _IDENTIFIER.match(name):
        raise RoadmapStoreError(name, "not a usable schema name (letters, digits, '_', at most 63, "
                                      "not starting with a digit)")
    return name


def describe_url(url: str) -> tuple[str, str | None]:
    """Return (the URL's server and database as `postgresql://user@host:port/db`, its password or None).

    Settings libpq takes from the environment (PGHOST, PGUSER, ...) fill what the URL leaves out.
    """
    import os

    try:
        params = conninfo_to_dict(url)
    except psycopg.ProgrammingError:
        return "postgresql://<unparsable connection string>", None
    user = params.get("user") or os.environ.get("PGUSER") or ""
    host = params.get("host") or params.get("hostaddr") or os.environ.get("PGHOST") or "localhost"
    port = params.get("port") or os.environ.get("PGPORT") or "5432"
    dbname = params.get("dbname") or os.environ.get("PGDATABASE") or user
    return f"postgresql://{user + '@' if user else ''}{host}:{port}/{dbname}", params.get("password") or None


class StoreUnavailable(RoadmapStoreError):
    """The server cannot be reached or the connection broke (the store itself may be sound)."""


#: Connection failures that are answers of the server (credentials, names, TLS), not its absence.
REFUSALS = ("authentication failed", "does not exist", "no pg_hba.conf entry", "permission denied",
            "SSL", "password is not", "password supplied")


def connect(url: str, schema: str, connect_timeout_s: float, statement_timeout_s: float, name: str,
            clean: Callable[[str], str] = lambda text: text, autocommit: bool = True) -> psycopg.Connection:
    """Return a connection with a connect timeout (unless the URL sets one), the statement timeout and the search
    path set to `schema`. Raises StoreUnavailable naming `name` when the server cannot be reached, and
    RoadmapStoreError when it refuses (credentials, names, TLS); clean(text) takes the password out of messages."""
    extra = {} if "connect_timeout" in conninfo_to_dict(url) else \
        {"connect_timeout": max(1, int(math.ceil(connect_timeout_s)))}
    try:
        conn = psycopg.connect(url, autocommit=autocommit, application_name="aastar_ros", **extra)
    except psycopg.Error as exc:
        text = clean(str(exc).strip())
        if any(sign in text for sign in REFUSALS):   # the server answered no: a setting to fix, not an outage
            raise RoadmapStoreError(name, f"the server refused the connection: {text}") from None
        raise StoreUnavailable(name, f"cannot connect to the server: {text}") from None
    try:
        conn.execute("SELECT set_config('statement_timeout', %s, false), set_config('search_path', %s, false)",
                     (f"{int(statement_timeout_s * 1000)}ms", f'"{schema}"'))
    except psycopg.Error as exc:
        conn.close()
        raise StoreUnavailable(name, f"cannot set up the connection: {clean(str(exc).strip())}") from None
    return conn


class PostgresRoadmapStore:
    """The roadmap of one robot and joint set in a PostgreSQL schema: a snapshot in memory, every change stored.

    Args:
        url: libpq connection string or URL (postgresql://user@host:port/db?sslmode=...); a password is better
            given by PGPASSWORD or a ~/.pgpass file than in the URL. It is never logged.
        robot: robot name, and joints: joint names in planning order; a schema of others is refused.
        options: merge radius, caps and candidate edges (RoadmapOptions).
        log: callable(level, message), level one of "info", "warn", "error".
        prefix: the schema is `<prefix>_<robot>`; schema: the schema's name itself (overrides prefix).
        connect_timeout_s: how long to wait for the server when connecting [s] (whole seconds, at least 1 s).
        statement_timeout_s: the longest a statement (and its wait for the writers' lock) may take [s].
    """

    def __init__(self, url: str, robot: str, joints: Sequence[str],
                 options: RoadmapOptions = RoadmapOptions(), log: Callable[[str, str], None] | None = None,
                 prefix: str = DEFAULT_PREFIX, schema: str | None = None, connect_timeout_s: float = 2.0,
                 statement_timeout_s: float = 5.0):
        self.robot = str(robot)
        self.joints = tuple(str(j) for j in joints)
        self.dof = len(self.joints)
        self.options = options
        self.schema = schema_name(prefix, self.robot) if schema is None else schema
        if not _IDENTIFIER.match(self.schema):
            raise RoadmapStoreError(self.schema, "not a usable schema name")
        server, self._password = describe_url(url)
        #: Names the store in messages (server, database, schema; never the password).
        self.path = f"{server} schema {self.schema}"
        self.name = self.path
        self.log = log or (lambda level, msg: logging.getLogger("aastar_ros").log(
            {"info": logging.INFO, "warn": logging.WARNING, "error": logging.ERROR}[level], msg))
        #: Files moved aside: always empty here (a bad or foreign schema is refused, never moved).
        self.quarantined: list = []
        self.statement_timeout_s = float(statement_timeout_s)
        self.connect_timeout_s = float(connect_timeout_s)
        #: Rows read by the change feed (nodes + edges + removed) since the store opened, and full reads.
        self.feed_rows = 0
        self.full_reads = 0
        #: Where the write transactions' time went [s, summed] (fleet-bench prints it): "wait" for the writers'
        #: lock, then under it "read" (the rest of the first round trip: feed, ids, keys), "plan" (rows.plan_batch
        #: in memory), "commit" (the second round trip: the rows and the commit); "after" (the new snapshot,
        #: built after the commit); "transactions" and "paths" stored by them.
        self.timing = dict.fromkeys(("wait", "read", "plan", "commit", "after", "transactions", "paths"), 0.0)
        self._url = url
        self._closed = False
        self._mutex = threading.RLock()
        self._checked = -math.inf   # time.monotonic() of the last poll of the server (_refresh)
        self._data_version = None
        self._conn = self._connect()
        try:
            self._snapshot = self._open()
        except BaseException:
            self._conn.close()
            self._conn = None
            raise

    # -- opening ------------------------------------------------------------------------------------------------

    def _clean(self, text: str) -> str:
        return text.replace(self._password, "***") if self._password else text

    def _error(self, problem: str, kind=RoadmapStoreError) -> RoadmapStoreError:
        """Return a RoadmapStoreError naming the store, with the password taken out of the problem."""
        return kind(self.path, self._clean(problem))

    def _db_error(self, doing: str, exc: psycopg.Error) -> RoadmapStoreError:
        """A store error for a failed statement: StoreUnavailable when the connection itself is gone."""
        lost = isinstance(exc, psycopg.OperationalError) or self._conn is None or self._conn.broken
        return self._error(f"{doing}: {str(exc).strip()}", StoreUnavailable if lost else RoadmapStoreError)

    @property
    def channel(self) -> str:
        """The NOTIFY channel of this schema's writes (payload: the new revision)."""
        return self.schema

    def connect(self, autocommit: bool = True) -> psycopg.Connection:
        """Return a new connection to the server with the store's timeouts and search path."""
        return connect(self._url, self.schema, self.connect_timeout_s, self.statement_timeout_s, self.path,
                       self._clean, autocommit)

    _connect = connect

    def _open(self) -> Roadmap:
        conn = self._conn
        try:
            with conn.transaction():
                # Two stores opening at once: one creates the schema, the other waits and checks it.
                conn.execute("SELECT pg_advisory_xact_lock(hashtext(%s))", (self.schema,))
                existed = self._create(conn)
                self._seq_name = conn.execute("SELECT pg_get_serial_sequence('nodes', 'id')").fetchone()[0]
            snapshot, version = self._read_all()
        except psycopg.Error as exc:
            raise self._db_error("cannot open the roadmap", exc) from None
        self._data_version = version
        self.log("info", opened(self.path, snapshot, existed))
        return snapshot

    def _create(self, conn: psycopg.Connection) -> bool:
        """Create the schema and the meta rows when missing; check the meta rows; return whether it existed."""
        tables = {r[0] for r in conn.execute(
            "SELECT table_name FROM information_schema.tables WHERE table_schema = %s", (self.schema,))}
        existed = "meta" in tables
        if not existed:
            if tables - {"matrix_versions", "matrix_steps"}:   # the learned matrix's (pg_matrix_store.py) may be first
                raise self._error(f"the schema holds tables, but not a roadmap ({sorted(tables)})")
            if not conn.execute("SELECT 1 FROM pg_namespace WHERE nspname = %s", (self.schema,)).fetchone():
                conn.execute(f'CREATE SCHEMA "{self.schema}"')   # a role without CREATE on the database: made for it
            for statement in SCHEMA.split(";"):
                if statement.strip():
                    conn.execute(statement)
            meta = new_meta(self.robot, self.joints, uuid.uuid4().hex, utc_stamp(), revision=0, feed_since=0)
            with conn.cursor() as cur:
                cur.executemany("INSERT INTO meta (key, value) VALUES (%s, %s) ON CONFLICT DO NOTHING",
                                list(meta.items()))
        meta = dict(conn.execute("SELECT key, value FROM meta").fetchall())
        check_meta(meta, self.robot, self.joints, self._error,
                   lambda problem: self._error(f"{problem}; it is kept as it is: name another schema (prefix) for "
                                               "this joint set"), ("tick", "paths_added", "revision"))
        self._upgrade(conn, tables if existed else set())
        return existed

    def _upgrade(self, conn: psycopg.Connection, tables: set) -> None:
        """Add the change feed's columns and tables to a schema made before them (nothing when present)."""
        columns = {(r[0], r[1]) for r in conn.execute(
            "SELECT table_name, column_name FROM information_schema.columns WHERE table_schema = %s",
            (self.schema,))}
        for table in ("nodes", "edges"):
            if (table, "rev") not in columns:
                conn.execute(f"ALTER TABLE {table} ADD COLUMN rev BIGINT NOT NULL DEFAULT 0")
        if not {"removed", "added_paths"} <= (tables or set()) or ("nodes", "rev") not in columns:
            for statement in FEED_SCHEMA.split(";"):
                if statement.strip():
                    conn.execute(statement)
        conn.execute("INSERT INTO meta (key, value) VALUES ('feed_since', '0') ON CONFLICT DO NOTHING")

    def _version(self) -> int:
        """Return the revision (committed writes so far): one indexed row."""
        return int(self._conn.execute("SELECT value FROM meta WHERE key = 'revision'").fetchone()[0])

    @contextmanager
    def _reading(self):
        """One REPEATABLE READ READ ONLY transaction, or the write transaction under way (it sees its own state)."""
        conn = self._conn
        if conn.info.transaction_status != psycopg.pq.TransactionStatus.IDLE:
            yield conn
            return
        with conn.transaction():
            conn.execute("SET TRANSACTION ISOLATION LEVEL REPEATABLE READ, READ ONLY")
            yield conn

    def _read_all(self) -> tuple[Roadmap, int]:
        """Return (snapshot, revision) of the whole roadmap from one state of the database."""
        with self._reading() as conn:
            meta = dict(conn.execute("SELECT key, value FROM meta").fetchall())
            snapshot = roadmap_of(meta, conn.execute("SELECT id, q, uses, last_used FROM nodes").fetchall(),
                                  conn.execute("SELECT a, b, length, uses, last_used FROM edges").fetchall(),
                                  self.dof, self.options, self._error)
        self.full_reads += 1
        return snapshot, int(meta["revision"])

    def _read_changes(self) -> tuple[Roadmap, int]:
        """Return (snapshot, revision): the snapshot with the rows written since it was read applied to it."""
        old, since = self._snapshot, self._data_version
        if since is None:
            return self._read_all()
        with self._reading() as conn:
            meta = dict(conn.execute("SELECT key, value FROM meta").fetchall())
            if meta["generation"] != old.generation or since < int(meta.get("feed_since", "0")):
                return self._read_all()
            node_rows = conn.execute("SELECT id, q, uses, last_used FROM nodes WHERE rev > %s", (since,)).fetchall()
            edge_rows = conn.execute("SELECT a, b, length, uses, last_used FROM edges WHERE rev > %s",
                                     (since,)).fetchall()
            gone = conn.execute("SELECT a, b FROM removed WHERE rev > %s", (since,)).fetchall()
        try:
            new = old.apply(self._change_of(old, meta, node_rows, edge_rows, gone))
        except ValueError as exc:
            raise self._error(f"the change feed gave an edge without its node ({exc})") from None
        return new, int(meta["revision"])

    # -- use ----------------------------------------------------------------------------------------------------

    def close(self) -> None:
        """Close the connection (every acknowledged change is committed already)."""
        with self._mutex:
            self._closed = True
            if self._conn is not None:
                self._conn.close()
                self._conn = None

    def _need(self) -> psycopg.Connection:
        """Return the connection; make it again when it broke (the server restarted)."""
        if self._closed:
            raise self._error("the store is closed")
        if self._conn is None or self._conn.closed or self._conn.broken:
            if self._conn is not None:
                self._conn.close()
                self._conn = None
            self._conn = self._connect()
            self.log("info", f"roadmap {self.path}: connected again")
        return self._conn

    def _refresh(self) -> None:
        """Apply what other stores committed since (the caller holds the mutex)."""
        self._need()
        if self._version() != self._data_version:
            self._snapshot, self._data_version = self._read_changes()
        self._checked = time.monotonic()

    def snapshot(self, max_age: float = 0.0) -> Roadmap:
        """Return the current roadmap (the changes since the last read applied: a one-row poll when none).

        max_age [s]: when the server was last asked less than this long ago, or this store's own write is under way
        in another thread, the roadmap as last read or written, without asking (and without waiting).
        """
        try:
            return recent_or_refreshed(self, max_age, self._refresh)
        except psycopg.Error as exc:
            raise self._db_error("cannot read the roadmap", exc) from None

    @property
    def cached(self) -> Roadmap:
        """Return the snapshot as last read or written, without asking the server."""
        return self._snapshot

    @property
    def revision(self) -> int | None:
        """The revision of the snapshot held."""
        return self._data_version

    @contextmanager
    def _write(self):
        """One write transaction holding the writers' lock, on the roadmap as last committed; bumps the revision
        and notifies the channel unless the block sets `.skip` on what it is given (nothing was written)."""
        conn = self._need()

        class Turn:
            skip = False
            rev = 0

        turn = Turn()
        try:
            with conn.transaction():
                revision = int(conn.execute("SELECT value FROM meta WHERE key = 'revision' FOR UPDATE").fetchone()[0])
                if revision != self._data_version:
                    self._snapshot, self._data_version = self._read_changes()
                turn.rev = revision + 1
                yield conn, turn
                if not turn.skip:
                    with conn.pipeline():
                        conn.execute("UPDATE meta SET value = %s WHERE key = 'revision'", (str(turn.rev),))
                        conn.execute("SELECT pg_notify(%s, %s)", (self.channel, str(turn.rev)))
        except psycopg.Error as exc:
            raise self._db_error("write failed (nothing of it was stored)", exc) from None
        if not turn.skip:
            self._data_version = turn.rev

    def add_path(self, path, used_nodes: Iterable[int] = (), used_edges: Iterable[tuple[int, int]] = (),
                 key: str | None = None) -> Added:
        """Add a solved path (n, dof) [rad]: merge its points, store its motions as edges, evict above the caps.

        used_nodes, used_edges: roadmap nodes and edges the answer came through; their usage is counted too.
        key: the addition's idempotency key; a key stored before makes this a no-op (Added.duplicate).
        The addition is committed before this returns. Raises RoadmapStoreError (StoreUnavailable when the
        server is away) on a failed write.
        """
        return self.add_paths([(path, used_nodes, used_edges, key)])[0]

    def add_paths(self, items, more: Callable[[], list] | None = None) -> list[Added]:
        """Add several paths, (path, used_nodes, used_edges, key) each, in order, in one transaction (one lock
        turn, one commit): the same result as add_path one after the other, all or nothing.

        more: called once the writers' lock is held; the items it returns join the batch after `items` (a writer
        that waited for the lock takes what was queued meanwhile). Their keys are not looked up (the caller
        gives items never tried before); a key stored before still cannot be stored twice: the primary key of
        added_paths fails the transaction, nothing of it is stored, and the caller tries again with the keys
        looked up (FleetRoadmapStore: one entry at a time after a failed write).

        Two round trips: the first takes the writers' lock and, in the same pipeline, reads what the others
        committed since this store's revision (the change feed), the node id sequence and which keys are stored;
        the second writes every row of the batch (a few statements over arrays), the revision and the NOTIFY,
        and commits. Between them the batch is planned in memory (rows.plan_batch). The new nodes' ids are taken
        under the lock from the sequence the id column owns (read, then set past the ids used), so they grow
        with the revisions as with nextval, and are never reused.
        """
        def normal(batch):
            return [(np.asarray(p, dtype=float), tuple(int(i) for i in n), tuple((int(a), int(b)) for a, b in e), k)
                    for p, n, e, k in batch]

        items = normal(items)
        keys = [k for _, _, _, k in items if k is not None]
        with self._mutex:
            conn = self._need()
            try:
                with conn.pipeline():
                    with conn.transaction():
                        since = self._data_version
                        t0 = time.time()
                        lock = conn.execute("SELECT value, extract(epoch FROM clock_timestamp()) FROM meta "
                                            "WHERE key = 'revision' FOR UPDATE")
                        meta = conn.execute("SELECT key, value FROM meta")
                        seq = conn.execute(f"SELECT last_value, is_called FROM {self._sequence()}")
                        stored = conn.execute("SELECT key FROM added_paths WHERE key = ANY(%s)", (keys,))
                        feed = [conn.execute(f"SELECT {columns} FROM {table} WHERE rev > %s", (since or 0,))
                                for table, columns in (("nodes", "id, q, uses, last_used"),
                                                       ("edges", "a, b, length, uses, last_used"),
                                                       ("removed", "a, b"))]
                        revision, granted = lock.fetchone()   # one round trip for all of the above
                        revision, t1 = int(revision), time.time()
                        if more is not None:
                            items = items + normal(more())
                        meta = dict(meta.fetchall())
                        last, called = seq.fetchone()
                        stored = {r[0] for r in stored.fetchall()}
                        old, change = self._snapshot, None
                        if revision != since:
                            if (since is None or meta["generation"] != old.generation
                                    or since < int(meta.get("feed_since", "0"))):
                                old, _ = self._read_all()   # under the lock: the state as committed
                            else:
                                change = self._change_of(old, meta, *(c.fetchall() for c in feed))
                        rev = revision + 1
                        plan = plan_batch(old, items, self.options, int(last) + 1 if called else int(last),
                                          stored, change)
                        t2 = time.time()
                        if plan.paths:
                            self._write_plan(conn, plan, rev, int(meta["paths_added"]) + plan.paths)
                            used = plan.next_id > (int(last) + 1 if called else int(last))
                            conn.execute("SELECT pg_notify(%s, %s), CASE WHEN %s THEN setval(%s, %s, true) END",
                                         (self.channel, str(rev), used, self._sequence(), plan.next_id - 1))
            except psycopg.Error as exc:
                raise self._db_error("write failed (nothing of it was stored)", exc) from None
            t3 = time.time()
            try:
                self._snapshot = plan.roadmap()
            except ValueError as exc:
                raise self._error(f"the change feed gave an edge without its node ({exc})") from None
            self._data_version = rev if plan.paths else revision
            granted = min(max(float(granted), t0), t1)   # the server's clock: this machine's, or near it
            for name, value in (("wait", granted - t0), ("read", t1 - granted), ("plan", t2 - t1),
                                ("commit", t3 - t2), ("after", time.time() - t3), ("transactions", 1),
                                ("paths", plan.paths)):
                self.timing[name] += value
        return plan.added

    def _sequence(self) -> str:
        """The name of the sequence of the nodes' id column (looked up at opening)."""
        return self._seq_name

    def _change_of(self, old: Roadmap, meta: dict, node_rows, edge_rows, gone) -> Change:
        """The change feed's rows as a Change to `old` (rows of a revision above the one `old` holds)."""
        self.feed_rows += len(node_rows) + len(edge_rows) + len(gone)
        ids, q, usages = nodes_of(node_rows, self.dof, self._error)
        node_usage = dict(zip(ids, usages))
        held = Layered.of(old.row).held(ids)
        added_nodes = {i: q[r] for r, i in enumerate(ids) if i not in held}
        keys, lengths, usages = edges_of(edge_rows, self._error)
        edge_usage = dict(zip(keys, usages))
        held = Layered.of(old.edges).held(keys)
        added_edges = {k: x for k, x in zip(keys, lengths) if k not in held}
        return Change(added_nodes=added_nodes, removed_nodes=frozenset(int(a) for a, b in gone if b is None),
                      added_edges=added_edges,
                      removed_edges=frozenset((int(a), int(b)) for a, b in gone if b is not None),
                      node_usage=node_usage, edge_usage=edge_usage, tick=int(meta["tick"]),
                      paths_added=int(meta["paths_added"]) - old.paths_added)

    @staticmethod
    def _write_plan(conn, plan, rev: int, paths_added: int) -> None:
        """Queue the statements of a planned batch on the pipeline: per segment, the inserts, the use counts,
        the deletions (in this order) and the keys; then the counters and the revision (one statement)."""
        for seg in plan.segments:
            if seg.nodes:
                conn.execute("INSERT INTO nodes (id, q, uses, last_used, created, rev) OVERRIDING SYSTEM VALUE "
                             "SELECT i, q, u, l, c, %s FROM unnest(%s::bigint[], %s::bytea[], %s::bigint[], "
                             "%s::bigint[], %s::bigint[]) AS t(i, q, u, l, c)",
                             (rev, *map(list, zip(*[(i, np.asarray(q, dtype="<f8").tobytes(), u, l, c)
                                                    for i, q, u, l, c in seg.nodes]))))
            if seg.edges:
                conn.execute("INSERT INTO edges (a, b, length, uses, last_used, created, rev) "
                             "SELECT a, b, d, u, l, c, %s FROM unnest(%s::bigint[], %s::bigint[], "
                             "%s::float8[], %s::bigint[], %s::bigint[], %s::bigint[]) AS t(a, b, d, u, l, c)",
                             (rev, *map(list, zip(*seg.edges))))
            if seg.node_counts:
                ids = sorted(seg.node_counts)
                conn.execute("UPDATE nodes SET uses = uses + t.n, last_used = t.l, rev = %s "
                             "FROM unnest(%s::bigint[], %s::bigint[], %s::bigint[]) AS t(i, n, l) WHERE id = t.i",
                             (rev, ids, [seg.node_counts[i][0] for i in ids], [seg.node_counts[i][1] for i in ids]))
            if seg.edge_counts:
                keys = sorted(seg.edge_counts)
                conn.execute("UPDATE edges SET uses = uses + t.n, last_used = t.l, rev = %s "
                             "FROM unnest(%s::bigint[], %s::bigint[], %s::bigint[], %s::bigint[]) AS t(a, b, n, l) "
                             "WHERE edges.a = t.a AND edges.b = t.b",
                             (rev, [a for a, _ in keys], [b for _, b in keys], [seg.edge_counts[k][0] for k in keys],
                              [seg.edge_counts[k][1] for k in keys]))
            if seg.gone_edges:
                gone = sorted(seg.gone_edges)
                conn.execute("DELETE FROM edges USING unnest(%s::bigint[], %s::bigint[]) AS t(a, b) "
                             "WHERE edges.a = t.a AND edges.b = t.b", ([a for a, _ in gone], [b for _, b in gone]))
            if seg.gone_nodes:
                conn.execute("DELETE FROM nodes WHERE id = ANY(%s)", (sorted(seg.gone_nodes),))
            gone = [(i, None) for i in sorted(seg.gone_nodes)] + sorted(seg.gone_edges)
            if gone:
                conn.execute("INSERT INTO removed (rev, a, b) SELECT %s, a, b FROM unnest(%s::bigint[], "
                             "%s::bigint[]) AS t(a, b)", (rev, [a for a, _ in gone], [b for _, b in gone]))
            if seg.keys:
                conn.execute("INSERT INTO added_paths (key, rev) SELECT k, %s FROM unnest(%s::text[]) AS t(k)",
                             (rev, seg.keys))
        conn.execute("UPDATE meta SET value = t.v FROM unnest(%s::text[], %s::text[]) AS t(k, v) WHERE key = t.k",
                     (["tick", "paths_added", "revision"], [str(plan.tick), str(paths_added), str(rev)]))
        if rev % (FEED_KEEP // 4) == 0:   # prune the feed now and then
            conn.execute("DELETE FROM removed WHERE rev <= %s", (rev - FEED_KEEP,))
            conn.execute("UPDATE meta SET value = %s WHERE key = 'feed_since'", (str(max(0, rev - FEED_KEEP)),))

    def has_key(self, key: str) -> bool:
        """Return whether an addition with idempotency key `key` is stored."""
        with self._mutex:
            try:
                return self._need().execute("SELECT 1 FROM added_paths WHERE key = %s", (key,)).fetchone() is not None
            except psycopg.Error as exc:
                raise self._db_error("cannot read the keys", exc) from None

    def reset(self) -> str | None:
        """Empty the roadmap (a new generation); return where the old content is kept (or None if empty).

        The old rows are copied into `<table>_backup_<UTC time>` tables of the same schema in the transaction
        that empties the roadmap: either both happen or neither.
        """
        with self._mutex:
            with self._write() as (conn, turn):
                backup = None
                if self._snapshot.node_count:
                    stamp = re.sub(r"[^0-9a-z]", "", utc_stamp().lower())
                    for table in ("meta", "nodes", "edges"):
                        conn.execute(f'CREATE TABLE "{table}_backup_{stamp}" AS TABLE {table}')
                    backup = f"{self.path}, tables meta/nodes/edges_backup_{stamp}"
                conn.execute("DELETE FROM edges")
                conn.execute("DELETE FROM nodes")
                conn.execute("DELETE FROM removed")
                generation = uuid.uuid4().hex
                with conn.cursor() as cur:
                    cur.executemany("UPDATE meta SET value = %s WHERE key = %s",
                                    [("0", "tick"), ("0", "paths_added"), (generation, "generation"),
                                     (str(turn.rev), "feed_since")])
            self._snapshot = Roadmap(self.dof, tick=0, generation=generation, options=self.options)
            return backup
