"""Side-by-side ratios against OMPL RRTConnect, per workcell type, and issue 13's targets, from plan records.

Every ratio is taken per measurement pair: the same task in the same repetition, both planners measured one
right after the other (interleaved), so machine drift cancels; medians and 90th percentiles are over pairs.
"""

from __future__ import annotations

import numpy as np

#: The planner whose defaults are chosen: the robot planner as the node runs it before any learning.
DEFAULT_PLANNER = "aastar_unit"


def _median(values):
    values = [v for v in values if v is not None]
    return float(np.median(values)) if values else None


def _pct(values, q):
    values = [v for v in values if v is not None]
    return float(np.percentile(values, q)) if values else None


def _key(r):
    return (r["task_set"], r["task"], r.get("rep", 0))


def by_pair(records, planner: str) -> dict:
    """Return {(task set, task, rep): record} of one planner."""
    return {_key(r): r for r in records if r["planner"] == planner}


def pair_ratios(records, planner: str = DEFAULT_PLANNER) -> list[dict]:
    """Return one row per RRTConnect record: its type, whether it and `planner` (and the node) solved, and ratios.

    time_ratio: planner's planning time (search + shortcut) / RRTConnect's solve time (raw first path).
    length_ratio: planner's path length / RRTConnect's simplified path length.
    node_ratio: the node's whole request (service round trip) / RRTConnect's solve + simplify time.
    """
    rrt, aa, node = by_pair(records, "rrtconnect"), by_pair(records, planner), by_pair(records, "node")
    rows = []
    for key, r in rrt.items():
        a, n = aa.get(key), node.get(key)
        row = {"key": key, "type": r.get("type") or r["scene"], "rrt_ok": bool(r["success"]), "rrt_time": r["time"],
               "aa": a is not None, "aa_ok": bool(a and a["success"]), "node": n is not None,
               "node_ok": bool(n and n["success"]), "time_ratio": None, "length_ratio": None, "node_ratio": None,
               "aa_invalid": bool(a and a["success"] and a.get("path_valid") is False),
               "node_invalid": bool(n and n["success"] and n.get("trajectory_valid") is False)}
        if r["success"] and a and a["success"] and r["time"]:
            row["time_ratio"] = a["time"] / r["time"]
            if r.get("simplified_length") and a.get("path_length") is not None:
                row["length_ratio"] = a["path_length"] / r["simplified_length"]
        if r["success"] and n and n["success"]:
            spent = r["time"] + (r.get("simplify_time") or 0.0)
            row["node_ratio"] = n["time"] / spent if spent > 0 else None
        rows.append(row)
    return rows


def per_type(records, planner: str = DEFAULT_PLANNER) -> list[dict]:
    """Return one summary row per workcell type (sorted) and one for all types ("all")."""
    rows = pair_ratios(records, planner)
    free = [r for r in records if r["planner"] == "node_free"]
    types = sorted({r["type"] for r in rows})
    out = []
    for kind in types + ["all"]:
        sel = [r for r in rows if kind == "all" or r["type"] == kind]
        if not sel:
            continue
        sets = {r["key"][0] for r in sel}
        fr = [r for r in free if kind == "all" or (r.get("type") or r["scene"]) == kind]
        times = [r["time_ratio"] for r in sel]
        out.append({
            "type": kind, "task_sets": len(sets), "pairs": len(sel),
            "rrt_solved": sum(r["rrt_ok"] for r in sel),
            "aa_measured": sum(r["aa"] and r["rrt_ok"] for r in sel),
            "aa_solved": sum(r["aa_ok"] and r["rrt_ok"] for r in sel),
            "time_ratio_median": _median(times), "time_ratio_p90": _pct(times, 90),
            "time_ratio_max": max([t for t in times if t is not None], default=None),
            "length_ratio_median": _median([r["length_ratio"] for r in sel]),
            "aa_invalid": sum(r["aa_invalid"] for r in sel),
            "node_measured": sum(r["node"] and r["rrt_ok"] for r in sel),
            "node_solved": sum(r["node_ok"] and r["rrt_ok"] for r in sel),
            "node_ratio_median": _median([r["node_ratio"] for r in sel]),
            "node_invalid": sum(r["node_invalid"] for r in sel),
            "free_roundtrip_median": _median([r["time"] for r in fr if r["success"]]),
            "free_measured": len(fr), "free_solved": sum(r["success"] for r in fr),
        })
    return out


def _fmt_x(value) -> str:
    return "-" if value is None else f"{value:.2f}x"


