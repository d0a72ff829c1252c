"""The roadmap on a PostgreSQL server (psycopg 3): one schema per robot, shared by the nodes of a fleet.

The same rules as the SQLite store (store.py): one transaction per added path, the merge rule and the eviction
of roadmap.py, reset with a backup, a generation that keys the validity caches. Schema (format
"aastar_ros/roadmap", version 1), in the schema `<prefix>_<robot>`::

    meta(key TEXT PRIMARY KEY, value TEXT)       format, version, robot, joints (JSON), dof, generation, tick,
                                                 paths_added, created, revision
    nodes(id BIGINT IDENTITY PRIMARY KEY,        q: dof float64 values, little-endian (ids are never reused)
          q BYTEA, uses, last_used, created)
    edges(a, b REFERENCES nodes ON DELETE CASCADE, length DOUBLE PRECISION [rad], uses, last_used, created,
          PRIMARY KEY (a, b), CHECK (a < b))

Writers take turns on a row lock: every write transaction (READ COMMITTED) starts with
`SELECT ... FROM meta WHERE key = 'revision' FOR UPDATE`, so writers of all processes are serialised on one
row; no two write transactions run side by side, none can fail to serialise and no deadlock can form (one lock,
always taken first), so there is no retry loop. `revision` counts committed writes (additions and resets);
a store re-reads the roadmap when the revision differs from the one it read, before writing (under the lock)
and in snapshot() (a one-row poll). Readers read in one REPEATABLE READ READ ONLY transaction, so they never see
half of a commit and never wait on a writer.

A schema of another robot or joint set is refused (RoadmapStoreError), never deleted or moved; so is a schema
whose rows fail the checks. The password of the connection string never appears in `name`, logs or errors.
"""

from __future__ import annotations

import json
import logging
import math
import re
import threading
import uuid
from contextlib import contextmanager
from typing import Callable, Iterable, Sequence

import numpy as np
import psycopg
from psycopg.conninfo import conninfo_to_dict

from ..core.persistence import utc_stamp
from .errors import RoadmapStoreError
from .roadmap import Change, Roadmap, RoadmapOptions, Usage, edge_key, merge_path, plan_eviction
from .store import FORMAT, VERSION, Added

SCHEMA = """
CREATE TABLE IF NOT EXISTS meta (key TEXT PRIMARY KEY, value TEXT NOT NULL);
CREATE TABLE IF NOT EXISTS nodes (
    id BIGINT GENERATED ALWAYS AS IDENTITY PRIMARY KEY,
    q BYTEA NOT NULL,
    uses BIGINT NOT NULL DEFAULT 0,
    last_used BIGINT NOT NULL DEFAULT 0,
    created BIGINT NOT NULL DEFAULT 0
);
CREATE TABLE IF NOT EXISTS edges (
    a BIGINT NOT NULL REFERENCES nodes(id) ON DELETE CASCADE,
    b BIGINT NOT NULL REFERENCES nodes(id) ON DELETE CASCADE,
    length DOUBLE PRECISION NOT NULL,
    uses BIGINT NOT NULL DEFAULT 0,
    last_used BIGINT NOT NULL DEFAULT 0,
    created BIGINT NOT NULL DEFAULT 0,
    PRIMARY KEY (a, b),
    CHECK (a < b)
);
CREATE INDEX IF NOT EXISTS edges_b ON edges(b);
"""

DEFAULT_PREFIX = "aastar_roadmap"
_IDENTIFIER = re.compile(r"^[a-z_][a-z0-9_]{0,62}$")


def schema_name(prefix: str, robot: str) -> str:
    """Return the schema of a robot's roadmap: `<prefix>_<robot>`, lower case, other characters as '_'."""
    name = re.sub(r"[^a-z0-9_]", "_", f"{prefix}_{robot}".lower())
    if not _IDENTIFIER.match(name):
        raise RoadmapStoreError(name, "not a usable schema name (letters, digits, '_', at most 63, "
                                      "not starting with a digit)")
    return name


def describe_url(url: str) -> tuple[str, str | None]:
    """Return (the URL's server and database as `postgresql://user@host:port/db`, its password or None)."""
    try:
        params = conninfo_to_dict(url)
    except psycopg.ProgrammingError:
        return "postgresql://<unparsable connection string>", None
    user = params.get("user") or ""
    host = params.get("host") or params.get("hostaddr") or "localhost"
    port = params.get("port") or "5432"
    return f"postgresql://{user + '@' if user else ''}{host}:{port}/{params.get('dbname') or user}", \
        params.get("password") or None


