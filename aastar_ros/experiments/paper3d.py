"""The paper's 3D experiment: Table 1, Fig. 3 and Fig. 4, reproduced on our own world.

One run plans the same task (move the L-shaped object through the bottleneck, see
`world3d.py`) with

- breadth-first search over the rows of A_0 (`core.breadth_first_search`),
- standard A*: `core.plan` with the unit matrix A_0 (the same search code, heuristic and
  tie-breaking as Adaptive AA*; no handicap), and
- Adaptive AA*: learning step n plans with A_n, the matrix after n updates of the learning
  rule (A_0 -> plan -> update -> A_1 -> plan -> ...). So "AA* (1 learning step)" in the
  table is the plan made with A_1, and A_14 is the matrix after 14 updates. Every plan is
  exact (epsilon = 1).

Writes ``paper3d.json`` (all figures, every learning step with its matrix), ``fig3_paths.png``
and ``fig4_learning.png`` into the output folder, and prints the paper's Table 1 beside ours.

Run: ``aastar paper [--out runs/paper]`` or ``python -m aastar_ros.experiments.paper3d``.

The default rule (top_k = 1) is the one that reproduces the paper's learning curve and A_14.
``--top-k 0`` rewards every row used by P_opt instead: it learns faster and cuts #r_C far more,
but its long rows end in plans that need the fallback to A_0 after about a dozen steps.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import platform
import sys
import time
from dataclasses import asdict, dataclass, replace
from pathlib import Path

import numpy as np

from aastar_ros.core import (AdaptiveMatrix, LearnedMatrix, LearningRule, PlanResult, SearchExhaustedError,
                             SearchOptions, breadth_first_search, plan)

from .world3d import WORLDS, World3D, WorldSpec

#: Table 1 of the paper: (#P_opt, #r_C, time in seconds).
PAPER_TABLE = {
    "breadth-first search": (137, 455989, 4422),
    "standard A*": (137, 153811, 2190),
    "AA* (1 learning step)": (133, 3651, 2),
    "AA* (3 learning steps)": (77, 3480, 1),
    "AA* (14 learning steps)": (33, 8723, 7),
}

#: The paper's A_14 (moves x, y, theta in 5 deg steps; cost).
PAPER_A14 = np.array([
    [-1.0, 0.0, 0.0, 1.0], [7.0, 0.0, 0.0, 7.0],
    [0.0, -1.0, 0.0, 1.0], [0.0, 6.0, 0.0, 6.0],
    [0.0, 0.0, -2.0, 2.0], [0.0, 0.0, 2.0, 2.0],
])

#: Learning steps drawn in Fig. 3 and listed in Table 1.
FIGURE_STEPS = (1, 3, 14)

#: The rule setting that reproduces the paper: one unit on the weight vector of the row with the
#: largest share of P_opt per step (its Table 1 beside ours: docs/paper_experiment.md).
DEFAULT_RULE = LearningRule(increment=1.0, top_k=1)

#: A second series run beside the paper's rule: the three rows of largest share gain one unit per
#: step; its matrices are no longer the paper's.
COMPARE_RULE = LearningRule(increment=1.0, top_k=3)

DIM_NAMES = ("x", "y", "theta")


@dataclass(frozen=True)
class ExperimentOptions:
    """Options of one run of the experiment."""

    world: str = "paper"
    steps: int = 20
    out: str = "runs/paper"
    precompute: bool = True
    run_bfs: bool = True
    figures: bool = True
    progress: bool = True
    rule: LearningRule = DEFAULT_RULE
    compare_rule: LearningRule | None = COMPARE_RULE


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Add the options of ``aastar paper``."""
    d = ExperimentOptions()
    r = DEFAULT_RULE
    parser.add_argument("--out", default=d.out, help=f"output folder (default {d.out})")
    parser.add_argument("--world", choices=sorted(WORLDS), default=d.world,
                        help="paper: 118x118x72 reference points (default); small: 40x40x36 for a quick run")
    parser.add_argument("--steps", type=int, default=d.steps, help=f"learning steps (default {d.steps})")
    parser.add_argument("--lazy", action="store_true",
                        help="compute collisions on demand with a fresh cache per plan instead of "
                             "precomputing the whole grid once")
    parser.add_argument("--no-bfs", action="store_true", help="skip breadth-first search")
    parser.add_argument("--no-figures", action="store_true", help="write JSON only")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")
    g = parser.add_argument_group("learning rule (core LearningRule)")
    g.add_argument("--increment", type=float, default=r.increment, help=f"default {r.increment}")
    g.add_argument("--top-k", type=int, default=r.top_k,
                   help=f"rows rewarded per step, 0 = every row used (default {r.top_k})")
    g.add_argument("--min-share", type=float, default=r.min_share, help=f"default {r.min_share}")
    g.add_argument("--proportional", action="store_true", help="scale the increment by the row's share")
    g.add_argument("--decay", type=float, default=r.decay, help=f"default {r.decay}")
    g.add_argument("--prune-threshold", type=float, default=r.prune_threshold, help="Phi (default none)")
    g.add_argument("--seed", type=int, default=r.seed, help=f"default {r.seed}")
    g.add_argument("--compare-top-k", type=int, default=COMPARE_RULE.top_k,
                   help=f"top_k of a second learning series run beside the first, 0 = every row used "
                        f"(default {COMPARE_RULE.top_k})")
    g.add_argument("--no-compare", action="store_true", help="run the first learning series only")


