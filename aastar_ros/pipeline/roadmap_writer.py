"""The roadmap write after the answer: a journal line on the answer's path, the store's transaction behind it.

Adding a path to the roadmap (the merge plan and one store transaction, fsync'ed) took 1.5-4 ms of a request that
plans in a few. The answer waits only for `RoadmapWriter.submit`: one JSON line (the path [rad] and the roadmap
nodes and edges it came through) written to this process's journal (a write(2), some 20 us: in the kernel from
then on, whatever happens to the process). A thread of its own then fsyncs the journal, adds the paths in the
order they came (the store's add_path) and empties the journal when it has nothing left to do. A fsync before the
answer would cost what the store's commit costs on this machine's disk (1.7-4 ms measured side by side), so the
answer does not wait for one.

After a crash, the next process that opens the same roadmap finds the journal of the dead one
(`<roadmap>.pending-<pid>-<n>`, held under an flock while its process lives), adds every path in it that the store
does not already join (Roadmap.holds_path: a path added before the crash is not added twice), and removes it.
What a crash may lose: a killed or crashed node (SIGKILL, an abort) nothing acknowledged; a crash of the machine
itself (power loss, kernel panic) the paths answered in the last moments before it, whose journal lines the
writer had not yet fsync'ed (at most those answered while one store write ran). A torn last line (a crash inside
the write) was never acknowledged and is left out.
"""

from __future__ import annotations

import fcntl
import itertools
import json
import os
import threading
from collections import deque
from pathlib import Path
from typing import Callable

import numpy as np

#: Name of a writer's journal beside the roadmap: <roadmap file name>.pending-<pid>-<n>.
JOURNAL_INFIX = ".pending-"
_NUMBERS = itertools.count(1)


def journal_base(experience) -> Path:
    """Return the path journals are named after: the SQLite file, else a file beside the matrix (set by the node)."""
    store = experience.store
    path = getattr(store, "path", None)
    if isinstance(path, Path):
        return path
    raise ValueError("the roadmap store has no file; give RoadmapWriter a journal base")


