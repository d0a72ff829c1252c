"""The benchmark's record file: one JSON object per line, appended and flushed as each measurement ends.

Lines, each with a "kind":

- ``run`` (first line): command, start time, machine, versions and commit, planner backend, options, planner
  options, checker settings, seeds (OMPL, training tasks, workcells and their range), planners measured.
- ``task_set``: name, file, scene, workcell type and seed, task names, free-line task names.
- ``learning``: one learning run (task set, "rule" or "same", rule name, curve, best weights).
- ``chosen_rule``: the learning rule the measured learned matrices come from.
- ``plan``: one plan call (planner, task set, task, rep, success, times [s], counts, lengths [rad], dense
  re-check, and for the node: round trip, its own planning time, error code, trajectory re-check).
- ``end`` (last line, missing if the run was killed): wall time [s], why it stopped ("done", "time budget",
  "interrupted"), plans measured.

A killed run keeps every line it had finished; ``aastar bench --from-records FILE`` rebuilds the tables from any
such file (a torn last line is left out and counted).
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np

FORMAT = 1


def json_default(value):
    """json.dumps default: numpy scalars and arrays as numbers and lists, paths as strings."""
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, Path):
        return str(value)
    raise TypeError(f"not JSON serialisable: {type(value).__name__}")


def _plain(value):
    """Return `value` as strict JSON data: infinities as the strings "inf" and "-inf", NaN as None."""
    if isinstance(value, dict):
        return {k: _plain(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_plain(v) for v in value]
    if isinstance(value, float) and not math.isfinite(value):
        return None if math.isnan(value) else ("inf" if value > 0 else "-inf")
    return value


def set_aside(path: Path) -> Path | None:
    """Move an existing file at `path` to the first free ``<name>.<n>``; return where it went (None: none)."""
    path = Path(path)
    if not path.exists():
        return None
    n = 1
    while path.with_name(f"{path.name}.{n}").exists():
        n += 1
    target = path.with_name(f"{path.name}.{n}")
    path.rename(target)
    return target


class RecordLog:
    """Append records to a JSON-lines file, one flushed line per record."""

    def __init__(self, path: Path):
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self.moved = set_aside(self.path)
        self._file = open(self.path, "w", encoding="utf-8")
        self.lines: list[dict] = []

    def write(self, kind: str, **fields) -> dict:
        """Append one record of `kind`; return it as written (after a JSON round trip)."""
        line = json.dumps(_plain(json.loads(json.dumps({"kind": kind, **fields}, default=json_default))),
                          allow_nan=False)   # a finished line is valid JSON on its own, nothing else in it
        self._file.write(line + "\n")
        self._file.flush()
        record = json.loads(line)
        self.lines.append(record)
        return record

    def close(self) -> None:
        self._file.close()


def read_records(path: Path) -> tuple[list[dict], int]:
    """Return (records, torn lines left out) of a record file."""
    lines, torn = [], 0
    for text in Path(path).read_text(encoding="utf-8").splitlines():
        if not text.strip():
            continue
        try:
            lines.append(json.loads(text))
        except json.JSONDecodeError:
            torn += 1
    if not lines or lines[0].get("kind") != "run":
        raise ValueError(f"{path}: not a benchmark record file (the first line must be a 'run' record)")
    return lines, torn