def options_from_args(args: argparse.Namespace) -> ExperimentOptions:
    """Build ExperimentOptions from parsed arguments."""
    if args.steps < 0:
        raise ValueError(f"--steps must be >= 0, got {args.steps}")
    rule = LearningRule(increment=args.increment, top_k=None if args.top_k == 0 else args.top_k,
                        min_share=args.min_share, proportional=args.proportional, decay=args.decay,
                        prune_threshold=args.prune_threshold, seed=args.seed)
    compare = None if args.no_compare else LearningRule(
        increment=args.increment, top_k=None if args.compare_top_k == 0 else args.compare_top_k,
        min_share=args.min_share, proportional=args.proportional, decay=args.decay,
        prune_threshold=args.prune_threshold, seed=args.seed)
    return ExperimentOptions(world=args.world, steps=args.steps, out=args.out, precompute=not args.lazy,
                             run_bfs=not args.no_bfs, figures=not args.no_figures,
                             progress=not args.no_progress, rule=rule, compare_rule=compare)


# ---------------------------------------------------------------------------------------------- run
class _Worlds:
    """Hand out the world for each plan: one precomputed grid, or a fresh lazy one per plan."""

    def __init__(self, spec: WorldSpec, precompute: bool):
        self.spec, self.precompute = spec, precompute
        self.shared = World3D(spec)
        self.precompute_time_s = self.shared.precompute() if precompute else 0.0

    def get(self) -> World3D:
        return self.shared if self.precompute else World3D(self.spec)


def _record(result: PlanResult, world: World3D, before: int, name: str) -> dict:
    # grid_points_computed: reference points whose collision Coal computed during this plan
    # (0 when the grid was precomputed).
    return {"algorithm": name, **result.stats(),
            "grid_points_computed": int(world.stats.states_computed - before),
            "rows": list(result.rows), "path": np.asarray(result.path).tolist()}


def _plan_learned(learned: LearnedMatrix, start, goal, world: World3D, options: SearchOptions) -> PlanResult:
    """Plan with the learned matrix as the paper does; only if it exhausts its search, with the initial matrix."""
    try:
        return plan(learned.matrix, start, goal, world.is_state_valid, world.is_motion_valid, options)
    except SearchExhaustedError:
        result = plan(learned.initial, start, goal, world.is_state_valid, world.is_motion_valid, options)
        return replace(result, matrix="initial")