class RoadmapWriter:
    """Add answered paths to the roadmap after their answers, in order, journaled first (see the module).

    experience: the Experience whose store gets the paths. base: the journal's base path (journal_base).
    log(level, text): failed writes (the answer has gone: they are reported here and kept in the journal).
    """

    def __init__(self, experience, base: Path, log: Callable[[str, str], None] = lambda level, text: None):
        self.experience = experience
        self.log = log
        self.base = Path(base)
        self.base.parent.mkdir(parents=True, exist_ok=True)
        self.recovered = self._recover()
        # One journal per writer (several nodes may share a process): <roadmap>.pending-<pid>-<n>.
        self.path = self.base.with_name(f"{self.base.name}{JOURNAL_INFIX}{os.getpid()}-{next(_NUMBERS)}")
        self._fd = os.open(self.path, os.O_WRONLY | os.O_CREAT | os.O_APPEND, 0o644)
        fcntl.flock(self._fd, fcntl.LOCK_EX)    # held while this process lives: no one else replays it
        os.ftruncate(self._fd, 0)
        self._lock = threading.Condition()
        self._queue: deque = deque()
        self._busy = False
        self._closed = False
        self.failed = 0
        self._thread = threading.Thread(target=self._run, name="aastar-roadmap-writer", daemon=True)
        self._thread.start()

    # -- the answer's path -------------------------------------------------------------------------------------------

    def submit(self, result, scene: tuple | None = None) -> None:
        """Journal the answered path of `result` (fsync'ed) and queue its addition; OSError if the journal fails.

        scene: the scene key (robot/experience.py scene_key) of the checker the path passed: once stored, its edges
        on the path's motions are known valid there (Experience.note_valid; not journaled: a path added from a
        journal after a crash has its edges checked when a query needs them)."""
        entry = {"path": np.asarray(result.final_path, dtype=float).tolist(),
                 "nodes": [int(u) for u in result.extra.get("roadmap_nodes", ())],
                 "edges": [[int(u), int(v)] for u, v in result.extra.get("roadmap_edges", ())]}
        line = (json.dumps(entry, separators=(",", ":")) + "\n").encode()
        if scene is not None:
            entry["scene"] = scene
        with self._lock:
            if self._closed:
                raise OSError("the roadmap writer is closed (the node is shutting down)")
            os.write(self._fd, line)    # in the kernel's page cache now: a killed process cannot lose it
            self._queue.append(entry)
            self._lock.notify_all()

    # -- behind the answer -------------------------------------------------------------------------------------------

    def pending(self) -> int:
        """Return the paths not yet in the store (without the lock: the writer may hold it for its queue)."""
        return len(self._queue) + (1 if self._busy else 0)

    def near_pending(self, start, goals, radius: float) -> bool:
        """Return True if a path not yet in the store passes within `radius` (max-norm) of start and of a goal."""
        with self._lock:
            entries = list(self._queue)
        if not entries and not self._busy:
            return False
        if self._busy and not entries:
            return True     # the one in the store's transaction: not kept here, so wait for it
        start = np.asarray(start, dtype=float)
        goals = np.atleast_2d(np.asarray(goals, dtype=float))
        for entry in entries:
            points = np.asarray(entry["path"], dtype=float)
            if np.min(np.max(np.abs(points - start), axis=1)) <= radius and \
                    any(np.min(np.max(np.abs(points - g), axis=1)) <= radius for g in goals):
                return True
        return False

    def drain(self, timeout_s: float | None = None) -> bool:
        """Wait until every submitted path is in the store (or failed); return False if some still wait."""
        with self._lock:
            return self._lock.wait_for(lambda: not self._queue and not self._busy, timeout_s)

    def close(self, timeout_s: float = 5.0) -> None:
        """Add what is queued (up to `timeout_s`), then stop; the journal stays if anything is left."""
        with self._lock:
            self._closed = True
            self._lock.notify_all()
        self._thread.join(timeout_s)
        with self._lock:
            left = len(self._queue) + (1 if self._busy else 0)
            if left == 0 and not self.failed:
                os.ftruncate(self._fd, 0)
            os.close(self._fd)
            self._fd = -1
        if left == 0 and not self.failed:
            try:
                self.path.unlink()
            except OSError:
                pass
        else:
            self.log("warn", f"{left} answered paths not yet in the roadmap stay in {self.path}; the next node on "
                             "this roadmap adds them")

    def _run(self) -> None:
        while True:
            with self._lock:
                self._lock.wait_for(lambda: self._queue or self._closed)
                if not self._queue:
                    return
                entry = self._queue.popleft()
                self._busy = True
            try:
                os.fdatasync(self._fd)      # the journal on disk (a power loss), then the store
                self._add(entry)
            except Exception as exc:  # noqa: BLE001 - sqlite3, PostgreSQL and OS errors: the answer has gone
                self.failed += 1
                self.log("error", f"roadmap write failed (the path stays in {self.path}): "
                                  f"{type(exc).__name__}: {exc}")
            with self._lock:
                self._busy = False
                if not self._queue and not self.failed and self._fd >= 0:
                    os.ftruncate(self._fd, 0)   # everything journaled is in the store
                self._lock.notify_all()

    def _add(self, entry: dict) -> None:
        path = np.asarray(entry["path"], dtype=float)
        added = self.experience.store.add_path(path, entry["nodes"], [tuple(e) for e in entry["edges"]])
        if entry.get("scene") is not None:
            self.experience.note_valid(path, added, entry["scene"])

    # -- after a crash -----------------------------------------------------------------------------------------------

    def _recover(self) -> int:
        """Add the paths of dead processes' journals that the store does not hold; remove those journals."""
        added = 0
        for journal in sorted(self.base.parent.glob(f"{self.base.name}{JOURNAL_INFIX}*")):
            try:
                fd = os.open(journal, os.O_RDWR)
            except OSError:
                continue
            try:
                try:
                    fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
                except BlockingIOError:
                    continue     # its process lives
                entries, torn = read_journal(journal)
                store = self.experience.store
                for entry in entries:
                    path = np.asarray(entry["path"], dtype=float)
                    if len(path) >= 2 and store.snapshot().holds_path(path[0], path[-1]):
                        continue
                    self._add(entry)
                    added += 1
                self.log("info", f"roadmap journal {journal.name} of an ended process: {len(entries)} answered "
                                 f"paths, {added} added that the roadmap did not hold"
                                 + (f", {torn} torn line left out (never acknowledged)" if torn else ""))
                journal.unlink()
            except Exception as exc:  # noqa: BLE001 - keep the journal for the next start and serve
                self.log("error", f"cannot replay the roadmap journal {journal}: {type(exc).__name__}: {exc} "
                                  "(kept)")
            finally:
                os.close(fd)
        return added


def read_journal(path: Path) -> tuple[list[dict], int]:
    """Return (the entries of a journal file, the number of lines that are not whole entries)."""
    entries, torn = [], 0
    for line in Path(path).read_bytes().splitlines():
        if not line.strip():
            continue
        try:
            entry = json.loads(line)
            if not isinstance(entry, dict) or "path" not in entry:
                raise ValueError("not an entry")
            entries.append(entry)
        except ValueError:
            torn += 1
    return entries, torn
