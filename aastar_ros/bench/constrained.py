"""Constrained plans against OMPL with the same constraint: carry a part upright between two sites.

Tasks: for a seed, the workcell of bench/workcells.py (its scene and its tool sites, drawn from the seed alone);
a task leaves a site of one of the workcell's site pairs with the tool pointing straight down (the part's axis
vertical, a turn about it free), the start found by inverse kinematics from seeded random configurations. Its goal
(generator "walk", version 3, the default) is where a walk from the start towards a random point of the pair's
other site ends: small steps of the tool with its tilt held (damped least squares), a random push where a step is
refused, every step a checked constrained motion, so the task is feasible (its walk, `ConstrainedTask.witness`,
passes the same checks). Generator "sites" (version 2) takes the goal by IK at the other site (most of those tasks
are solved by no planner). A task is kept when start and goal are valid with the node's checker, the tool moves at
least MIN_TOOL_MOVE and the straight joint-space line between them is invalid under the constraint (collision or
tilt), so a plan is needed.

The constraint: the tool's tilt within TILT about its x and y axes (MoveIt's absolute axis tolerances, XYZ Euler
angles), free about z. Three planners on the same compiled collision checks, each with the same budget:

- ``aastar``: the node's search (PlannerOptions defaults) with the constrained validity (robot/constraints.py
  ConstrainedChecker) and the pipeline's matrix for it (ConstrainedChecker.search_matrix of start and goal: unit
  rows at the lattice step and the moves that keep the tool's tilt), shortcut and the matrix's making included in
  its time;
- ``ompl_rejection``: OMPL RRTConnect whose state validity checker and motion validator are the same constrained
  checks (rejection: states outside the constraint are invalid), solve time only (no simplification);
- ``ompl_projection``: OMPL RRTConnect on a ProjectedStateSpace of the constraint f(q) = the x and y components
  of the tool's z axis in the upright frame (zero: upright; analytic Jacobian from Pinocchio), collision checks
  through the state validity checker; solve time only. Its path is checked afterwards with the constrained checker
  at every segment (a path that leaves the tolerance or collides between its states counts as a failure).

One run, interleaved (the planners' order turns from task to task), prints a line per task (with --profile,
AA*'s checks: motion checks and those the constraint refused before any collision check, collision time), a
table per planner and the median and 90th-percentile time ratios over the tasks both solved.
``aastar constrained-bench --seeds 9000-9047`` (report seeds) or ``--seeds 1000-1047`` (tune seeds).
"""

from __future__ import annotations

import argparse
import math
import statistics
import time
from dataclasses import dataclass

import numpy as np

#: The tool pointing straight down: its z axis along -z of the base frame.
UPRIGHT = np.diag([1.0, -1.0, -1.0])
#: Tolerated tilt [rad] about the tool's x and y axes.
TILT = 0.3
TOOL = "load_point"
MIN_TOOL_MOVE = 0.2
#: The walk of the "walk" generator: most steps, tool step [m] and most summed joint motion [rad] per step, and
#: how near [m] the target point ends it.
WALK_STEPS = 600
WALK_STEP = 0.01
WALK_JOINT_STEP = 0.05
WALK_REACHED = 0.02
GENERATORS = ("walk", "sites")
#: IK attempts per site for an upright configuration (version 2 took 60 for both ends; a walk needs only its start).
ATTEMPTS = {"walk": 20, "sites": 60}
PLANNERS = ("aastar", "ompl_rejection", "ompl_projection")


@dataclass(frozen=True)
class ConstrainedTask:
    """witness: for a walk's task, the walk's states (start to goal, each motion checked): a path exists."""

    workcell: str
    name: str
    start: np.ndarray
    goal: np.ndarray
    witness: np.ndarray | None = None


def _site_point(layout, site, rng) -> np.ndarray:
    local = np.array(site.centre) + rng.uniform(-1.0, 1.0, 3) * np.array(site.half)
    return layout.to_world(local)


def constraints_of(robot, tilt: float = TILT):
    from ..robot.constraints import PathConstraints, orientation_constraint

    return PathConstraints(robot, [orientation_constraint(robot, TOOL, UPRIGHT, (tilt, tilt, math.pi))])