def run_experiment(opts: ExperimentOptions) -> dict:
    """Run BFS, standard A* and Adaptive AA*; return every figure as a JSON-ready dict."""
    try:
        from tqdm import tqdm
    except ImportError:  # progress is a nicety, never a reason to fail
        tqdm = None
    spec = WORLDS[opts.world]
    started = time.perf_counter()
    worlds = _Worlds(spec, opts.precompute)
    a0 = AdaptiveMatrix.unit([1.0, 1.0, 1.0], names=DIM_NAMES)
    exact = SearchOptions(epsilon=1.0)
    total = opts.steps * (2 if opts.compare_rule else 1) + 1 + (1 if opts.run_bfs else 0)
    bar = tqdm(total=total, desc="aastar paper", unit="plan", disable=not opts.progress,
               file=sys.stderr) if tqdm else None

    def one(fn, name):
        world = worlds.get()
        start, goal = world.start_goal()
        before = world.stats.states_computed
        result = fn(start, goal, world)
        if bar:
            bar.set_postfix_str(f"{name}: P_opt={result.path_points} r_C={result.reference_points}")
            bar.update(1)
        return result, _record(result, world, before, name)

    out: dict = {"world_name": opts.world, "world": worlds.shared.describe(), "precompute": opts.precompute,
                 "precompute_time_s": worlds.precompute_time_s, "rule": opts.rule.to_dict(),
                 "search_options": asdict(exact), "initial_matrix": a0.table().tolist()}
    if opts.run_bfs:
        _, out["bfs"] = one(lambda s, g, w: breadth_first_search(a0, s, g, w.is_state_valid, w.is_motion_valid),
                            "breadth-first search")
    first, out["astar"] = one(lambda s, g, w: plan(a0, s, g, w.is_state_valid, w.is_motion_valid, exact),
                              "standard A*")

    def series(rule: LearningRule, label: str) -> list[dict]:
        learned = LearnedMatrix.fresh(a0, rule)
        # Step 0 of a learning run is the plan with A_0, which is standard A* itself.
        last = first
        steps = [{"step": 0, **{k: v for k, v in out["astar"].items() if k != "algorithm"},
                  "A": a0.table().tolist(), "rewarded": [], "pruned": []}]
        for n in range(1, opts.steps + 1):
            learned = learned.update(last)
            matrix = learned.matrix
            last, rec = one(lambda s, g, w: _plan_learned(learned, s, g, w, exact), f"{label} step {n}")
            rec.pop("algorithm")
            steps.append({"step": n, **rec, "A": matrix.table().tolist(),
                          "rewarded": learned.history[-1]["rewarded"],
                          "pruned": learned.history[-1]["pruned"]})
        return steps

    out["steps"] = series(opts.rule, "AA*")
    out["best_step"] = best_step(out["steps"])
    out["targets"] = targets(out["astar"], out["steps"])
    if opts.compare_rule is not None:
        steps = series(opts.compare_rule, f"AA* top_k={opts.compare_rule.top_k}")
        out["compare"] = {"rule": opts.compare_rule.to_dict(), "steps": steps, "best_step": best_step(steps),
                          "targets": targets(out["astar"], steps)}
    if bar:
        bar.close()
    out["total_time_s"] = time.perf_counter() - started
    out["paper"] = {"table1": {k: list(v) for k, v in PAPER_TABLE.items()}, "A14": PAPER_A14.tolist()}
    out["machine"] = {"python": platform.python_version(), "platform": platform.platform(),
                      "cpus": os.cpu_count()}
    return out


def best_step(steps: list[dict]) -> int:
    """Return the learning step (>= 1) with the fewest #P_opt, 0 if there is none."""
    return int(min(range(1, len(steps)), key=lambda i: (steps[i]["path_points"], i))) if len(steps) > 1 else 0


