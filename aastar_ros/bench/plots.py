"""PNG plots of a benchmark report (matplotlib, Agg backend)."""

from __future__ import annotations

from pathlib import Path


def _pyplot():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def write_plots(report: dict, out_dir: Path) -> list[str]:
    """Write times.png, learning.png (when learning ran) and time_vs_length.png into out_dir; return their names."""
    plt = _pyplot()
    out_dir = Path(out_dir)
    records = report["records"]
    keys = list(report["planners"])
    names = []

    # Time distribution per planner (successful runs), log scale.
    fig, ax = plt.subplots(figsize=(10, 5))
    data = [[r["time"] for r in records if r["planner"] == k and r["success"]] or [float("nan")] for k in keys]
    ax.boxplot(data, whis=(5, 95), showfliers=True)
    ax.set_xticks(range(1, len(keys) + 1), [f"{k}\n{sum(r['success'] for r in records if r['planner'] == k)}/"
                                            f"{sum(r['planner'] == k for r in records)}" for k in keys],
                  rotation=20, fontsize=8)
    ax.set_yscale("log")
    ax.set_ylabel("planning time [s] (successful runs)")
    ax.set_title("Planning time per planner (whiskers 5-95 %)")
    ax.grid(True, axis="y", alpha=0.3)
    fig.tight_layout()
    fig.savefig(out_dir / "times.png", dpi=110)
    plt.close(fig)
    names.append("times.png")

    # Learning curves: training expansions per step, per rule and task set (runs that learned only).
    sets = [name for name, info in report.get("learning", {}).items() if info.get("rules") and "same" in info]
    if not sets:
        return names + _time_vs_length(plt, records, keys, out_dir)
    fig, axes = plt.subplots(1, max(1, len(sets)), figsize=(4.5 * max(1, len(sets)), 4), squeeze=False)
    for ax, name in zip(axes[0], sets):
        info = report["learning"][name]
        for rule, run in info["rules"].items():
            steps = [c["step"] for c in run["curve"]]
            exp = [max(c["expansions"], 1) for c in run["curve"]]
            style = "-o" if rule == report["chosen_rule"] else "--."
            ax.plot(steps, exp, style, label=rule, markersize=3)
        same = info["same"]["curve"]
        ax.plot([c["step"] for c in same], [max(c["expansions"], 1) for c in same], ":k", label="same tasks")
        ax.set_yscale("log")
        ax.set_xlabel("learning step")
        ax.set_ylabel("total expansions over the tasks")
        ax.set_title(name, fontsize=9)
        ax.grid(True, alpha=0.3)
    axes[0][0].legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(out_dir / "learning.png", dpi=110)
    plt.close(fig)
    names.append("learning.png")

    return names + _time_vs_length(plt, records, keys, out_dir)


def _time_vs_length(plt, records, keys, out_dir: Path) -> list[str]:
    """Write time_vs_length.png: planning time against raw path length per planner."""
    fig, ax = plt.subplots(figsize=(7, 5))
    for k in keys:
        pts = [(r["time"], r["path_length"]) for r in records if r["planner"] == k and r["success"]
               and r["path_length"] is not None]
        if pts:
            ax.scatter([p[0] for p in pts], [p[1] for p in pts], s=12, label=k, alpha=0.7)
    ax.set_xscale("log")
    ax.set_xlabel("planning time [s]")
    ax.set_ylabel("path length [rad] (raw path)")
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(out_dir / "time_vs_length.png", dpi=110)
    plt.close(fig)
    return ["time_vs_length.png"]
