"""The Markdown page of a benchmark run (docs/benchmarks.md): command, commit, machine, seeds, then the tables.

Written by the command itself from its records (bench/records.py), never by hand.
"""

from __future__ import annotations

from .compare import _fmt_x as _x


def _ms(value) -> str:
    return "-" if value is None else f"{value * 1e3:.1f}"


def _num(value, fmt="{:.0f}") -> str:
    return "-" if value is None else fmt.format(value)


def summary_table(report: dict, group: str = "all") -> str:
    """Return the summary rows of `group` as a Markdown table."""
    lines = ["| planner | success | time median [ms] | time p95 [ms] | first sol. median [ms] | expansions / "
             "vertices | validity checks | path length [rad] | simplified [rad] | #P_opt | eps | in collision "
             "calls |",
             "|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for row in report["summary"]:
        if row["group"] != group:
            continue
        label = report["planners"][row["planner"]]
        if row["planner"] == "ompl_optimal":
            label += f" ({report['options']['ompl_optimal']})"
        valid = ""
        if row["raw_invalid"]:
            valid += f" (raw path fails the dense re-check in {row['raw_invalid']} runs)"
        if row["simplified_invalid"]:
            valid += f" [simplified fails dense re-check: {row['simplified_invalid']}]"
        lines.append(
            f"| {label}{valid} | {row['solved']}/{row['runs']} | {_ms(row['time_median'])} | {_ms(row['time_p95'])} "
            f"| {_ms(row['first_time_median'])} | {_num(row['expansions_median'])} | {_num(row['checks_median'])} "
            f"| {_num(row['length_median'], '{:.2f}')} | {_num(row['simplified_median'], '{:.2f}')} "
            f"| {_num(row['points_median'])} | {_num(row['epsilon_median'], '{:.2f}')} "
            f"| {_num(None if row['collision_share'] is None else row['collision_share'] * 100, '{:.0f} %')} |")
    return "\n".join(lines)


def rules_table(report: dict) -> str:
    """Return the learning-rule comparison: per rule and task set, training expansions at step 0 and at the best step."""
    sets = list(report["learning"])
    head = "| rule | parameters | " + " | ".join(f"{s}: best step, expansions (x of step 0), solved" for s in sets) + " |"
    lines = [head, "|---|---|" + "---|" * len(sets)]
    for name, info in report["rules"].items():
        cells = []
        for s in sets:
            run = report["learning"][s]["rules"].get(name)
            if run is None:
                cells.append("-")
                continue
            first, best = run["curve"][0], run["curve"][run["best_step"]]
            factor = best["expansions"] / first["expansions"] if first["expansions"] else float("nan")
            cells.append(f"{run['best_step']}, {best['expansions']} ({factor:.2f}x), {best['solved']}/{best['tasks']}")
        mark = " **(chosen)**" if name == report["chosen_rule"] else ""
        lines.append(f"| {name}{mark} | {info['label']} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def targets_table(report: dict, key: str = "targets") -> str:
    """Return issue 5's targets (or another list of target rows, by report key) with the measured values."""
    lines = ["| target | measured | goal | met |", "|---|---|---|---|"]
    for row in report.get(key, []):
        met = "-" if row["met"] is None else ("yes" if row["met"] else "no")
        lines.append(f"| {row['target']} | {row['measured']} | {row['goal']} | {met} |")
    return "\n".join(lines)


def per_type_table(report: dict) -> str:
    """Return the per-workcell-type ratios against RRTConnect (bench/compare.py) as a Markdown table."""
    lines = ["| type | task sets | tasks x reps | RRTConnect solved | AA* solved where RRTConnect did | AA* time / "
             "RRTConnect: median | p90 | worst | AA* length / RRTConnect simplified: median | AA* dense re-check "
             "failures | node request / RRTConnect solve + simplify: median | node solved where RRTConnect did | "
             "free-line round trip: median [ms] |",
             "|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for row in report.get("per_type", []):
        name = "**all**" if row["type"] == "all" else row["type"]
        aa = f"{row['aa_solved']}/{row['aa_measured']}" if row["aa_measured"] else "-"
        node = f"{row['node_solved']}/{row['node_measured']}" if row["node_measured"] else "-"
        length = "-" if row["length_ratio_median"] is None else f"{row['length_ratio_median']:.2f}"
        free = _ms(row["free_roundtrip_median"]) if row["free_measured"] else "-"
        lines.append(f"| {name} | {row['task_sets']} | {row['pairs']} | {row['rrt_solved']}/{row['pairs']} | {aa} "
                     f"| {_x(row['time_ratio_median'])} | {_x(row['time_ratio_p90'])} | {_x(row['time_ratio_max'])} "
                     f"| {length} | {row['aa_invalid'] if row['aa_measured'] else '-'} "
                     f"| {_x(row['node_ratio_median'])} | {node} | {free} |")
    return "\n".join(lines)


def fixed_cost_table(report: dict) -> str:
    """Return the fixed-cost rows (bench/fixed_cost.py): round trips beside the echo's, the node's phase medians."""
    from .fixed_cost import PHASES

    rows = report.get("fixed_cost") or []
    phases = [p for p in PHASES if any(p in r["phases"] for r in rows)]
    lines = ["| request | answered | round trip median [ms] | p95 [ms] | x echo | planning_time median [ms] | "
             "outside the callback [ms] | answered by | " + " | ".join(f"{p} [ms]" for p in phases) + " |",
             "|---|---|---|---|---|---|---|---|" + "---|" * len(phases)]
    for r in rows:
        by = ", ".join(f"{k} {v}" for k, v in sorted(r["answered_by"].items())) or "-"
        lines.append(f"| {r['label']} | {r['solved']}/{r['runs']} | {_ms(r['roundtrip_median'])} "
                     f"| {_ms(r['roundtrip_p95'])} | {_x(r['x_echo'])} | {_ms(r['planning_median'])} "
                     f"| {_ms(r['outside_median'])} | {by} | "
                     + " | ".join(_ms(r["phases"].get(p)) for p in phases) + " |")
    return "\n".join(lines)


def task_table(report: dict) -> str:
    """Return one row per task and repetition: RRTConnect, AA* and the node side by side."""
    from .compare import DEFAULT_PLANNER, by_pair

    recs = report["records"]
    rrt, aa, node = by_pair(recs, "rrtconnect"), by_pair(recs, DEFAULT_PLANNER), by_pair(recs, "node")
    lines = ["| task set | task | rep | RRTConnect solve [ms] | + simplify [ms] | AA* [ms] | AA* expansions | "
             "AA* / RRTConnect | node round trip [ms] | node planning [ms] |",
             "|---|---|---|---|---|---|---|---|---|---|"]
    for key in sorted(set(rrt) | set(aa) | set(node)):
        r, a, n = rrt.get(key), aa.get(key), node.get(key)

        def t(rec, field="time"):
            if rec is None:
                return "-"
            if not rec["success"]:
                return "failed"
            return _ms(rec.get(field))
        ratio = (_x(a["time"] / r["time"]) if r and a and r["success"] and a["success"] and r["time"] else "-")
        lines.append(f"| {key[0]} | {key[1]} | {key[2]} | {t(r)} | {t(r, 'simplify_time')} | {t(a)} "
                     f"| {_num(a['expansions']) if a else '-'} | {ratio} | {t(n)} | {t(n, 'node_planning_time')} |")
    return "\n".join(lines)


RANGE_NOTES = {
    "report": "report range: no default was chosen on these workcells",
    "tune": "tune range: defaults are chosen on these workcells; not for reporting",
    "bundled": "the bundled task sets (examples; defaults were first chosen on their training sets)",
}


def how_made() -> list[str]:
    """Return the section that says how the page, its workcells and its records are made (from the code's constants)."""
    from .seeds import REPORT_PAGE_SEEDS, REPORT_SEEDS, TUNE_SEEDS
    from .workcells import TYPES, GeneratorOptions

    g = GeneratorOptions()
    return [
        "## How this page is made", "",
        f"- Workcells: `aastar tasks generate --seed N --count K` (aastar_ros/bench/workcells.py). The type of seed N "
        f"is ({', '.join(TYPES)})[N % {len(TYPES)}]; every size and distance is a fraction of the robot's reach "
        f"(shoulder height, shoulder to tool point at q = 0). Each workcell holds {g.tasks} tasks whose straight "
        f"joint-space line collides, start and goal valid with the node's margin and at least {g.min_joint_move} rad "
        f"(largest joint) and {g.min_tool_move} m (tool point) apart, each solved by OMPL RRTConnect on the node's "
        f"checker within {g.proof_checks:,} state checks, and {g.free_tasks} tasks whose straight line is free "
        f"(`*_free.yaml`). One process per workcell, OMPL seeded with the workcell's seed and a proof bounded by "
        f"checks, not time: a seed gives byte-identical files.",
        f"- Seeds (aastar_ros/bench/seeds.py): every default is chosen on tune seeds {TUNE_SEEDS.start}-"
        f"{TUNE_SEEDS.stop - 1} (`scripts/planner_sweep.py --seeds A-B` refuses any other seed); the published page "
        f"reports report seeds {REPORT_SEEDS.start}-{REPORT_SEEDS.stop - 1}, which no choice has seen "
        f"(`aastar bench --generated --seeds {REPORT_PAGE_SEEDS} --node --markdown docs/benchmarks.md`).",
        "- Records: every plan appends one JSON line to the record file as it ends (bench/records.py: a `run` "
        "header, `task_set` lines, one `plan` line per plan call or node request, an `end` line); a killed run keeps "
        "every finished line. `aastar bench --from-records FILE --markdown PAGE` rebuilds this page from them; "
        "`--time-budget S` starts no plan after S seconds and writes the tables of what was measured; "
        "`--planners a,b` measures a subset.",
        "",
    ]


def markdown(report: dict) -> str:
    """Return the whole page as Markdown."""
    m, v, o = report["machine"], report["versions"], report["options"]
    po = report.get("planner_options", {})
    seeds = report.get("seeds", {})
    label = seeds.get("range", "bundled")
    workcells = f"workcells {seeds['workcells']} ({RANGE_NOTES.get(label, label)})" if seeds.get("workcells") \
        else RANGE_NOTES.get(label, label)
    load = m.get("load_average")
    records = report["records"]
    out = [
        "# Benchmarks",
        "",
        "This page is written by `aastar bench` from its record file (one JSON line per plan, appended as each plan "
        "ends); do not edit it: run the command again, or rebuild the page from the records with "
        "`aastar bench --from-records FILE --markdown PAGE`.",
        "",
        f"Command: `{report['command']}`  ",
        f"Commit: {v.get('aastar_ros') or 'unknown'}; planner backend: {report.get('backend') or 'unknown'}  ",
        f"Machine: {m['cpu']}, {m['nproc']} cores (shared with other jobs while measured), {m['os']}, "
        f"Python {m['python']}" + (f"; load average {load[0]:.2f} at the start" if load else "") + "  ",
        f"Seeds: {workcells}; OMPL process seed {seeds.get('ompl', o['seed'])}, training tasks seed "
        f"{seeds.get('training_tasks', o['seed'])}  ",
        f"Run: started {report['started']}, wall time {report['wall_time_s']:.0f} s"
        + (" (to its last record)" if report["stopped"].startswith("killed") else "")
        + f", stopped: {report['stopped']}"
        + (f" (time budget {o['time_budget_s']:g} s)" if o.get("time_budget_s") else "")
        + f"; {len(records)} plan records in `{report.get('records_file', '?')}`"
        + (f", {report['torn_lines']} torn lines left out" if report.get("torn_lines") else "") + "  ",
        "Versions: " + ", ".join(f"{k} {val}" for k, val in v.items() if val and k != "aastar_ros"),
        "",
        f"Settings: checker resolution {report['checker'].get('resolution_rad')} rad (OMPL's longest valid segment "
        f"set to it), obstacle margin {report['checker'].get('margin_m')} m, AA* unit step {po.get('joint_step')} "
        f"rad, starting eps {po.get('epsilon')} (single pass: time to first solution, shortcut included), "
        f"workspace guide {'on' if po.get('guide') else 'off'} after {po.get('guide_after')} expansions, both "
        f"directions {'on' if po.get('bidirectional') else 'off'} (after {po.get('bidirectional_after')} forward "
        f"expansions), first-solution budget {o['budget_s']} s, OMPL simplifier {o['simplify_time_s']} s (timed "
        f"separately), {o['repetitions']} repetitions, planners interleaved per task (order rotated per task and "
        f"repetition). The scene's workspace grid is built untimed before the first plan, as the node builds it when "
        f"its scene is set.",
        "",
    ]
    if report.get("targets_issue13"):
        out += ["## Targets (issue 13)", "",
                "Ratios are taken per pair (the same task and repetition, the two planners measured one after the "
                "other) and then summarised; AA* is the robot planner with its defaults and the initial matrix "
                "(the node's before any learning). The node rows are its ~/plan service called by a plain rclpy "
                "client, learning and the roadmap off (the roadmap: `aastar roadmap-bench`, docs/roadmap.md).", "",
                targets_table(report, "targets_issue13"), "",
                "## Per workcell type", "", per_type_table(report), ""]
    if report.get("targets_issue22"):
        out += ["## Targets (issue 22)", "",
                "Every row from this one run: the fixed-cost rows below, the node's requests (learning and the "
                "roadmap off) and the pairs of AA* and RRTConnect per task, measured one after the other.", "",
                targets_table(report, "targets_issue22"), ""]
    if report.get("fixed_cost"):
        out += ["## Fixed cost of a request", "",
                "Per task set, a planner node with the roadmap on (a fresh roadmap, learning off) and a plain rclpy "
                "echo service in another process, called by one client, interleaved per task: the echo, a free "
                "straight line, the task the first time (new), the echo, the task again (repeated). Phase times are "
                "the node's own (its log line per plan: the pipeline's timings, then the front end's response "
                "conversion, the trajectory topic's publish and the whole service callback); 'outside the "
                "callback' is the round trip less the callback (rclpy and DDS in both processes). Medians over "
                "the requests of the row; a phase a request did not have counts as 0.", "",
                fixed_cost_table(report), ""]
    out += ["## All task sets", "", summary_table(report, "all"), "",
            "Times, counts and lengths are medians over successful runs; path length is the sum of segment L2 norms "
            "in joint space (for the node: of its trajectory's points); validity checks count Pinocchio/Coal state "
            "checks (motion checks included); 'in collision calls' is the share of planning time spent inside "
            "Pinocchio/Coal. Every raw and simplified path was re-checked densely (a quarter of the resolution) for "
            f"contact (margin {report['checker'].get('recheck_margin_m', 0.0)} m); failures are named in the planner "
            "column.", ""]
    if any(r["planner"] == "aastar_trained" for r in records) and report.get("targets"):
        out += ["## Targets (issue 5)", "", targets_table(report), ""]
    elif report.get("targets"):
        out += ["## Determinism", "", targets_table(report), ""]
    if report.get("targets_issue3"):
        out += ["## Targets (issue 3)", "", targets_table(report, "targets_issue3"), ""]
    if report.get("chosen_rule") and report.get("rules"):
        out += ["## Learning rules (training tasks only; best step kept by fewest unsolved, then total expansions)",
                "", rules_table(report), ""]
    sets = report["task_sets"]
    if any(info.get("seed") is not None for info in sets.values()):
        out += ["## Every task", "", "<details><summary>One row per task and repetition</summary>", "",
                task_table(report), "", "</details>", ""]
    else:
        for name, info in sets.items():
            src = report.get("learning", {}).get(name, {}).get("training_source")
            out += [f"## Task set {name} (scene {info['scene']}, {len(info['tasks'])} tasks"
                    + (f"; training: {src}" if src else "") + ")", "", summary_table(report, name), ""]
    out += how_made()
    return "\n".join(out)
