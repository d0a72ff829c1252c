"""The roadmap store's two backends behind one interface: an SQLite file (the default) or a PostgreSQL schema.

psycopg is imported only when a PostgreSQL store is opened, so the SQLite default needs nothing more.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Callable, Iterable, Protocol, Sequence

from .roadmap import Roadmap, RoadmapOptions
from .store import Added, RoadmapStore

class RoadmapBackend(Protocol):
    """What the robot layer uses of a roadmap store (RoadmapStore, PostgresRoadmapStore)."""

    path: object                     # names the store in messages (a file, or server/database/schema)
    quarantined: list                # files moved aside at opening (SQLite only)
    log: Callable[[str, str], None]

    def snapshot(self, max_age: float = 0.0) -> Roadmap: ...

    @property
    def cached(self) -> Roadmap: ...

    def add_path(self, path, used_nodes: Iterable[int] = (),
                 used_edges: Iterable[tuple[int, int]] = ()) -> Added: ...

    def reset(self): ...

    def close(self) -> None: ...


def is_database_url(location) -> bool:
    """Return whether a store location is a PostgreSQL connection URL (postgresql:// or postgres://)."""
    return isinstance(location, str) and location.strip().startswith(("postgresql://", "postgres://"))


def open_roadmap_store(location: str | os.PathLike, robot: str, joints: Sequence[str],
                       options: RoadmapOptions = RoadmapOptions(), log: Callable[[str, str], None] | None = None,
                       **backend_options) -> RoadmapBackend:
    """Open the roadmap store at `location`: a postgresql:// URL opens PostgresRoadmapStore, anything else names
    an SQLite file (RoadmapStore). backend_options go to the backend (e.g. prefix=, statement_timeout_s=)."""
    if is_database_url(location):
        from .pg_store import PostgresRoadmapStore   # psycopg only when a database is used
        return PostgresRoadmapStore(str(location).strip(), robot, joints, options, log=log, **backend_options)
    return RoadmapStore(Path(location), robot, joints, options, log=log, **backend_options)