def targets(base: dict, steps: list[dict]) -> dict:
    """Return the issue's two targets as measured in one learning series (steps 1..20 against A_0)."""
    learned = [s for s in steps[1:21] if s.get("matrix", "adaptive") == "adaptive"]
    if not learned:
        return {}
    p_best = min(learned, key=lambda s: (s["path_points"], s["step"]))
    r_best = min(learned, key=lambda s: (s["reference_points"], s["step"]))
    p_ratio = base["path_points"] / p_best["path_points"]
    r_ratio = base["reference_points"] / r_best["reference_points"]
    return {
        "path_points_ratio": p_ratio, "path_points_step": p_best["step"], "path_points_met": p_ratio >= 3.0,
        "reference_points_ratio": r_ratio, "reference_points_step": r_best["step"],
        "reference_points_met": r_ratio >= 10.0,
    }


# ---------------------------------------------------------------------------------------------- report
def _fmt_int(v) -> str:
    return "-" if v is None else f"{int(v):,}".replace(",", " ")


def table_rows(out: dict) -> list[tuple]:
    """Return (name, paper figures or None, our record) for Table 1 and the extra rows."""
    rows = []
    if "bfs" in out:
        rows.append(("breadth-first search", PAPER_TABLE["breadth-first search"], out["bfs"]))
    rows.append(("standard A*", PAPER_TABLE["standard A*"], out["astar"]))
    steps = out["steps"]
    for n in FIGURE_STEPS:
        if n < len(steps):
            label = f"AA* ({n} learning step{'s' if n > 1 else ''})"
            rows.append((label, PAPER_TABLE.get(label), steps[n]))
    best = out.get("best_step", 0)
    if best and best not in FIGURE_STEPS:
        rows.append((f"AA* ({best} learning steps, fewest P_opt)", None, steps[best]))
    last = len(steps) - 1
    if last > 0 and last not in FIGURE_STEPS and last != best:
        rows.append((f"AA* ({last} learning steps)", None, steps[last]))
    comp = out.get("compare")
    if comp:
        name = f"AA* top_k={comp['rule']['top_k']}"
        csteps, t = comp["steps"], comp["targets"]
        picks = []
        for n, why in ((t.get("path_points_step"), "fewest P_opt"), (t.get("reference_points_step"), "fewest r_C"),
                       (len(csteps) - 1, "last")):
            if n and n not in [p for p, _ in picks]:
                picks.append((n, why))
        for n, why in sorted(picks):
            rows.append((f"{name} ({n} learning step{'s' if n > 1 else ''}, {why})", None, csteps[n]))
    return rows


def markdown_table(out: dict) -> str:
    """Return Table 1, the paper's figures beside ours, as Markdown."""
    head = ("| algorithm | #P_opt paper | #P_opt ours | #r_C paper | #r_C ours | time [s] paper | time [s] ours "
            "| expansions | cost |")
    lines = [head, "|" + "---|" * 9]
    for name, paper, rec in table_rows(out):
        p = paper or (None, None, None)
        if rec.get("matrix") == "initial":
            name += " [fell back to A_0]"
        lines.append(f"| {name} | {_fmt_int(p[0])} | {rec['path_points']} | {_fmt_int(p[1])} | "
                     f"{_fmt_int(rec['reference_points'])} | {_fmt_int(p[2])} | {rec['time']:.2f} | "
                     f"{_fmt_int(rec['expansions'])} | {rec['cost']:g} |")
    return "\n".join(lines)


def matrix_text(ours, paper=PAPER_A14) -> str:
    """Return our matrix beside the paper's A_14, row by row."""
    ours = np.asarray(ours)
    lines = ["  ours (x, y, theta, cost)        paper A_14"]
    for i in range(len(ours)):
        o = " ".join(f"{v:+5.1f}" for v in ours[i])
        p = " ".join(f"{v:+5.1f}" for v in paper[i]) if i < len(paper) else ""
        lines.append(f"  {o}    {p}")
    return "\n".join(lines)


