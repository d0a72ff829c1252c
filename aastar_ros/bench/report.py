"""Markdown report of a benchmark run: machine, versions, command, summary table, targets, learning rules."""

from __future__ import annotations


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
            run = report["learning"][s]["rules"][name]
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


def markdown(report: dict) -> str:
    """Return the whole report as Markdown."""
    m, v, o = report["machine"], report["versions"], report["options"]
    po = report.get("planner_options", {})
    out = [
        "# aastar bench",
        "",
        f"Command: `{report['command']}`  ",
        f"Machine: {m['cpu']}, {m['nproc']} cores (shared with other jobs while measured), {m['os']}, "
        f"Python {m['python']}  ",
        "Versions: " + ", ".join(f"{k} {val}" for k, val in v.items() if val) + "  ",
        f"Started {report['started']}, wall time {report['wall_time_s']:.0f} s; seed {o['seed']} "
        f"(OMPL process seed and training tasks), {o['repetitions']} repetitions, planners interleaved per task.",
        "",
        f"Settings: checker resolution {report['checker'].get('resolution_rad')} rad (OMPL's longest valid segment "
        f"set to it), obstacle margin {report['checker'].get('margin_m')} m, AA* unit step {po.get('joint_step')} "
        f"rad, starting eps {po.get('epsilon')} (single pass: "
        f"time to first solution), workspace guide {'on' if po.get('guide') else 'off'} after "
        f"{po.get('guide_after')} expansions (one row with it off), first-solution budget {o['budget_s']} s, anytime and optimising-OMPL budget "
        f"{o['anytime_budget_s']} s, BFS <= {o['bfs_max_expansions']} and exact A* <= {o['astar_max_expansions']} "
        f"expansions, OMPL simplifier {o['simplify_time_s']} s (timed separately; also applied to AA* paths for "
        f"the 'simplified' column), {o['learning_steps']} learning steps.",
        "",
        "Times, counts and lengths are medians over successful runs; path length is the sum of segment L2 norms in "
        "joint space; validity checks count Pinocchio/Coal state checks (motion checks included); "
        "'in collision calls' is the share of planning time spent inside Pinocchio/Coal. Every raw and simplified "
        "path was re-checked densely (a quarter of the resolution) for contact (margin "
        f"{report['checker'].get('recheck_margin_m', report['checker'].get('margin_m'))} m); failures are named in "
        "the planner column.",
        "",
        "## All task sets",
        "",
        summary_table(report, "all"),
        "",
        "## Targets (issue 5)",
        "",
        targets_table(report),
        "",
        "## Targets (issue 3)",
        "",
        targets_table(report, "targets_issue3"),
        "",
        "## Learning rules (training tasks only; best step kept by fewest unsolved, then total expansions)",
        "",
        rules_table(report),
        "",
    ]
    for name, info in report["task_sets"].items():
        src = report["learning"][name]["training_source"]
        out += [f"## Task set {name} (scene {info['scene']}, {len(info['tasks'])} tasks; training: {src})", "",
                summary_table(report, name), ""]
    return "\n".join(out)
