"""Learned matrices on disk: one human-readable JSON file, written atomically, validated on load.

Format (version 1)::

    {
      "format": "aastar_ros/learned-matrix",
      "version": 1,
      "names": ["joint_1", ...],            # the dimensions the matrix belongs to, in column order
      "quantum": 1e-06,
      "step": 14,                           # learning steps applied
      "rule": {"increment": 1.0, ...},      # LearningRule fields
      "initial": {"moves": [[...], ...], "costs": [...]},
      "current": {"moves": [[...]], "costs": [...], "weights": [[...]]},
      "best": {"moves": ..., "costs": ..., "weights": ..., "step": 9, "score": 33.0},
      "history": [{"step": 1, "score": ..., "path_points": [...], "rewarded": [1], ...}, ...]
    }

A write goes to a temporary file in the same folder, is flushed and fsync'ed, then renamed over the old
file (an atomic replace on POSIX), and the folder is fsync'ed: a crash at any moment leaves either the old or
the new file, never a mixture.
"""

from __future__ import annotations

import fcntl
import json
import math
import os
import tempfile
import time
from contextlib import contextmanager
from pathlib import Path
from typing import Sequence

from .errors import AAStarError, MatrixFileError
from .learning import LearnedMatrix, LearningRule
from .matrix import AdaptiveMatrix

FORMAT = "aastar_ros/learned-matrix"
VERSION = 1


def utc_stamp() -> str:
    """Return the current UTC time as a file-name stamp, e.g. 20261216T231757.123456Z."""
    now = time.time()
    return time.strftime("%Y%m%dT%H%M%S", time.gmtime(now)) + f".{int(now % 1 * 1e6):06d}Z"


@contextmanager
def exclusive_lock(lock_path):
    """Hold an exclusive flock on `lock_path` (created if missing) for the `with` block; other processes wait."""
    fd = os.open(lock_path, os.O_RDWR | os.O_CREAT, 0o644)
    try:
        fcntl.flock(fd, fcntl.LOCK_EX)
        yield
    finally:
        os.close(fd)   # closing releases the flock


def aside_name(path: Path, kind: str) -> Path:
    """Return a free name `<path>.<kind>-<UTC timestamp>` for a file moved aside (kind: corrupt, backup, ...)."""
    path = Path(path)
    candidate = path.with_name(f"{path.name}.{kind}-{utc_stamp()}")
    n = 1
    while candidate.exists():
        candidate = path.with_name(f"{path.name}.{kind}-{utc_stamp()}-{n}")
        n += 1
    return candidate


def _matrix_dict(matrix: AdaptiveMatrix, weights: bool = True) -> dict:
    data = {"moves": matrix.base_moves.tolist(), "costs": matrix.base_costs.tolist()}
    if weights:
        data["weights"] = matrix.weights.tolist()
    return data


def to_dict(learned: LearnedMatrix) -> dict:
    """Return the file content of a learned matrix as plain data."""
    best = learned.best if learned.best is not None else learned.matrix
    best_data = _matrix_dict(best)
    best_data["step"] = learned.best_step
    best_data["score"] = None if math.isinf(learned.best_score) else learned.best_score
    best_data["failed"] = learned.best_failed
    return {"format": FORMAT, "version": VERSION, "names": list(learned.names),
            "quantum": learned.quantum, "step": learned.step, "rule": learned.rule.to_dict(),
            "initial": _matrix_dict(learned.initial, weights=False),
            "current": _matrix_dict(learned.matrix), "best": best_data,
            "history": list(learned.history)}


def dumps(learned: LearnedMatrix) -> str:
    return json.dumps(to_dict(learned), indent=1, sort_keys=False) + "\n"


def save_matrix(path, learned: LearnedMatrix) -> None:
    """Write `learned` to `path` atomically (temporary file, fsync, rename, fsync of the folder)."""
    text = dumps(learned)
    write_atomically(path, lambda handle: handle.write(text.encode("utf-8")))


