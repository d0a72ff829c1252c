"""Compute disabled self-collision pairs by sampling and write them as an SRDF.

Like MoveIt's setup assistant, a link pair is disabled when it is
  Adjacent: the links are neighbours in the kinematic tree (links without collision geometry are skipped over),
  Default:  the links collide at the reference configuration,
  Always:   the links collide in at least `always_fraction` of the random samples,
  Never:    the links never collide in any of the random samples.
The SRDF also gets what MoveIt and ROS-Industrial clients look for: the planning group `manipulator` (the chain
from the root link to the tool link, the URDF's last link), a group `tool` of that link and an end effector on it,
and the named states `home` (all zeros) and any given with -g.
Run:  python -m aastar_ros.robot.srdf_tool urdf/manutec_r2.urdf -o urdf/manutec_r2.srdf -n 20000 -s 0 \\
          -g ready=0,-0.4,1.6,0,1.2,0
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

#: Names MoveIt clients expect: the arm's planning group (ROS-Industrial's name), the tool's group and end effector.
MANIPULATOR_GROUP = "manipulator"
TOOL_GROUP = "tool"
END_EFFECTOR = "tool_tip"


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

    body_frames = [i for i, f in enumerate(model.frames) if f.type == pin.FrameType.BODY]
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
             "chain": [model.names[j] for j in _chain_joints(model)], "q_ref": q_ref,
             "root_link": model.frames[body_frames[0]].name, "tip_link": model.frames[body_frames[-1]].name,
             "limits": {model.names[j]: (float(lower[model.joints[j].idx_q]), float(upper[model.joints[j].idx_q]))
                        for j in _chain_joints(model)}}
    return disabled, stats


def parse_state(text: str) -> tuple[str, tuple[float, ...]]:
    """Return (name, joint values) of a named state written NAME=V1,V2,... (values [rad] in chain order)."""
    name, sep, values = text.partition("=")
    if not sep or not name.strip():
        raise ValueError(f"a state is written NAME=V1,V2,..., got {text!r}")
    try:
        q = tuple(float(v) for v in values.split(","))
    except ValueError:
        raise ValueError(f"state {name!r}: the values must be numbers separated by commas, got {values!r}") from None
    return name.strip(), q


def render_srdf(disabled: list[DisabledPair], stats: dict, command: str,
                states: Sequence[tuple[str, Sequence[float]]] = ()) -> str:
    """Return the SRDF text: planning groups, end effector, named states and the disabled pairs with their reasons.

    states: (name, joint values [rad] in chain order) beside `home` (all zeros).
    """
    if "--" in command:
        raise ValueError("the command goes into an XML comment and must not contain '--'")
    chain = stats["chain"]
    named = [("home", (0.0,) * len(chain))]
    for name, q in states:
        if name in (n for n, _ in named):
            raise ValueError(f"state {name!r} is given twice")
        if len(q) != len(chain):
            raise ValueError(f"state {name!r} has {len(q)} values, the chain has {len(chain)} joints "
                             f"({', '.join(chain)})")
        for joint, v in zip(chain, q):
            lo, hi = stats.get("limits", {}).get(joint, (-np.inf, np.inf))
            if not lo <= v <= hi:
                raise ValueError(f"state {name!r}: {joint} = {v:g} rad is outside its limits [{lo:g}, {hi:g}] rad")
        named.append((name, tuple(float(v) for v in q)))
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
    if chain:
        tip = stats["tip_link"]
        lines.append(f"  <group name={quoteattr(MANIPULATOR_GROUP)}>")
        lines.append(f"    <chain base_link={quoteattr(stats['root_link'])} tip_link={quoteattr(tip)}/>")
        lines += [f"    <joint name={quoteattr(j)}/>" for j in chain]
        lines.append("  </group>")
        lines.append(f"  <group name={quoteattr(TOOL_GROUP)}>")
        lines.append(f"    <link name={quoteattr(tip)}/>")
        lines.append("  </group>")
        for name, q in named:
            lines.append(f"  <group_state name={quoteattr(name)} group={quoteattr(MANIPULATOR_GROUP)}>")
            lines += [f"    <joint name={quoteattr(j)} value=\"{v:g}\"/>" for j, v in zip(chain, q)]
            lines.append("  </group_state>")
        lines.append(f"  <end_effector name={quoteattr(END_EFFECTOR)} parent_link={quoteattr(tip)} "
                     f"group={quoteattr(TOOL_GROUP)} parent_group={quoteattr(MANIPULATOR_GROUP)}/>")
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
    parser.add_argument("-g", "--group-state", action="append", default=[], metavar="NAME=V1,V2,...",
                        help="a named state of the manipulator group beside home (all zeros), values [rad] in "
                             "chain order; repeatable")
    args = parser.parse_args(argv)
    try:
        states = [parse_state(text) for text in args.group_state]
    except ValueError as exc:
        parser.error(str(exc))
    disabled, stats = compute_disabled_pairs(args.urdf, args.samples, args.seed, args.package_dir,
                                             args.always_fraction, progress=not args.quiet)
    command = (f"python -m aastar_ros.robot.srdf_tool {args.urdf} -o {args.output} "
               f"-n {args.samples} -s {args.seed}")
    if args.always_fraction != 0.95:
        command += f" --always-fraction={args.always_fraction}"
    command += "".join(f" -g {name}={','.join(f'{v:g}' for v in q)}" for name, q in states)
    try:
        text = render_srdf(disabled, stats, command, states)
    except ValueError as exc:
        parser.error(str(exc))
    Path(args.output).write_text(text)
    counts = {r: sum(d.reason == r for d in disabled) for r in REASON_ORDER}
    print(f"{args.output}: {len(disabled)} disabled pairs {counts}, {stats['link_pairs'] - len(disabled)} checked")
    return 0


if __name__ == "__main__":
    sys.exit(main())