def workcell_tasks(robot, seed: int, per_workcell: int = 2, tilt: float = TILT, attempts: int | None = None,
                   generator: str = "walk"):
    """Return (name, scene, tasks) of the constrained tasks of workcell `seed` (the seed alone decides them).

    generator "walk": the goal is where a constrained walk from the start towards a point of the other site ends
    (feasible by construction); "sites": the goal by IK at the other site (feasibility unknown)."""
    import pinocchio as pin

    from ..robot.checker import SAFE_MARGIN, CollisionChecker
    from ..robot.constraints import ConstrainedChecker
    from ..robot.ik import IKOptions, IKSolver
    from .workcells import Reach, draw_layout, scene_of, workcell_type

    if generator not in GENERATORS:
        raise ValueError(f"unknown task generator {generator!r}: choose from {', '.join(GENERATORS)}")
    if attempts is None:
        attempts = ATTEMPTS[generator]
    kind = workcell_type(seed)
    rng = np.random.default_rng(seed)
    layout = draw_layout(kind, rng, Reach.of(robot))
    scene = scene_of(layout)
    name = f"{kind}_{seed}"
    checker = CollisionChecker(robot, scene, margin=SAFE_MARGIN, resolution=0.05)
    constrained = ConstrainedChecker(checker, constraints_of(robot, tilt))
    sites = {s.name: s for s in layout.sites}
    ik = IKSolver(robot, TOOL)
    options = IKOptions(position_tolerance=1e-4, orientation_tolerance=1e-5, random_seeds=8, max_solutions=1,
                        max_iterations=200, timeout=2.0)
    task_rng = np.random.default_rng(seed + 7919)

    no_upright = set()

    def upright_configuration(site):
        if site.name in no_upright:      # its attempts all failed once: they are not repeated
            return None
        for _ in range(attempts):
            point = _site_point(layout, site, task_rng)
            yaw = float(task_rng.uniform(-math.pi, math.pi))
            target = pin.SE3(UPRIGHT @ pin.exp3(np.array([0.0, 0.0, yaw])), point)
            found = ik.solve(target, [], options, explain=constrained.explain, rng=task_rng)
            if found.solutions:
                return found.solutions[0].q
        no_upright.add(site.name)
        return None

    def walk(start, target):
        """Walk the tool from `start` towards point `target` with its tilt held (damped least squares on the
        position and the two tilt rates, a random push where a step is refused), every step a checked constrained
        motion; return the states walked through (the start first)."""
        q, stuck, path = start.copy(), 0, [start.copy()]
        fid = robot.model.getFrameId(TOOL)
        data = robot.model.createData()
        for _ in range(WALK_STEPS):
            pin.forwardKinematics(robot.model, data, q)
            place = pin.updateFramePlacement(robot.model, data, fid)
            gap = target - place.translation
            if np.linalg.norm(gap) < WALK_REACHED:
                break
            push = gap / max(np.linalg.norm(gap), 1e-9) + (stuck / 4.0) * task_rng.normal(size=3)
            tilt = UPRIGHT.T @ place.rotation                       # rotation from upright to the tool's
            err = pin.log3(tilt)[:2]
            jac = pin.computeFrameJacobian(robot.model, data, q, fid, pin.ReferenceFrame.LOCAL_WORLD_ALIGNED)
            rows = np.vstack([jac[:3], (UPRIGHT.T @ jac[3:])[:2]])
            want = np.concatenate([WALK_STEP * push / max(np.linalg.norm(push), 1e-9), -err])
            dq = rows.T @ np.linalg.solve(rows @ rows.T + 1e-4 * np.eye(5), want)
            dq *= min(1.0, WALK_JOINT_STEP / max(float(np.sum(np.abs(dq))), 1e-12))
            nxt = np.clip(q + dq, robot.lower, robot.upper)
            if constrained.is_state_valid(nxt) and constrained.is_motion_valid(q, nxt):
                q, stuck = nxt, max(0, stuck - 1)
                path.append(q)
            else:
                stuck = min(stuck + 1, 12)
        return np.array(path)

    tasks = []
    pairs = list(layout.pairs) or [(a.name, b.name) for a in layout.sites for b in layout.sites if a.name < b.name]
    for k in range(4 * per_workcell):
        if len(tasks) >= per_workcell:
            break
        a, b = pairs[k % len(pairs)]
        if k // len(pairs) % 2:
            a, b = b, a
        start = upright_configuration(sites[a])
        if start is None:
            continue
        witness = None
        if generator == "sites":
            goal = upright_configuration(sites[b])
        else:
            witness = walk(start, _site_point(layout, sites[b], task_rng))
            goal = witness[-1]
        if goal is None:
            continue
        move = float(np.linalg.norm(robot.frame_position(start, TOOL) - robot.frame_position(goal, TOOL)))
        if move < MIN_TOOL_MOVE or constrained.is_motion_valid(start, goal):
            continue
        start, goal = np.round(start, 6), np.round(goal, 6)
        if witness is not None:
            witness = np.concatenate([[start], witness[1:-1], [goal]])
        tasks.append(ConstrainedTask(name, f"{name}/{a}-{b}#{k}", start, goal, witness))
    # Rounding keeps them upright within 1e-5 rad; kept only if still valid (and a walk's witness too).
    tasks = [t for t in tasks if constrained.is_state_valid(t.start) and constrained.is_state_valid(t.goal)
             and (t.witness is None or path_keeps(constrained, t.witness))]
    return name, scene, tasks