def report(out: dict) -> str:
    """Return the text printed at the end of a run."""
    w = out["world"]
    parts = [f"World: {' x '.join(map(str, w['grid']))} = {w['reference_points']:,} reference points, "
             f"{w['theta_step_deg']:g} deg per orientation step; start {w['start']}, goal {w['goal']}.",
             (f"Collision grid precomputed with Coal in {out['precompute_time_s']:.1f} s."
              if out["precompute"] else "Collisions computed on demand (fresh cache per plan)."),
             "AA* (n learning steps) = the plan made with A_n, the matrix after n updates of the rule.",
             "", markdown_table(out), ""]
    steps = out["steps"]
    n = 14 if len(steps) > 14 else len(steps) - 1
    parts.append(f"A_{n} (after {n} updates) beside the paper's A_14:")
    parts.append(matrix_text(steps[n]["A"]))
    same = [s["step"] for s in steps if np.array_equal(np.asarray(s["A"]), PAPER_A14)]
    if same:
        parts.append(f"The paper's A_14 is our A_{same[0]} exactly (learning step {same[0]}: "
                     f"#P_opt {steps[same[0]]['path_points']}).")
    series = [(f"paper rule (top_k={out['rule']['top_k']})", out.get("targets") or {})]
    if out.get("compare"):
        series.append((f"top_k={out['compare']['rule']['top_k']}", out["compare"]["targets"]))
    for name, t in series:
        if not t:
            continue
        parts += ["", f"Targets, {name}, learning steps 1..20 against standard A* (plans with the learned matrix):",
                  f"  #P_opt {t['path_points_ratio']:.2f}x smaller (step {t['path_points_step']}; target >= 3x): "
                  f"{'met' if t['path_points_met'] else 'NOT met'}",
                  f"  #r_C   {t['reference_points_ratio']:.2f}x smaller (step {t['reference_points_step']}; "
                  f"target >= 10x): {'met' if t['reference_points_met'] else 'NOT met'}"]
    for name, steps_of in ((series[0][0], out["steps"]), *(((series[1][0], out["compare"]["steps"]),)
                                                             if out.get("compare") else ())):
        fallbacks = [s["step"] for s in steps_of if s.get("matrix") == "initial"]
        if fallbacks:
            parts.append(f"{name}: the learned matrix exhausted the search at steps {fallbacks}; "
                         f"those plans fell back to A_0.")
    parts.append(f"Total run time {out['total_time_s']:.1f} s.")
    return "\n".join(parts)


# ---------------------------------------------------------------------------------------------- figures
def _draw_world(ax, world: World3D) -> None:
    from matplotlib.patches import Rectangle
    s = world.spec
    for o in world.obstacles:
        if o.name.startswith("wall"):
            ax.add_patch(Rectangle((o.x_min, o.y_min), o.x_max - o.x_min, o.y_max - o.y_min,
                                   facecolor="0.45", edgecolor="0.2", hatch="//"))
    ax.add_patch(Rectangle((-0.5, -0.5), s.nx, s.ny, fill=False, edgecolor="0.2", linewidth=1.5))
    ax.set_xlim(-2, s.nx + 1)
    ax.set_ylim(-2, s.ny + 1)
    ax.set_aspect("equal")
    ax.set_xlabel("x [grid units]")
    ax.set_ylabel("y [grid units]")