def write_atomically(path, write) -> None:
    """Write a file so that `path` holds either its old content or all of the new, also after a crash or a power
    loss: `write(handle)` fills a temporary file beside it (binary), which is fsync'ed and renamed onto `path`,
    then the folder is fsync'ed. The temporary file is removed if anything fails."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, "wb") as handle:
            write(handle)
            handle.flush()
            os.fsync(handle.fileno())
        os.replace(tmp, path)
    except BaseException:
        try:
            os.unlink(tmp)
        except FileNotFoundError:
            pass
        raise
    dir_fd = os.open(path.parent, os.O_RDONLY)
    try:
        os.fsync(dir_fd)
    finally:
        os.close(dir_fd)


def _need(data: dict, key: str, kind, where: str):
    if not isinstance(data, dict) or key not in data:
        raise ValueError(f"missing field '{where}{key}'")
    value = data[key]
    if kind is not None and not isinstance(value, kind):
        raise ValueError(f"field '{where}{key}' must be {getattr(kind, '__name__', kind)}")
    return value


def from_dict(data: dict, names: Sequence[str] | None = None) -> LearnedMatrix:
    """Build a LearnedMatrix from file content; raise ValueError naming the first problem."""
    if not isinstance(data, dict):
        raise ValueError("the top level must be a JSON object")
    if data.get("format") != FORMAT:
        raise ValueError(f"field 'format' is {data.get('format')!r}, expected {FORMAT!r}")
    if data.get("version") != VERSION:
        raise ValueError(f"format version {data.get('version')!r} is not supported (this build reads {VERSION})")
    file_names = [str(n) for n in _need(data, "names", list, "")]
    if names is not None and list(names) != file_names:
        raise ValueError(f"the matrix belongs to dimensions {file_names}, expected {list(names)}")
    quantum = float(_need(data, "quantum", (int, float), ""))
    step = _need(data, "step", int, "")
    if step < 0:
        raise ValueError(f"field 'step' is {step}, must be >= 0")
    rule = LearningRule.from_dict(_need(data, "rule", dict, ""))
    raw = _need(data, "initial", dict, "")
    initial = AdaptiveMatrix(_need(raw, "moves", list, "initial."), _need(raw, "costs", list, "initial."),
                             names=file_names)

    def matrix(section: str) -> AdaptiveMatrix:
        raw = _need(data, section, dict, "")
        try:
            result = AdaptiveMatrix(_need(raw, "moves", list, f"{section}."),
                                    _need(raw, "costs", list, f"{section}."),
                                    _need(raw, "weights", list, f"{section}."), names=file_names)
        except AAStarError as exc:
            raise ValueError(f"section '{section}': {exc}") from None
        if result.base_moves.shape != initial.base_moves.shape:
            raise ValueError(f"'{section}' has shape {result.base_moves.shape}, "
                             f"'initial' has {initial.base_moves.shape}")
        return result

    current, best = matrix("current"), matrix("best")
    best_raw = data["best"]
    best_step = _need(best_raw, "step", int, "best.")
    score = best_raw.get("score")
    failed = best_raw.get("failed", 0)
    if not isinstance(failed, int) or failed < 0:
        raise ValueError(f"field 'best.failed' is {failed!r}, must be an integer >= 0")
    history = _need(data, "history", list, "")
    if len(history) != step:
        raise ValueError(f"'history' has {len(history)} entries but 'step' is {step}")
    bad = next((i for i, h in enumerate(history) if not isinstance(h, dict)), None)
    if bad is not None:
        raise ValueError(f"'history' entry {bad} is not an object")
    return LearnedMatrix(initial=initial, matrix=current, rule=rule, step=step, history=tuple(history),
                         best=best, best_step=best_step, best_failed=failed,
                         best_score=math.inf if score is None else float(score), quantum=quantum)


def load_matrix(path, names: Sequence[str] | None = None) -> LearnedMatrix:
    """Load and validate a learned matrix; raise MatrixFileError naming the file and the problem.

    Args:
        names: the dimensions the caller plans in; a file for other dimensions is refused.
    """
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise MatrixFileError(path, "file not found") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise MatrixFileError(path, f"cannot be read: {exc}") from None
    try:
        data = json.loads(text)
    except json.JSONDecodeError as exc:
        raise MatrixFileError(path, f"not valid JSON (line {exc.lineno}, column {exc.colno}: {exc.msg})") from None
    try:
        return from_dict(data, names)
    except (ValueError, TypeError, AAStarError) as exc:
        raise MatrixFileError(path, str(exc)) from None