def targets_issue13(records, planner: str = DEFAULT_PLANNER, success_budget_s: float = 30.0) -> list[dict]:
    """Evaluate issue 13's targets on the records (rows: target, measured, goal, met; met None = not judged)."""
    types = [r for r in per_type(records, planner) if r["type"] != "all"]
    rows = []
    measured = [t for t in types if t["time_ratio_median"] is not None]
    if measured:
        worst = max(measured, key=lambda t: t["time_ratio_median"])
        rows.append({"target": "planning time (search + shortcut) / RRTConnect solve (raw first path), median per "
                               "workcell type",
                     "measured": ", ".join(f"{t['type']} {_fmt_x(t['time_ratio_median'])}" for t in measured),
                     "goal": "<= 1.0x in every type", "met": worst["time_ratio_median"] <= 1.0})
        worst = max(measured, key=lambda t: t["time_ratio_p90"])
        rows.append({"target": "the same, 90th percentile per workcell type",
                     "measured": ", ".join(f"{t['type']} {_fmt_x(t['time_ratio_p90'])}" for t in measured),
                     "goal": "<= 3x in every type", "met": worst["time_ratio_p90"] <= 3.0})
    lengths = [t for t in types if t["length_ratio_median"] is not None]
    if lengths:
        rows.append({"target": "path length / RRTConnect's simplified path, median per workcell type",
                     "measured": ", ".join(f"{t['type']} {t['length_ratio_median']:.2f}" for t in lengths),
                     "goal": "<= 1.00 in every type", "met": max(t["length_ratio_median"] for t in lengths) <= 1.0})
    pairs = pair_ratios(records, planner)
    fast = [p for p in pairs if p["rrt_ok"] and p["aa"] and p["rrt_time"] <= success_budget_s]
    if fast:
        solved = sum(p["aa_ok"] for p in fast)
        rows.append({"target": f"success where RRTConnect succeeds within {success_budget_s:g} s",
                     "measured": f"{solved}/{len(fast)} ({100 * solved / len(fast):.0f} %)", "goal": "100 %",
                     "met": solved == len(fast)})
    checked = [r for r in records if r["planner"] == planner and r["success"]]
    if checked:
        bad = sum(r.get("path_valid") is False for r in checked)
        rows.append({"target": "paths failing the dense re-check (robot/verify.py, contact, a quarter of the "
                               "resolution)", "measured": f"{bad} of {len(checked)}", "goal": "0", "met": bad == 0})
    nodes = [r for r in records if r["planner"] in ("node", "node_free") and r["success"]]
    if nodes:
        bad = sum(r.get("trajectory_valid") is False for r in nodes)
        rows.append({"target": "node trajectories failing the dense replay re-check (cubic Hermite as the "
                               "controller interpolates, contact)", "measured": f"{bad} of {len(nodes)}",
                     "goal": "0", "met": bad == 0})
    node_ratios = [p["node_ratio"] for p in pairs]
    if any(v is not None for v in node_ratios):
        med = _median(node_ratios)
        per = ", ".join(f"{t['type']} {_fmt_x(t['node_ratio_median'])}" for t in types
                        if t["node_ratio_median"] is not None)
        rows.append({"target": "whole request through the node (service round trip, trajectory included) / "
                               "RRTConnect solve + simplify, median",
                     "measured": f"{_fmt_x(med)} ({per})", "goal": "<= 0.5x", "met": med <= 0.5})
    node = [p for p in pairs if p["node"] and p["rrt_ok"]]
    if node:
        solved = sum(p["node_ok"] for p in node)
        rows.append({"target": "node: requests answered with a trajectory where RRTConnect succeeds",
                     "measured": f"{solved}/{len(node)}", "goal": "100 %", "met": solved == len(node)})
    free = [r["time"] for r in records if r["planner"] == "node_free" and r["success"]]
    if free:
        med, p95 = _median(free), _pct(free, 95)
        rows.append({"target": "service round trip, task whose straight line is free (median, p95)",
                     "measured": f"{med * 1e3:.1f} ms, {p95 * 1e3:.1f} ms", "goal": "median <= 20 ms",
                     "met": med <= 0.020})
    expansions = sum(r.get("expansions") or 0 for r in checked)
    if expansions:
        outside = sum(r["time"] - (r.get("collision_time") or 0.0) for r in checked) / expansions
        rows.append({"target": "time outside collision calls per expansion (planning time minus time inside "
                               "Pinocchio/Coal collision calls, summed over plans, over their expansions)",
                     "measured": f"{outside * 1e6:.0f} us ({expansions} expansions)",
                     "goal": "<= 60 us (scripts/time_split.py splits it finer)", "met": outside <= 60e-6})
    return rows
