"""Compute disabled self-collision pairs by sampling and write them as an SRDF.

Like MoveIt's setup assistant, a link pair is disabled when it is
  Adjacent: the links are neighbours in the kinematic tree (links without collision geometry are skipped over),
  Default:  the links collide at the reference configuration,
  Always:   the links collide in at least `always_fraction` of the random samples,
  Never:    the links never collide in any of the random samples.
Run:  python -m aastar_ros.robot.srdf_tool urdf/manutec_r2.urdf -o urdf/manutec_r2.srdf -n 20000 -s 0
"""

from __future__ import annotations

import argparse
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Sequence
from xml.sax.saxutils import quoteattr

import numpy as np
import pinocchio as pin

from .errors import RobotError
from .model import _chain_joints

REASON_ORDER = ("Adjacent", "Default", "Always", "Never")


@dataclass(frozen=True)
class DisabledPair:
    """A link pair excluded from self-collision checks, with the reason and its collision count over the samples."""

    link1: str
    link2: str
    reason: str
    hits: int


def _link_parent(model: pin.Model, frame_id: int) -> int | None:
    """Return the parent BODY frame of a BODY frame, or None at the root."""
    f = model.frames[frame_id].parentFrame
    while True:
        if f == frame_id or f >= len(model.frames):
            return None
        frame = model.frames[f]
        if frame.type == pin.FrameType.BODY:
            return f
        if f == 0 or frame.parentFrame == f:
            return None
        f = frame.parentFrame


def compute_disabled_pairs(urdf_path: str | Path, samples: int = 20000, seed: int = 0,
                           package_dirs: Sequence[str] = (), always_fraction: float = 0.95,
                           progress: bool = False) -> tuple[list[DisabledPair], dict]:
    """Sample random configurations within the limits and return the link pairs to disable and run statistics."""
    if samples < 1:
        raise ValueError(f"samples must be >= 1, got {samples}")
    model = pin.buildModelFromUrdf(str(urdf_path))
    geom = pin.buildGeomFromUrdf(model, str(urdf_path), pin.GeometryType.COLLISION, package_dirs=list(package_dirs))
    link_of = [model.frames[g.parentFrame].name for g in geom.geometryObjects]
    links_with_geometry = sorted(set(link_of), key=link_of.index)

    # Link-level adjacency, skipping links without geometry.
    name_to_frame = {model.frames[i].name: i for i in range(len(model.frames)) if model.frames[i].type == pin.FrameType.BODY}
    adjacent = set()
    for link in links_with_geometry:
        p = _link_parent(model, name_to_frame[link])
        while p is not None and model.frames[p].name not in links_with_geometry:
            p = _link_parent(model, p)
        if p is not None:
            adjacent.add(frozenset((link, model.frames[p].name)))

    # Every geometry pair on different links; a link pair collides if any of its geometry pairs does.
    link_pairs: list[tuple[str, str]] = []
    index: dict[frozenset, int] = {}
    geom.removeAllCollisionPairs()
    pair_to_link: list[int] = []
    for i in range(geom.ngeoms):
        for j in range(i + 1, geom.ngeoms):
            a, b = link_of[i], link_of[j]
            if a == b:
                continue
            key = frozenset((a, b))
            if key not in index:
                index[key] = len(link_pairs)
                link_pairs.append((a, b))
            geom.addCollisionPair(pin.CollisionPair(i, j))
            pair_to_link.append(index[key])
    gdata = pin.GeometryData(geom)
    data = model.createData()

    def colliding(q: np.ndarray) -> np.ndarray:
        pin.computeCollisions(model, data, geom, gdata, q, False)
        hit = np.zeros(len(link_pairs), dtype=bool)
        for k, res in enumerate(gdata.collisionResults):
            if res.isCollision():
                hit[pair_to_link[k]] = True
        return hit

    lower, upper = model.lowerPositionLimit.copy(), model.upperPositionLimit.copy()
    for j in range(1, model.njoints):
        jm = model.joints[j]
        lo, hi = lower[jm.idx_q:jm.idx_q + jm.nq], upper[jm.idx_q:jm.idx_q + jm.nq]
        if not (np.all(np.isfinite(lo)) and np.all(np.isfinite(hi))):
            raise RobotError(f"{urdf_path}: joint {model.names[j]!r} has no finite position limits to sample")
    q_ref = np.clip(pin.neutral(model), lower, upper)
    default_hits = colliding(q_ref)

    rng = np.random.default_rng(seed)
    counts = np.zeros(len(link_pairs), dtype=int)
    iterator = range(samples)
    if progress:
        from tqdm import tqdm

        iterator = tqdm(iterator, desc="sampling", unit="q", file=sys.stderr)
    for _ in iterator:
        counts += colliding(rng.uniform(lower, upper))

    disabled = []
    for k, (a, b) in enumerate(link_pairs):
        key = frozenset((a, b))
        if key in adjacent:
            reason = "Adjacent"
        elif default_hits[k]:
            reason = "Default"
        elif counts[k] >= always_fraction * samples:
            reason = "Always"
        elif counts[k] == 0:
            reason = "Never"
        else:
            continue
        disabled.append(DisabledPair(a, b, reason, int(counts[k])))
    stats = {"robot": model.name, "links": links_with_geometry, "link_pairs": len(link_pairs), "samples": samples,
             "seed": seed, "enabled": [(a, b, int(counts[k])) for k, (a, b) in enumerate(link_pairs)
                                       if not any({a, b} == {d.link1, d.link2} for d in disabled)],
             "chain": [model.names[j] for j in _chain_joints(model)], "q_ref": q_ref}
    return disabled, stats