# -- the planners ----------------------------------------------------------------------------------------------------


def path_keeps(constrained, path) -> bool:
    """True when every segment of `path` passes the constrained motion check and every point the state check."""
    path = np.asarray(path, dtype=float)
    return all(constrained.is_state_valid(q) for q in path) and \
        all(constrained.is_motion_valid(a, b) for a, b in zip(path[:-1], path[1:]))


LATTICES = ("pipeline", "unit", "tangent", "portfolio", "tangent_euclidean", "own")


def aastar_matrix(robot, constrained, task, lattice: str = "pipeline"):
    """Return the matrix of the AA* search: the pipeline's (ConstrainedChecker.search_matrix of start and goal,
    its defaults), one of its row choices ("unit", "tangent", "portfolio", "tangent_euclidean": tangent rows
    costing their norm) or the matrix's own unit rows ("own")."""
    from ..robot.planner import JointSpacePlanner, PlannerOptions

    step = PlannerOptions().joint_step
    if lattice == "own":
        return JointSpacePlanner.unit_matrix(robot, step)
    options = {"pipeline": {}, "unit": {"rows": "unit"}, "tangent": {"rows": "tangent"},
               "portfolio": {"rows": "portfolio"}, "tangent_euclidean": {"rows": "tangent", "cost": "euclidean"}}
    matrix = constrained.search_matrix(step, (task.start, task.goal), **options[lattice])
    return matrix if matrix is not None else JointSpacePlanner.unit_matrix(robot, step)


def run_aastar(robot, constrained, task, budget: float, lattice: str = "pipeline", profile: dict | None = None):
    from ..core import AAStarError
    from ..robot.planner import JointSpacePlanner, PlannerOptions

    t0 = time.perf_counter()
    planner = JointSpacePlanner(robot, constrained, aastar_matrix(robot, constrained, task, lattice),
                                PlannerOptions(timeout=budget))
    constrained.reset_counters()
    collision0 = constrained.collision_time
    try:
        result = planner.plan(task.start, task.goal)
    except AAStarError as exc:
        result, why = None, type(exc).__name__
    elapsed = time.perf_counter() - t0
    if profile is not None:
        profile.update(constraint_profile(constrained, elapsed, result, collision0))
    if result is None:
        return False, elapsed, why
    ok = path_keeps(constrained, result.final_path)
    return ok, elapsed, "" if ok else "path leaves the constraint"


def constraint_profile(constrained, elapsed: float, result, collision0: float = 0.0) -> dict:
    """Where a constrained plan's checks went: state and motion checks, the motions refused by the constraint
    alone (they never reach the collision check), the collision checks' time and the expansions (-1: no path)."""
    native = constrained._compiled
    out = {"time": elapsed, "collision_time": constrained.collision_time - collision0,
           "expansions": int(result.expansions) if result is not None else -1}
    if native is not None:
        out.update(states=native.state_checks, motions=native.motion_checks,
                   motions_refused=native.motion_checks - (native.base_motion_checks - constrained._base0[1]))
    return out


def run_ompl_rejection(robot, constrained, task, budget: float):
    from .ompl_planners import OmplJointPlanner, OmplOptions

    result = OmplJointPlanner(constrained).plan(task.start, task.goal,
                                                OmplOptions("rrtconnect", time_limit_s=budget, simplify_time_s=0.0))
    if not result.success:
        return False, result.time, result.status
    ok = path_keeps(constrained, result.path)
    return ok, result.time, "" if ok else "path leaves the constraint"


