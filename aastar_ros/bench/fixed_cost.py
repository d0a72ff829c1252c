"""The fixed cost of a request through the node, beside the floor of rclpy itself (the fixed-cost section).

Per task set, a planner node with the roadmap on (a fresh roadmap file of the run, learning off) and a plain rclpy
echo service in another process (bench/echo_service.py) are called by the same client, interleaved, per task:
the echo, a task whose straight line is free (one expansion), the task itself the first time (a new task: the
search, or the roadmap of the tasks before it), the echo again, and the same task asked again (a repeated task:
the roadmap answers it). Every node request's phases come from the node's own log line of that plan (the
pipeline's `timings`, written after the answer has left): the client waits for it between requests, untimed.
"""

from __future__ import annotations

import math
import re
import time
from pathlib import Path

import numpy as np

#: The rows of the section, in table order, with their labels.
KINDS = {
    "echo": "plain rclpy echo service (another process; the floor)",
    "free": "free straight line (one expansion)",
    "repeated": "repeated task (asked again: answered from the roadmap)",
    "new": "new task (first time asked; roadmap on)",
}
#: The phases of the node's log line, in table order (pipeline/requests.py PlanOutcome.timings, front end's).
PHASES = ("convert", "start", "roadmap_wait", "search", "roadmap_query", "shortcut", "trajectory", "roadmap_write", "learning",
          "response", "publish", "callback")
_TIMINGS = re.compile(r"\] \[[^\]]*\]: plan: .*; ms: (.*)$")
_ANSWERED = re.compile(r"\] \[[^\]]*\]: plan: SUCCESS[,;]")


def parse_timings(line: str) -> dict[str, float] | None:
    """Return the phase times [s] of one node log line 'plan: ...; ms: a 1.0, b 2.0', or None for another line."""
    found = _TIMINGS.search(line)
    if not found:
        return None
    out = {}
    for part in found.group(1).split(", "):
        name, _, value = part.rpartition(" ")
        try:
            out[name] = float(value) * 1e-3
        except ValueError:
            continue
    return out


class NodeLog:
    """The plan lines of a node's log file, read as they come."""

    def __init__(self, path: Path):
        self.path = Path(path)
        self._seen = 0

    def _lines(self) -> list[dict]:
        """The lines of answered plans (SUCCESS). A refused plan logs its line too, and the client's connection
        probes are refused plans whose lines may come at any moment of the warm-up: they are left out."""
        try:
            text = self.path.read_text(errors="replace")
        except OSError:
            return []
        return [t for t in (parse_timings(line) for line in text.splitlines() if _ANSWERED.search(line))
                if t is not None]

    def skip(self) -> None:
        """Forget the lines written so far (the warm-up's)."""
        self._seen = len(self._lines())

    def next(self, wait_s: float = 15.0) -> dict | None:
        """Return the next answered plan's timings, waiting up to `wait_s` for its line; None if none came."""
        end = time.monotonic() + wait_s
        while True:
            lines = self._lines()
            if len(lines) > self._seen:
                self._seen += 1
                return lines[self._seen - 1]
            if time.monotonic() >= end:
                return None
            time.sleep(0.01)


class Echo:
    """The echo service process and a client of it."""

    def __init__(self, client, log_path: Path):
        import sys

        from aastar_interfaces.srv import PlanPath

        from ..node.client import connect
        from ..node.demo import NodeProcess
        from .echo_service import SERVICE

        self._client_node = client.node
        self.process = NodeProcess([], client.domain_id, Path(log_path),
                                   command=[sys.executable, "-m", "aastar_ros.bench.echo_service"])
        self.client = client.node.create_client(PlanPath, SERVICE)
        try:
            connect(self.client, 60.0, lambda: None if self.process.alive()
                    else f"the echo service exited (code {self.process.proc.returncode}):\n{self.process.tail()}")
        except BaseException:
            self.close()
            raise

    def request(self, start, goal):
        from aastar_interfaces.srv import PlanPath

        from ..node.client import JOINTS, call
        from ..node.conversions import joint_state

        request = PlanPath.Request(start=joint_state(JOINTS, list(start)), goal=joint_state(JOINTS, list(goal)),
                                   learn=False, timeout=1.0)
        t0 = time.perf_counter()
        response = call(self.client, request, 10.0)
        return response, time.perf_counter() - t0

    def close(self) -> int:
        try:
            self._client_node.destroy_client(self.client)
        except Exception:  # noqa: BLE001 - the client may never have been made
            pass
        return self.process.stop()