def draw_figures(out: dict, folder: Path) -> list[Path]:
    """Draw Fig. 3 (paths after 1, 3, 14 steps) and Fig. 4 (learning curve); return the files."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.patches import Polygon

    world = World3D(WORLDS[out["world_name"]])
    steps = out["steps"]
    shown = [n for n in FIGURE_STEPS if n < len(steps)] or [len(steps) - 1]
    fig, axes = plt.subplots(1, len(shown), figsize=(5.2 * len(shown), 5.4), squeeze=False)
    for ax, n in zip(axes[0], shown):
        _draw_world(ax, world)
        path = np.asarray(steps[n]["path"])
        every = max(1, len(path) // 12)
        for i, q in enumerate(path):
            if i % every == 0 or i == len(path) - 1:
                ax.add_patch(Polygon(world.outline(*q), closed=True, fill=False,
                                     edgecolor="tab:blue", linewidth=0.8, alpha=0.8))
        ax.plot(path[:, 0], path[:, 1], "-o", color="tab:red", markersize=2.5, linewidth=1.0)
        (sx, sy, _), (gx, gy, _) = path[0], path[-1]
        ax.annotate("S", (sx, sy), xytext=(-12, -12), textcoords="offset points", fontweight="bold")
        ax.annotate("D", (gx, gy), xytext=(4, 6), textcoords="offset points", fontweight="bold")
        ax.set_title(f"after {n} learning step{'s' if n > 1 else ''}: #P_opt = {steps[n]['path_points']}")
    fig.suptitle("Optimal paths of Adaptive AA* (L-shaped object through the bottleneck)")
    fig.tight_layout()
    f3 = folder / "fig3_paths.png"
    fig.savefig(f3, dpi=110)
    plt.close(fig)

    fig, ax = plt.subplots(figsize=(7, 4.2))
    xs = [s["step"] for s in steps]
    ax.plot(xs, [s["path_points"] for s in steps], "-o", color="tab:blue", label="#P_opt, paper rule")
    ax.set_xlabel("learning step")
    ax.set_ylabel("#P_opt (reference points on the optimal path)", color="tab:blue")
    ax.set_xticks(xs)
    ax.grid(alpha=0.3)
    ax2 = ax.twinx()
    ax2.plot(xs, [s["reference_points"] for s in steps], "--s", color="tab:orange", markersize=3,
             label="#r_C, paper rule")
    ax2.set_ylabel("#r_C (reference points computed)", color="tab:orange")
    ax2.set_ylim(bottom=0)
    comp = out.get("compare")
    if comp:
        cs = comp["steps"]
        label = f"top_k={comp['rule']['top_k']}"
        ax.plot([s["step"] for s in cs], [s["path_points"] for s in cs], ":o", color="tab:blue", alpha=0.45,
                markersize=3, label=f"#P_opt, {label}")
        ax2.plot([s["step"] for s in cs], [s["reference_points"] for s in cs], ":s", color="tab:orange",
                 alpha=0.45, markersize=3, label=f"#r_C, {label}")
    lines = ax.get_lines() + ax2.get_lines()
    ax.legend(lines, [ln.get_label() for ln in lines], fontsize=8, loc="upper right")
    ax.set_title("Learning progress (step 0 = A_0, standard A*)")
    fig.tight_layout()
    f4 = folder / "fig4_learning.png"
    fig.savefig(f4, dpi=110)
    plt.close(fig)
    return [f3, f4]


# ---------------------------------------------------------------------------------------------- entry
def run(args: argparse.Namespace) -> int:
    """Run the experiment for ``aastar paper``; return the exit code."""
    try:
        opts = options_from_args(args)
    except ValueError as exc:
        print(f"aastar paper: {exc}", file=sys.stderr)
        return 2
    folder = Path(opts.out)
    folder.mkdir(parents=True, exist_ok=True)
    out = run_experiment(opts)
    files = []
    if opts.figures:
        files = draw_figures(out, folder)
    json_path = folder / "paper3d.json"
    tmp = json_path.with_suffix(".json.tmp")
    tmp.write_text(json.dumps(_plain(out), indent=1, allow_nan=False))
    tmp.replace(json_path)
    print(report(out))
    print("Wrote " + ", ".join(str(p) for p in [json_path, *files]))
    return 0


def _plain(value):
    """Return value with numpy scalars and arrays as Python values and NaN as None (strict JSON)."""
    if isinstance(value, dict):
        return {str(k): _plain(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_plain(v) for v in value]
    if isinstance(value, np.ndarray):
        return _plain(value.tolist())
    if isinstance(value, np.generic):
        value = value.item()
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value


def main(argv=None) -> int:
    """Run as ``python -m aastar_ros.experiments.paper3d``."""
    parser = argparse.ArgumentParser(prog="python -m aastar_ros.experiments.paper3d",
                                     description=__doc__.splitlines()[0])
    add_arguments(parser)
    return run(parser.parse_args(argv))


if __name__ == "__main__":
    sys.exit(main())
