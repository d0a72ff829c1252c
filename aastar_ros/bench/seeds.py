"""Seed ranges of the generated workcells: one range to choose defaults on, a disjoint one to report on.

A workcell is generated from its seed alone (``aastar tasks generate --seed N``). Every default of the planner is
chosen on workcells of TUNE_SEEDS (scripts/planner_sweep.py refuses any other seed); the figures the project
publishes (docs/benchmarks.md) are measured on REPORT_SEEDS, which no choice has seen. The bundled task sets
(config/tasks/) are examples, neither tuned on for a published figure nor reported as one.
"""

from __future__ import annotations

from typing import Iterable

#: Seeds of the workcells every default is chosen on.
TUNE_SEEDS = range(1000, 5000)
#: Seeds of the workcells the published benchmark reports on; disjoint from TUNE_SEEDS.
REPORT_SEEDS = range(9000, 13000)
#: The report seeds of docs/benchmarks.md (six workcells of each of the eight types).
REPORT_PAGE_SEEDS = "9000-9047"


class SeedRangeError(ValueError):
    """A seed list is malformed, or it holds seeds of a range the caller may not use."""


def parse_seeds(text: str) -> tuple[int, ...]:
    """Return the seeds of "A-B" (both included), "A,B,C" or "A" (mixtures of both: "1000-1003,1010")."""
    seeds: list[int] = []
    for part in str(text).split(","):
        part = part.strip()
        if not part:
            continue
        low, sep, high = part.partition("-")
        try:
            first = int(low)
            last = int(high) if sep else first
        except ValueError:
            raise SeedRangeError(f"seed list {text!r}: {part!r} is not a seed or a range A-B of seeds") from None
        if first < 1 or last < first:
            raise SeedRangeError(f"seed list {text!r}: {part!r} must be seeds >= 1 with A <= B")
        seeds.extend(range(first, last + 1))
    if not seeds:
        raise SeedRangeError(f"seed list {text!r} holds no seed")
    if len(set(seeds)) != len(seeds):
        raise SeedRangeError(f"seed list {text!r} names a seed twice")
    return tuple(seeds)


def format_seeds(seeds: Iterable[int]) -> str:
    """Return seeds as the shortest list of ranges parse_seeds reads back ("9000-9005,9010")."""
    out, run = [], []
    for seed in sorted(set(int(s) for s in seeds)):
        if run and seed == run[-1] + 1:
            run.append(seed)
            continue
        if run:
            out.append(f"{run[0]}-{run[-1]}" if len(run) > 1 else str(run[0]))
        run = [seed]
    if run:
        out.append(f"{run[0]}-{run[-1]}" if len(run) > 1 else str(run[0]))
    return ",".join(out)


def range_label(seeds: Iterable[int | None]) -> str:
    """Return which range seeds come from: "tune", "report", "bundled" (no seed: bundled sets), or "mixed"."""
    kinds = set()
    for seed in seeds:
        if seed is None:
            kinds.add("bundled")
        elif seed in TUNE_SEEDS:
            kinds.add("tune")
        elif seed in REPORT_SEEDS:
            kinds.add("report")
        else:
            kinds.add("outside both ranges")
    if not kinds:
        return "none"
    return kinds.pop() if len(kinds) == 1 else "mixed (" + ", ".join(sorted(kinds)) + ")"


def require_tune_seeds(seeds: Iterable[int], what: str = "tuning") -> None:
    """Raise SeedRangeError unless every seed is a tune seed (report seeds are never used to choose a default)."""
    seeds = list(seeds)
    report = [s for s in seeds if s in REPORT_SEEDS]
    if report:
        raise SeedRangeError(f"{what} refuses report seeds ({format_seeds(report)}): defaults are chosen on "
                             f"TUNE_SEEDS {TUNE_SEEDS.start}-{TUNE_SEEDS.stop - 1} only, so that the figures of "
                             f"REPORT_SEEDS {REPORT_SEEDS.start}-{REPORT_SEEDS.stop - 1} come from workcells no "
                             f"choice has seen")
    outside = [s for s in seeds if s not in TUNE_SEEDS]
    if outside:
        raise SeedRangeError(f"{what} takes tune seeds only ({TUNE_SEEDS.start}-{TUNE_SEEDS.stop - 1}), got "
                             f"{format_seeds(outside)}")