class _Upright:
    """The tilt of the tool as an OMPL constraint (made lazily: the class derives from ompl.base.Constraint)."""

    @staticmethod
    def make(robot):
        import pinocchio as pin
        from ompl import base as ob

        model, fid = robot.model, robot.model.getFrameId(TOOL)
        inverse = UPRIGHT.T

        class Upright(ob.Constraint):
            def __init__(self):
                super().__init__(robot.dof, 2)
                self.data = model.createData()

            def function(self, x, out):
                pin.forwardKinematics(model, self.data, np.asarray(x))
                z = inverse @ pin.updateFramePlacement(model, self.data, fid).rotation[:, 2]
                out[0], out[1] = z[0], z[1]

            def jacobian(self, x, out):
                q = np.asarray(x)
                jac = pin.computeFrameJacobian(model, self.data, q, fid, pin.ReferenceFrame.LOCAL_WORLD_ALIGNED)
                pin.forwardKinematics(model, self.data, q)
                z = pin.updateFramePlacement(model, self.data, fid).rotation[:, 2]
                dz = -pin.skew(z) @ jac[3:]           # dz/dt = w x z
                out[:, :] = (inverse @ dz)[:2]

        return Upright()


def run_ompl_projection(robot, checker, constrained, task, budget: float):
    from ompl import base as ob
    from ompl import geometric as og

    dof = robot.dof
    constraint = _Upright.make(robot)
    ambient = ob.RealVectorStateSpace(dof)
    bounds = ob.RealVectorBounds(dof)
    for j in range(dof):
        bounds.setLow(j, float(robot.lower[j]))
        bounds.setHigh(j, float(robot.upper[j]))
    ambient.setBounds(bounds)
    space = ob.ProjectedStateSpace(ambient, constraint)
    si = ob.ConstrainedSpaceInformation(space)
    ss = og.SimpleSetup(si)

    def valid(state) -> bool:
        return checker.is_state_valid(np.array([state[j] for j in range(dof)]))

    ss.setStateValidityChecker(valid)
    start, goal = space.allocState(), space.allocState()
    start.copy([float(v) for v in task.start])
    goal.copy([float(v) for v in task.goal])
    ss.setStartAndGoalStates(start, goal)
    ss.setPlanner(og.RRTConnect(si))
    t0 = time.perf_counter()
    status = ss.solve(float(budget))
    elapsed = time.perf_counter() - t0
    if not ss.haveExactSolutionPath():
        return False, elapsed, str(status)
    path = ss.getSolutionPath()
    states = np.array([[space.getValueAddressAtIndex(path.getState(i), j) for j in range(dof)]
                       for i in range(path.getStateCount())])
    ok = path_keeps(constrained, states)
    return ok, elapsed, "" if ok else "path leaves the constraint or collides between its states"


# -- the run ---------------------------------------------------------------------------------------------------------


def run_bench(seeds, budget: float, per_workcell: int, tilt: float = TILT, ompl_seed: int = 1, out=print,
              planners=PLANNERS, lattice: str = "pipeline", generator: str = "walk", profile: bool = False) -> dict:
    from ..robot.checker import SAFE_MARGIN, CollisionChecker
    from ..robot.constraints import ConstrainedChecker
    from ..robot.model import RobotModel
    from .ompl_planners import seed_ompl

    planners = tuple(p for p in PLANNERS if p in planners)
    seed_ompl(ompl_seed)
    robot = RobotModel.manutec_r2()
    rows = []
    for index, seed in enumerate(seeds):
        name, scene, tasks = workcell_tasks(robot, seed, per_workcell, tilt, generator=generator)
        checker = CollisionChecker(robot, scene, margin=SAFE_MARGIN, resolution=0.05)
        constrained = ConstrainedChecker(checker, constraints_of(robot, tilt))
        if not constrained.compiled:
            raise RuntimeError("the compiled checks are not installed (scripts/setup_env.sh): the planners would "
                               "run on the Python reference, not on the checks the node uses")
        for k, task in enumerate(tasks):
            turn = (len(rows)) % len(planners)
            order = planners[turn:] + planners[:turn]
            row = {"task": task.name}
            for planner in order:
                if planner == "aastar":
                    row["profile"] = {}
                    row[planner] = run_aastar(robot, constrained, task, budget, lattice, row["profile"])
                elif planner == "ompl_rejection":
                    row[planner] = run_ompl_rejection(robot, constrained, task, budget)
                else:
                    row[planner] = run_ompl_projection(robot, checker, constrained, task, budget)
            rows.append(row)
            line = f"{task.name:32s} " + "  ".join(
                f"{p}: {'ok ' if row[p][0] else 'NO '}{row[p][1]:7.3f} s{(' (' + row[p][2] + ')') if row[p][2] else ''}"
                for p in planners)
            if profile and "profile" in row:
                f = row["profile"]
                line += (f"  [aastar: {f.get('expansions', -1)} expansions, {f.get('states', 0)} state checks, "
                         f"{f.get('motions', 0)} motion checks ({f.get('motions_refused', 0)} refused by the "
                         f"constraint), collision {f['collision_time']:.3f} s]")
            out(line)
    return summarise(rows, out, planners)