class PostgresRoadmapStore:
    """The roadmap of one robot and joint set in a PostgreSQL schema: a snapshot in memory, every change stored.

    Args:
        url: libpq connection string or URL (postgresql://user@host:port/db?sslmode=...); a password is better
            given by PGPASSWORD or a ~/.pgpass file than in the URL. It is never logged.
        robot: robot name, and joints: joint names in planning order; a schema of others is refused.
        options: merge radius, caps and candidate edges (RoadmapOptions).
        log: callable(level, message), level one of "info", "warn", "error".
        prefix: the schema is `<prefix>_<robot>`; schema: the schema's name itself (overrides prefix).
        connect_timeout_s: how long to wait for the server at start-up [s] (whole seconds, at least 1 s).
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
        self._mutex = threading.RLock()
        self._data_version = None
        self._conn = self._connect(url, connect_timeout_s)
        try:
            self._snapshot = self._open()
        except BaseException:
            self._conn.close()
            self._conn = None
            raise

    # -- opening ------------------------------------------------------------------------------------------------

    def _error(self, problem: str) -> RoadmapStoreError:
        """Return a RoadmapStoreError naming the store, with the password taken out of the problem."""
        if self._password:
            problem = problem.replace(self._password, "***")
        return RoadmapStoreError(self.path, problem)

    def _connect(self, url: str, connect_timeout_s: float) -> psycopg.Connection:
        extra = {} if "connect_timeout" in conninfo_to_dict(url) else \
            {"connect_timeout": max(1, int(math.ceil(connect_timeout_s)))}
        try:
            conn = psycopg.connect(url, autocommit=True, application_name="aastar_ros", **extra)
        except psycopg.Error as exc:
            raise self._error(f"cannot connect to the server: {str(exc).strip()}") from None
        try:
            conn.execute("SELECT set_config('statement_timeout', %s, false), set_config('search_path', %s, false)",
                         (f"{int(self.statement_timeout_s * 1000)}ms", f'"{self.schema}"'))
        except BaseException:
            conn.close()
            raise
        return conn

    def _open(self) -> Roadmap:
        conn = self._conn
        try:
            with conn.transaction():
                # Two stores opening at once: one creates the schema, the other waits and checks it.
                conn.execute("SELECT pg_advisory_xact_lock(hashtext(%s))", (self.schema,))
                existed = self._create(conn)
            snapshot, version = self._read()
        except psycopg.Error as exc:
            raise self._error(f"cannot open the roadmap: {str(exc).strip()}") from None
        self._data_version = version
        if existed:
            self.log("info", f"loaded roadmap {self.path}: {snapshot.node_count} nodes, {snapshot.edge_count} "
                              f"edges, {snapshot.paths_added} paths added")
        else:
            self.log("info", f"no roadmap at {self.path}: starting an empty one")
        return snapshot

    def _create(self, conn: psycopg.Connection) -> bool:
        """Create the schema and the meta rows when missing; check the meta rows; return whether it existed."""
        tables = {r[0] for r in conn.execute(
            "SELECT table_name FROM information_schema.tables WHERE table_schema = %s", (self.schema,))}
        existed = "meta" in tables
        if not existed:
            if tables:
                raise self._error(f"the schema holds tables, but not a roadmap ({sorted(tables)})")
            conn.execute(f'CREATE SCHEMA IF NOT EXISTS "{self.schema}"')
            for statement in SCHEMA.split(";"):
                if statement.strip():
                    conn.execute(statement)
            meta = {"format": FORMAT, "version": str(VERSION), "robot": self.robot,
                    "joints": json.dumps(list(self.joints)), "dof": str(self.dof),
                    "generation": uuid.uuid4().hex, "tick": "0", "paths_added": "0", "created": utc_stamp(),
                    "revision": "0"}
            with conn.cursor() as cur:
                cur.executemany("INSERT INTO meta (key, value) VALUES (%s, %s) ON CONFLICT DO NOTHING",
                                list(meta.items()))
        meta = dict(conn.execute("SELECT key, value FROM meta").fetchall())
        if meta.get("format") != FORMAT:
            raise self._error(f"field 'format' is {meta.get('format')!r}, expected {FORMAT!r}")
        if meta.get("version") != str(VERSION):
            raise self._error(f"format version {meta.get('version')!r} is not supported (this build reads "
                              f"{VERSION})")
        try:
            joints = tuple(json.loads(meta.get("joints", "null")) or ())
        except (TypeError, ValueError):
            raise self._error("field 'joints' is not a JSON list") from None
        if meta.get("robot") != self.robot or joints != self.joints:
            raise self._error(f"it belongs to robot {meta.get('robot')!r} with joints {list(joints)}, not "
                              f"{self.robot!r} with {list(self.joints)}; it is kept as it is: name another "
                              "schema (prefix) for this joint set")
        for key in ("tick", "paths_added", "revision"):
            try:
                if int(meta.get(key, "x")) < 0:
                    raise ValueError
            except ValueError:
                raise self._error(f"field '{key}' is {meta.get(key)!r}, must be an integer >= 0") from None
        if not meta.get("generation"):
            raise self._error("field 'generation' is missing")
        return existed

    def _version(self) -> int:
        """Return the revision (committed writes so far): one indexed row."""
        return int(self._conn.execute("SELECT value FROM meta WHERE key = 'revision'").fetchone()[0])

    def _read(self) -> tuple[Roadmap, int]:
        """Return (snapshot, revision) from one state of the database (a REPEATABLE READ transaction).

        Inside a write transaction (which holds the writers' lock, so nothing else commits) its own state.
        """
        conn = self._conn
        if conn.info.transaction_status != psycopg.pq.TransactionStatus.IDLE:
            return self._load(), self._version()
        with conn.transaction():
            conn.execute("SET TRANSACTION ISOLATION LEVEL REPEATABLE READ, READ ONLY")
            return self._load(), self._version()

    def _load(self) -> Roadmap:
        """Read the whole roadmap into a snapshot; raise RoadmapStoreError naming the first bad row."""
        conn = self._conn
        meta = dict(conn.execute("SELECT key, value FROM meta").fetchall())
        nodes, node_usage = {}, {}
        width = 8 * self.dof
        for node_id, blob, uses, last_used in conn.execute("SELECT id, q, uses, last_used FROM nodes"):
            blob = bytes(blob)
            if len(blob) != width:
                raise self._error(f"node {node_id}: q has {len(blob)} bytes, expected {width} ({self.dof} float64)")
            q = np.frombuffer(blob, dtype="<f8").copy()
            if not np.all(np.isfinite(q)):
                raise self._error(f"node {node_id}: q has a non-finite value")
            nodes[int(node_id)] = q
            node_usage[int(node_id)] = Usage(int(uses), int(last_used))
        edges, edge_usage = {}, {}
        for a, b, length, uses, last_used in conn.execute("SELECT a, b, length, uses, last_used FROM edges"):
            if not (math.isfinite(length) and length >= 0):
                raise self._error(f"edge ({a}, {b}): length {length!r} is not a distance >= 0")
            edges[(int(a), int(b))] = float(length)
            edge_usage[(int(a), int(b))] = Usage(int(uses), int(last_used))
        return Roadmap(self.dof, nodes, edges, node_usage, edge_usage, int(meta["tick"]), meta["generation"],
                       int(meta["paths_added"]), self.options)

    # -- use ----------------------------------------------------------------------------------------------------

    def close(self) -> None:
        """Close the connection (every acknowledged change is committed already)."""
        with self._mutex:
            if self._conn is not None:
                self._conn.close()
                self._conn = None

    def _need(self) -> psycopg.Connection:
        if self._conn is None:
            raise self._error("the store is closed")
        return self._conn

    def _refresh(self) -> None:
        """Re-read the roadmap if another store committed since (the caller holds the mutex)."""
        self._need()
        if self._version() != self._data_version:
            self._snapshot, self._data_version = self._read()

    def snapshot(self) -> Roadmap:
        """Return the current roadmap (re-read when another store wrote since: a one-row poll otherwise)."""
        with self._mutex:
            try:
                self._refresh()
            except psycopg.Error as exc:
                raise self._error(f"cannot read the roadmap: {str(exc).strip()}") from None
            return self._snapshot

    @property
    def cached(self) -> Roadmap:
        """Return the snapshot as last read or written, without asking the server."""
        return self._snapshot

    @contextmanager
    def _write(self):
        """One write transaction holding the writers' lock, on the roadmap as last committed; bumps the revision."""
        conn = self._need()
        try:
            with conn.transaction():
                revision = int(conn.execute("SELECT value FROM meta WHERE key = 'revision' FOR UPDATE").fetchone()[0])
                if revision != self._data_version:
                    self._snapshot, self._data_version = self._read()
                yield conn
                conn.execute("UPDATE meta SET value = %s WHERE key = 'revision'", (str(revision + 1),))
        except psycopg.Error as exc:
            raise self._error(f"write failed (nothing of it was stored): {str(exc).strip()}") from None
        self._data_version = revision + 1

    def add_path(self, path, used_nodes: Iterable[int] = (), used_edges: Iterable[tuple[int, int]] = ()) -> Added:
        """Add a solved path (n, dof) [rad]: merge its points, store its motions as edges, evict above the caps.

        used_nodes, used_edges: roadmap nodes and edges the answer came through; their usage is counted too.
        The addition is committed before this returns. Raises RoadmapStoreError on a failed write.
        """
        path = np.asarray(path, dtype=float)
        with self._mutex:
            with self._write() as conn:
                old = self._snapshot
                tick = old.tick + 1
                plan = merge_path(old, path, self.options.merge_radius, self.options.max_edge_length)
                ids = {}
                with conn.cursor() as cur:
                    if plan.new_points:
                        cur.executemany("INSERT INTO nodes (q, uses, last_used, created) VALUES (%s, 1, %s, %s) "
                                        "RETURNING id",
                                        [(np.asarray(q, dtype="<f8").tobytes(), tick, tick) for q in plan.new_points],
                                        returning=True)
                        for j in range(len(plan.new_points)):
                            ids[("new", j)] = int(cur.fetchone()[0])
                            cur.nextset()
                sequence = tuple(ids[r] if r[0] == "new" else r[1] for r in plan.sequence)
                node_usage, node_updates = {}, []
                touched = [i for i in dict.fromkeys(list(sequence) + [int(i) for i in used_nodes]) if i > 0]
                for i in touched:
                    if i in ids.values():
                        node_usage[i] = Usage(1, tick)
                    elif i in old:
                        u = old.usage(i)
                        node_usage[i] = Usage(u.uses + 1, tick)
                        node_updates.append((tick, i))
                added_edges, edge_usage, edge_rows, edge_updates = {}, {}, [], []
                for (ra, rb, length) in plan.edges:
                    a, b = (ids[r] if r[0] == "new" else r[1] for r in (ra, rb))
                    key = edge_key(a, b)
                    if key in old.edges or key in added_edges:
                        continue   # counted below with the used edges
                    added_edges[key] = length
                    edge_usage[key] = Usage(1, tick)
                    edge_rows.append((key[0], key[1], length, tick, tick))
                existing = [edge_key(a, b) for a, b in zip(sequence[:-1], sequence[1:])] + \
                    [edge_key(int(a), int(b)) for a, b in used_edges]
                for key in dict.fromkeys(existing):
                    if key in old.edges and key not in edge_usage:
                        u = old.edge_usage.get(key, Usage())
                        edge_usage[key] = Usage(u.uses + 1, tick)
                        edge_updates.append((tick, key[0], key[1]))
                grown = old.apply(Change(added_nodes={ids[("new", j)]: q for j, q in enumerate(plan.new_points)},
                                         added_edges=added_edges, node_usage=node_usage, edge_usage=edge_usage,
                                         tick=tick, paths_added=1))
                path_edges = {edge_key(a, b) for a, b in zip(sequence[:-1], sequence[1:])}
                gone_nodes, gone_edges = plan_eviction(grown, set(sequence), path_edges)
                with conn.cursor() as cur:
                    if node_updates:
                        cur.executemany("UPDATE nodes SET uses = uses + 1, last_used = %s WHERE id = %s",
                                        node_updates)
                    if edge_rows:
                        cur.executemany("INSERT INTO edges (a, b, length, uses, last_used, created) "
                                        "VALUES (%s, %s, %s, 1, %s, %s)", edge_rows)
                    if edge_updates:
                        cur.executemany("UPDATE edges SET uses = uses + 1, last_used = %s WHERE a = %s AND b = %s",
                                        edge_updates)
                    if gone_edges:
                        cur.executemany("DELETE FROM edges WHERE a = %s AND b = %s", sorted(gone_edges))
                    if gone_nodes:
                        cur.execute("DELETE FROM nodes WHERE id = ANY(%s)", (sorted(gone_nodes),))
                    cur.executemany("UPDATE meta SET value = %s WHERE key = %s",
                                    [(str(tick), "tick"), (str(grown.paths_added), "paths_added")])
                new = grown.apply(Change(removed_nodes=gone_nodes, removed_edges=gone_edges)) \
                    if gone_nodes or gone_edges else grown
            self._snapshot = new
        return Added(sequence, len(plan.new_points), len(gone_nodes),
                     old.edge_count + len(added_edges) - new.edge_count, new.node_count, new.edge_count)

    def reset(self) -> str | None:
        """Empty the roadmap (a new generation); return where the old content is kept (or None if empty).

        The old rows are copied into `<table>_backup_<UTC time>` tables of the same schema in the transaction
        that empties the roadmap: either both happen or neither.
        """
        with self._mutex:
            with self._write() as conn:
                backup = None
                if self._snapshot.node_count:
                    stamp = re.sub(r"[^0-9a-z]", "", utc_stamp().lower())
                    for table in ("meta", "nodes", "edges"):
                        conn.execute(f'CREATE TABLE "{table}_backup_{stamp}" AS TABLE {table}')
                    backup = f"{self.path}, tables meta/nodes/edges_backup_{stamp}"
                conn.execute("DELETE FROM edges")
                conn.execute("DELETE FROM nodes")
                generation = uuid.uuid4().hex
                with conn.cursor() as cur:
                    cur.executemany("UPDATE meta SET value = %s WHERE key = %s",
                                    [("0", "tick"), ("0", "paths_added"), (generation, "generation")])
            self._snapshot = Roadmap(self.dof, tick=0, generation=generation, options=self.options)
            return backup
