"""The node's learned matrix on disk: loaded at start-up, updated and saved under locks, never lost.

Two locks guard the file. ``<file>.lock`` is taken (fcntl.flock, exclusive) around every read-update-write,
so processes sharing one file serialise their updates. ``<file>.owner`` is held for the store's lifetime:
when another live process already holds it, the file is shared, which is reported once. Before each update
the file is re-read when it changed since this store last read or wrote it, so no process overwrites
another's learning step. Inside one process a mutex serialises updates of concurrent requests.
"""

from __future__ import annotations

import fcntl
import logging
import os
import shutil
import threading
import time
from dataclasses import replace
from pathlib import Path
from typing import Callable

from ..core import (AdaptiveMatrix, LearnedMatrix, LearningRule, MatrixFileError, PlanResult, load_matrix,
                    save_matrix)
from ..core.persistence import aside_name, exclusive_lock


class MatrixStoreClosed(OSError):
    """The store was closed (the node is shutting down): no more learning steps are saved."""


def default_matrix_file(robot_name: str) -> Path:
    """Return $ROS_HOME/aastar_ros/<robot>_matrix.json ($ROS_HOME defaults to ~/.ros)."""
    home = os.environ.get("ROS_HOME") or os.path.join(os.path.expanduser("~"), ".ros")
    return Path(home) / "aastar_ros" / f"{robot_name}_matrix.json"


def _file_id(path: Path):
    try:
        st = path.stat()
    except FileNotFoundError:
        return None
    return (st.st_ino, st.st_mtime_ns, st.st_size)


class MatrixStore:
    """Hold the current LearnedMatrix of one file; update and save it safely from many threads and processes.

    Args:
        path: the matrix file (created on the first update).
        initial: the initial matrix (weights 1) a fresh or reset store starts from.
        rule: the learning rule; it replaces the rule stored in a loaded file.
        log: callable(level, message) with level one of "info", "warn", "error".
    """

    def __init__(self, path: str | os.PathLike, initial: AdaptiveMatrix, rule: LearningRule,
                 log: Callable[[str, str], None] | None = None):
        self.path = Path(path)
        self.initial = initial.initial()
        self.rule = rule
        self._log = log or (lambda level, msg: logging.getLogger("aastar_ros").log(
            {"info": logging.INFO, "warn": logging.WARNING, "error": logging.ERROR}[level], msg))
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self.lock_path = self.path.with_name(self.path.name + ".lock")
        self.owner_path = self.path.with_name(self.path.name + ".owner")
        self._mutex = threading.Lock()
        self._closed = False
        self.quarantined: list[Path] = []
        self._owner_fd = os.open(self.owner_path, os.O_RDWR | os.O_CREAT, 0o644)
        try:
            fcntl.flock(self._owner_fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            self.shared = False
        except BlockingIOError:
            self.shared = True
            self._log("warn", f"matrix file {self.path} is shared with another running process; "
                              "it is re-read before every update so that no learning step is lost")
        with self._file_lock():
            self._remove_orphans()
            self._learned = self._load()
            self._seen = _file_id(self.path)

    # -- locking -----------------------------------------------------------------------------------------------------

    def _file_lock(self):
        return exclusive_lock(self.lock_path)

    def close(self) -> None:
        """Wait for an update being saved, refuse later ones (MatrixStoreClosed) and release the owner lock."""
        with self._mutex:
            self._closed = True
            if self._owner_fd is not None:
                os.close(self._owner_fd)
                self._owner_fd = None

    def _remove_orphans(self, min_age_s: float = 30.0) -> None:
        """Delete temporary files of saves that a crash interrupted (the caller holds the file lock).

        Every store saves under the file lock, so while it is held no temporary file belongs to a live store's
        save; the age limit spares a save by a program that does not take the lock (a save takes milliseconds).
        """
        now = time.time()
        orphans = []
        for candidate in sorted(self.path.parent.glob(f".{self.path.name}.*.tmp")):
            try:
                if now - candidate.stat().st_mtime >= min_age_s:
                    candidate.unlink()
                    orphans.append(candidate)
            except FileNotFoundError:
                pass
        if orphans:
            self._log("warn", f"removed {len(orphans)} temporary file(s) of interrupted saves next to {self.path}")

    # -- loading -----------------------------------------------------------------------------------------------------

    def _fresh(self) -> LearnedMatrix:
        return LearnedMatrix.fresh(self.initial, self.rule)

    def _load(self, quiet: bool = False) -> LearnedMatrix:
        """Load the file (the caller holds the file lock); move a bad file aside and start fresh."""
        if not self.path.exists():
            self._log("info", f"no matrix file at {self.path}: starting from the initial matrix "
                              f"({self.initial.m} rows)")
            return self._fresh()
        try:
            learned = load_matrix(self.path, names=self.initial.names)
            if learned.initial != self.initial:
                raise MatrixFileError(self.path, "its initial matrix differs from this node's (another resolution "
                                                 "or robot); the learned weights do not apply")
        except MatrixFileError as exc:
            moved = aside_name(self.path, "corrupt")
            os.replace(self.path, moved)
            self.quarantined.append(moved)
            self._log("error", f"matrix file unusable: {exc.problem}; moved {self.path} aside to {moved} (kept) "
                               "and starting from the initial matrix")
            return self._fresh()
        if learned.rule != self.rule:
            learned = replace(learned, rule=self.rule)
        if not quiet:
            self._log("info", f"loaded matrix file {self.path} at learning step {learned.step}")
        return learned

    def _refresh(self) -> None:
        """Re-read the file if another process changed it (the caller holds both locks)."""
        now = _file_id(self.path)
        if now is not None and now != self._seen:
            self._learned = self._load(quiet=True)
            self._seen = _file_id(self.path)

    # -- use ---------------------------------------------------------------------------------------------------------

    @property
    def learned(self) -> LearnedMatrix:
        """Return the current learned matrix (an immutable snapshot)."""
        if self.shared:
            with self._mutex, self._file_lock():
                self._refresh()
        return self._learned

    def update(self, result: PlanResult) -> LearnedMatrix:
        """Apply one learning step from `result`, save atomically, and return the new state.

        Raises OSError if the file cannot be written; the step is kept in memory then. MatrixStoreClosed (an
        OSError) after close(): nothing is applied.
        """
        with self._mutex:
            if self._closed:
                raise MatrixStoreClosed(f"the matrix store of {self.path} is closed")
            return self._update(result)

    def _update(self, result: PlanResult) -> LearnedMatrix:
        with self._file_lock():
            self._refresh()
            self._learned = self._learned.update(result)
            save_matrix(self.path, self._learned)
            self._seen = _file_id(self.path)
            return self._learned

    def reset(self) -> Path | None:
        """Go back to the initial matrix and save it; return the backup copy of the old file (or None)."""
        with self._mutex, self._file_lock():
            if self._closed:
                raise MatrixStoreClosed(f"the matrix store of {self.path} is closed")
            backup = None
            if self.path.exists():
                backup = aside_name(self.path, "backup")
                shutil.copy2(self.path, backup)
            self._learned = self._fresh()
            save_matrix(self.path, self._learned)
            self._seen = _file_id(self.path)
            return backup