def render_srdf(disabled: list[DisabledPair], stats: dict, command: str) -> str:
    """Return the SRDF text: planning group, home state, and the disabled pairs with their reasons."""
    if "--" in command:
        raise ValueError("the command goes into an XML comment and must not contain '--'")
    lines = ['<?xml version="1.0"?>',
             "<!--",
             "  Self-collision pairs computed by sampling; do not edit by hand. Regenerate with:",
             f"    {command}",
             f"  {stats['samples']} random configurations within the joint limits, seed {stats['seed']};",
             f"  {len(stats['links'])} links with collision geometry, {stats['link_pairs']} link pairs, "
             f"{len(disabled)} disabled, {stats['link_pairs'] - len(disabled)} checked.",
             "  Checked pairs (collisions in the samples): "
             + (", ".join(f"{a}/{b} ({n})" for a, b, n in stats["enabled"]) or "none"),
             "-->",
             f"<robot name={quoteattr(stats['robot'])}>"]
    if stats["chain"]:
        lines.append('  <group name="arm">')
        lines += [f"    <joint name={quoteattr(j)}/>" for j in stats["chain"]]
        lines.append("  </group>")
        lines.append('  <group_state name="home" group="arm">')
        lines += [f"    <joint name={quoteattr(j)} value=\"0\"/>" for j in stats["chain"]]
        lines.append("  </group_state>")
    for reason in REASON_ORDER:
        for d in (d for d in disabled if d.reason == reason):
            lines.append(f"  <disable_collisions link1={quoteattr(d.link1)} link2={quoteattr(d.link2)} "
                         f"reason={quoteattr(d.reason)}/>")
    lines.append("</robot>")
    return "\n".join(lines) + "\n"


def main(argv: Sequence[str] | None = None) -> int:
    """Run the command line tool."""
    parser = argparse.ArgumentParser(prog="python -m aastar_ros.robot.srdf_tool", description=__doc__.split("\n")[0])
    parser.add_argument("urdf", help="URDF file")
    parser.add_argument("-o", "--output", required=True, help="SRDF file to write")
    parser.add_argument("-n", "--samples", type=int, default=20000, help="random configurations (default 20000)")
    parser.add_argument("-s", "--seed", type=int, default=0, help="random seed (default 0)")
    parser.add_argument("--always-fraction", type=float, default=0.95,
                        help="share of samples in collision above which a pair is 'Always' (default 0.95)")
    parser.add_argument("--package-dir", action="append", default=[], help="directory to resolve package:// against")
    parser.add_argument("--quiet", action="store_true", help="no progress bar")
    args = parser.parse_args(argv)
    disabled, stats = compute_disabled_pairs(args.urdf, args.samples, args.seed, args.package_dir,
                                             args.always_fraction, progress=not args.quiet)
    command = (f"python -m aastar_ros.robot.srdf_tool {args.urdf} -o {args.output} "
               f"-n {args.samples} -s {args.seed}")
    if args.always_fraction != 0.95:
        command += f" --always-fraction={args.always_fraction}"
    Path(args.output).write_text(render_srdf(disabled, stats, command))
    counts = {r: sum(d.reason == r for d in disabled) for r in REASON_ORDER}
    print(f"{args.output}: {len(disabled)} disabled pairs {counts}, {stats['link_pairs'] - len(disabled)} checked")
    return 0


if __name__ == "__main__":
    sys.exit(main())