def summarise(rows, out=print, planners=PLANNERS) -> dict:
    summary = {"tasks": len(rows)}
    out("")
    out(f"{'planner':16s} {'solved':>8s} {'median s':>9s} {'p90 s':>8s}  (times of solved tasks)")
    for p in planners:
        times = sorted(r[p][1] for r in rows if r[p][0])
        solved = len(times)
        median = statistics.median(times) if times else float("nan")
        p90 = times[min(len(times) - 1, int(math.ceil(0.9 * len(times))) - 1)] if times else float("nan")
        summary[p] = {"solved": solved, "median": median, "p90": p90}
        out(f"{p:16s} {solved:>4d}/{len(rows):<3d} {median:9.3f} {p90:8.3f}")
    if planners:
        anyone = sum(1 for r in rows if any(r[p][0] for p in planners))
        summary["solved_by_any"] = anyone
        out(f"solved by at least one planner: {anyone}/{len(rows)}")
    for other in ("ompl_rejection", "ompl_projection"):
        if "aastar" not in planners or other not in planners:
            continue
        both = [r for r in rows if r["aastar"][0] and r[other][0]]
        ratios = sorted(r["aastar"][1] / r[other][1] for r in both)
        missed = [r["task"] for r in rows if r[other][0] and not r["aastar"][0]]
        median_ratio = statistics.median(ratios) if ratios else float("nan")
        p90_ratio = ratios[min(len(ratios) - 1, int(math.ceil(0.9 * len(ratios))) - 1)] if ratios else float("nan")
        summary[f"ratio_{other}"] = median_ratio
        summary[f"p90_ratio_{other}"] = p90_ratio
        summary[f"missed_{other}"] = missed
        out(f"aastar / {other}: median time ratio {median_ratio:.3f}, p90 {p90_ratio:.3f} over {len(both)} tasks "
            f"both solved; solved by {other} but not by aastar: {len(missed)} {missed if missed else ''}")
    return summary


def parse_seeds(text: str) -> list[int]:
    out = []
    for part in text.split(","):
        if "-" in part:
            a, b = part.split("-")
            out += list(range(int(a), int(b) + 1))
        else:
            out.append(int(part))
    return out


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--seeds", default="1000-1011", help="workcell seeds: tune 1000-..., report 9000-...")
    parser.add_argument("--budget", type=float, default=10.0, help="planning budget per planner and task [s]")
    parser.add_argument("--per-workcell", type=int, default=4, help="tasks per workcell (at most)")
    parser.add_argument("--tilt", type=float, default=TILT, help="tolerated tilt about the tool's x and y [rad]")
    parser.add_argument("--ompl-seed", type=int, default=1)
    parser.add_argument("--planners", default=",".join(PLANNERS), help=f"comma-separated, of {', '.join(PLANNERS)}")
    parser.add_argument("--lattice", default="pipeline", choices=LATTICES,
                        help="AA*'s matrix: the pipeline's (ConstrainedChecker.search_matrix), one of its row choices "
                             "(unit rows at the lattice step; with the tangent rows; both in turns; tangent rows "
                             "costing their norm) or the matrix's own unit rows")
    parser.add_argument("--generator", default="walk", choices=GENERATORS,
                        help="walk: the goal where a constrained walk towards the other site ends (feasible); sites: "
                             "the goal by IK at the other site (version 2)")
    parser.add_argument("--profile", action="store_true", help="print AA*'s checks per task")


def run(args: argparse.Namespace) -> int:
    print(f"constrained plans against OMPL: seeds {args.seeds}, budget {args.budget} s, tilt {args.tilt} rad, "
          f"{args.per_workcell} tasks per workcell, OMPL seed {args.ompl_seed}")
    planners = tuple(p.strip() for p in args.planners.split(",") if p.strip())
    unknown = [p for p in planners if p not in PLANNERS]
    if unknown:
        raise SystemExit(f"unknown planner(s) {', '.join(unknown)}: choose from {', '.join(PLANNERS)}")
    print(f"  planners {', '.join(planners)}, AA* lattice {args.lattice}, generator {args.generator}")
    run_bench(parse_seeds(args.seeds), args.budget, args.per_workcell, args.tilt, args.ompl_seed,
              out=lambda *a: print(*a, flush=True), planners=planners, lattice=args.lattice, generator=args.generator, profile=args.profile)
    return 0


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog="aastar constrained-bench", description=__doc__.split("\n\n")[0])
    add_arguments(parser)
    return run(parser.parse_args(argv))


if __name__ == "__main__":
    raise SystemExit(main())