def measure_task_set(sb, client, echo: Echo, out_dir: Path, budget_s: float, write, check_budget) -> None:
    """Measure the fixed-cost rows on task set `sb`; `write(**record)` stores each (never raises for a failure)."""
    from .node_bench import NodeSession

    node_dir = Path(out_dir) / "node"
    node_dir.mkdir(parents=True, exist_ok=True)
    session = NodeSession(client, sb.taskset.scene_path, node_dir / f"{sb.name}_fixed_matrix.json",
                          f"{sb.name}_fixed", roadmap_file=node_dir / f"{sb.name}_fixed_roadmap.sqlite")
    try:
        log = NodeLog(session.process.log_path)
        free = sb.free_tasks or []
        warm = free[0] if free else sb.tasks[0]
        session.request(warm.start, warm.goal, budget_s)   # lazy imports, first caches: not measured
        log.next()
        log.skip()
        for i, task in enumerate(sb.tasks):
            steps = [("echo", task)] + ([("free", free[i % len(free)])] if free else []) + \
                    [("new", task), ("echo", task), ("repeated", task)]
            for kind, t in steps:
                check_budget()
                write(**_one(sb, session, echo, log, kind, t, budget_s))
    finally:
        session.close()


def _one(sb, session, echo: Echo, log: NodeLog, kind: str, task, budget_s: float) -> dict:
    rec = {"task_set": sb.name, "type": sb.kind, "task": task.name, "which": kind, "roundtrip": None,
           "success": False, "planning_time": None, "answered_by": None, "expansions": None, "phases": None,
           "error": None}
    if kind == "echo":
        response, roundtrip = echo.request(task.start, task.goal)
        rec.update(roundtrip=roundtrip, success=response is not None,
                   error=None if response is not None else "no answer")
        return rec
    response, roundtrip = session.request(task.start, task.goal, budget_s)
    rec["roundtrip"] = roundtrip
    if response is None:
        rec["error"] = "no answer"
        return rec
    ok = bool(response.trajectory.points)
    rec.update(success=ok, planning_time=float(response.planning_time), answered_by=response.answered_by,
               expansions=int(response.expansions), error=None if ok else response.message)
    # The next answered plan's line is this one's (NodeLog reads SUCCESS lines only; the wait is long: on a loaded
    # machine the line may reach the file seconds after the answer).
    if ok:
        rec["phases"] = log.next()
    return rec


def _median(values) -> float | None:
    values = [v for v in values if v is not None]
    return float(np.median(values)) if values else None


def summarise(records: list[dict]) -> list[dict]:
    """Return one row per kind: count, round trip median / p95, x the echo's median, planning time, phase medians."""
    rows = []
    echo = _median(r["roundtrip"] for r in records if r["which"] == "echo" and r["success"])
    for kind, label in KINDS.items():
        recs = [r for r in records if r["which"] == kind]
        if not recs:
            continue
        ok = [r for r in recs if r["success"]]
        trips = [r["roundtrip"] for r in ok]
        median = _median(trips)
        phases = {}
        logged = [r["phases"] for r in ok if r.get("phases")]
        for name in PHASES:   # a phase a plan did not have (no roadmap query in a search) counts as 0 there
            if any(name in p for p in logged):
                phases[name] = _median([p.get(name, 0.0) for p in logged])
        # "outside the callback": the round trip less the node's callback (rclpy, DDS, both processes' executors).
        outside = [r["roundtrip"] - r["phases"]["callback"] for r in ok
                   if r.get("phases") and "callback" in r["phases"]]
        by = {}
        for r in ok:
            if r.get("answered_by"):
                by[r["answered_by"]] = by.get(r["answered_by"], 0) + 1
        rows.append({"which": kind, "label": label, "runs": len(recs), "solved": len(ok),
                     "roundtrip_median": median,
                     "roundtrip_p95": float(np.percentile(trips, 95)) if trips else None,
                     "x_echo": median / echo if median is not None and echo else None,
                     "planning_median": _median(r["planning_time"] for r in ok),
                     "outside_median": _median(outside), "phases": phases, "answered_by": by})
    return rows


