"""``aastar tasks generate``: seeded workcells and RRTConnect-proved tasks in the scene and task-set formats.

Exit codes: 0 every seed gave its workcell; 1 a seed gave none (the others are written); 2 usage error.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Add the actions of ``aastar tasks``."""
    from .seeds import REPORT_SEEDS, TUNE_SEEDS
    from .workcells import TYPES, GeneratorOptions

    d = GeneratorOptions()
    actions = parser.add_subparsers(dest="action", metavar="ACTION", required=True)
    gen = actions.add_parser(
        "generate", help="generate workcells and their tasks",
        description=f"Generate the workcells of seeds N ... N+K-1 around the manutec r2's reach: scenes/<type>_<seed>"
                    f".yaml, tasks/<type>_<seed>.yaml (tasks whose straight joint-space line collides, each solved by "
                    f"OMPL RRTConnect on the node's checker) and tasks/<type>_<seed>_free.yaml (straight line free). "
                    f"The type of seed N is ({', '.join(TYPES)})[N % {len(TYPES)}]. The same seed gives "
                    f"byte-identical files. Defaults are chosen on tune seeds {TUNE_SEEDS.start}-"
                    f"{TUNE_SEEDS.stop - 1}; figures are reported on report seeds {REPORT_SEEDS.start}-"
                    f"{REPORT_SEEDS.stop - 1} (aastar_ros/bench/seeds.py).")
    gen.add_argument("--seed", type=int, required=True, metavar="N", help="first seed (>= 1)")
    gen.add_argument("--count", type=int, default=1, metavar="K", help="number of workcells (default 1)")
    gen.add_argument("--out", type=Path, default=Path("workcells"), metavar="DIR",
                     help="output folder, with scenes/ and tasks/ (default: workcells)")
    gen.add_argument("--tasks", type=int, default=d.tasks, metavar="T",
                     help=f"tasks per workcell whose straight line collides (default {d.tasks})")
    gen.add_argument("--free-tasks", type=int, default=d.free_tasks, metavar="F",
                     help=f"tasks per workcell whose straight line is free (default {d.free_tasks})")
    gen.add_argument("--proof-checks", type=int, default=d.proof_checks, metavar="C",
                     help=f"state checks RRTConnect may spend proving one task solvable (default {d.proof_checks})")
    gen.add_argument("--jobs", type=int, default=min(2, os.cpu_count() or 1), metavar="J",
                     help="workcells generated at a time, one process each (default: 2, or 1 on one core)")


def run(args: argparse.Namespace) -> int:
    """Run ``aastar tasks``."""
    from .seeds import range_label
    from .workcells import GeneratorOptions, generate_files

    if args.seed < 1:
        print(f"aastar tasks generate: --seed must be >= 1, got {args.seed}", file=sys.stderr)
        return 2
    if args.count < 1 or args.jobs < 1:
        print("aastar tasks generate: --count and --jobs must be >= 1", file=sys.stderr)
        return 2
    try:
        options = GeneratorOptions(tasks=args.tasks, free_tasks=args.free_tasks, proof_checks=args.proof_checks)
    except ValueError as exc:
        print(f"aastar tasks generate: {exc}", file=sys.stderr)
        return 2
    seeds = range(args.seed, args.seed + args.count)
    print(f"aastar tasks generate: seeds {seeds.start}-{seeds.stop - 1} ({range_label(seeds)} range) into {args.out}, "
          f"{args.jobs} at a time", flush=True)
    t0 = time.perf_counter()
    results = generate_files(seeds, args.out, options, jobs=args.jobs, log=lambda line: print(line, flush=True))
    failed = [r["seed"] for r in results if "error" in r]
    done = len(results) - len(failed)
    print(f"aastar tasks generate: {done} workcells written to {args.out}/scenes and {args.out}/tasks in "
          f"{time.perf_counter() - t0:.1f} s" + (f"; seeds without a workcell: {failed}" if failed else ""))
    return 1 if failed else 0