def _x(value) -> str:
    return "-" if value is None else f"{value:.2f}x"


def _ms(value) -> str:
    return "-" if value is None else f"{value * 1e3:.1f} ms"


def targets_issue22(records: list[dict], fixed: list[dict], planner: str = "aastar_unit",
                    success_budget_s: float = 30.0) -> list[dict]:
    """Issue 22's targets from one run's records: the fixed-cost rows, the node's requests, the ratios per type."""
    from .compare import pair_ratios, per_type

    rows = []
    summary = {r["which"]: r for r in summarise(fixed)} if fixed else {}
    for which, target in (("free", "free straight line, service round trip, median"),
                          ("repeated", "repeated task (asked again, answered from experience), round trip, median")):
        r = summary.get(which)
        if r and r["roundtrip_median"] is not None:
            rows.append({"target": target, "measured": f"{_ms(r['roundtrip_median'])} ({_x(r['x_echo'])} the echo's "
                                                       f"{_ms(summary['echo']['roundtrip_median'])})",
                         "goal": "<= 3 ms (<= 4x the echo)",
                         "met": r["roundtrip_median"] <= 3e-3 and (r["x_echo"] or math.inf) <= 4.0})
    node = [r for r in records if r["planner"] == "node" and r["success"]]
    if node:
        median = float(np.median([r["time"] for r in node]))
        rows.append({"target": "new task, whole request (round trip, trajectory included), median (node rows: "
                               "learning and roadmap off)", "measured": _ms(median), "goal": "<= 10 ms",
                     "met": median <= 10e-3})
    steps = [p["trajectory"] for r in fixed if r.get("phases") for p in (r["phases"],) if "trajectory" in p]
    if steps:
        med, p95 = float(np.median(steps)), float(np.percentile(steps, 95))
        rows.append({"target": "trajectory step inside the node, median / p95 (fixed-cost requests)",
                     "measured": f"{med * 1e3:.1f} / {p95 * 1e3:.1f} ms", "goal": "<= 1.5 / 4 ms",
                     "met": med <= 1.5e-3 and p95 <= 4e-3})
    types = [t for t in per_type(records, planner) if t["type"] != "all" and t["time_ratio_median"] is not None]
    if types:
        rows.append({"target": f"search / RRTConnect solve (same compiled checks), median in every kind ({planner})",
                     "measured": ", ".join(f"{t['type']} {_x(t['time_ratio_median'])}" for t in types),
                     "goal": "<= 0.7x", "met": max(t["time_ratio_median"] for t in types) <= 0.7})
        worst = max(t["time_ratio_max"] for t in types)
        rows.append({"target": "the same, p90 in every kind / worst task",
                     "measured": ", ".join(f"{t['type']} {_x(t['time_ratio_p90'])}" for t in types)
                                 + f"; worst {_x(worst)}",
                     "goal": "<= 2x / <= 5x", "met": max(t["time_ratio_p90"] for t in types) <= 2.0 and worst <= 5.0})
        pairs = [p for p in pair_ratios(records, planner) if p["rrt_ok"] and p["aa"]
                 and p["rrt_time"] <= success_budget_s]
        solved, invalid = sum(p["aa_ok"] for p in pairs), sum(p["aa_invalid"] for p in pairs)
        node_invalid = sum(1 for r in records if r["planner"] in ("node", "node_free") and r["success"]
                           and r.get("trajectory_valid") is False)
        rows.append({"target": "success where RRTConnect succeeds; dense re-check failures (paths, node "
                               "trajectories)",
                     "measured": f"{solved}/{len(pairs)}; {invalid}, {node_invalid}", "goal": "100 %; 0",
                     "met": solved == len(pairs) and invalid == 0 and node_invalid == 0})
        every = [t for t in per_type(records, planner) if t["type"] == "all"]
        if every and every[0]["length_ratio_median"] is not None:
            rows.append({"target": "path length / RRTConnect simplified, median",
                         "measured": f"{every[0]['length_ratio_median']:.2f}", "goal": "<= 0.9",
                         "met": every[0]["length_ratio_median"] <= 0.9})
    return rows
