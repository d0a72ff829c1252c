"""Measure the cost of one state check with the collision back-ends Pinocchio/Coal offer, and print a table.

Run:  python -m aastar_ros.robot.checkbench [--scene config/scenes/shelf.yaml] [--samples 5000]
"""

from __future__ import annotations

import argparse
import time

import coal
import numpy as np
import pinocchio as pin

from .checker import CollisionChecker, geometry_data_like
from .model import RobotModel, data_path
from .scene import load_scene


def _time(fn, qs, repeat: int = 3) -> tuple[float, np.ndarray]:
    best, out = np.inf, None
    for _ in range(repeat):
        t0 = time.perf_counter()
        out = fn(qs)
        best = min(best, time.perf_counter() - t0)
    return best / len(qs) * 1e6, np.asarray(out, dtype=bool)


def run(scene_path, samples: int, seed: int, threads: int) -> list[tuple[str, float, float]]:
    """Return rows (method, microseconds per state, agreement with the reference) for random in-limit states."""
    robot = RobotModel.manutec_r2()
    checker = CollisionChecker(robot, load_scene(scene_path))
    model, geom, gdata = checker._model, checker._geom, checker._gdata
    data = model.createData()
    qs = np.random.default_rng(seed).uniform(robot.lower, robot.upper, (samples, robot.dof))
    rows = []

    def checker_loop(qs):
        return [checker.is_state_valid(q) for q in qs]

    ref_us, ref = _time(checker_loop, qs)

    def computecollisions(qs):
        return [not pin.computeCollisions(model, data, geom, gdata, q, True) for q in qs]

    us, out = _time(computecollisions, qs)
    rows.append(("(a) pin.computeCollisions on every pair, stop at first", us, np.mean(out == ref)))

    for label, manager_class in (("(b) broad-phase naive manager (the checker's)",
                                  pin.BroadPhaseManager_NaiveCollisionManager),
                                 ("(c) broad-phase DynamicAABBTree manager",
                                  pin.BroadPhaseManager_DynamicAABBTreeCollisionManager)):
        gdata_b = geometry_data_like(geom, gdata)
        manager = manager_class(model, geom, gdata_b)

        def broadphase(qs, manager=manager):
            return [not pin.computeCollisions(model, data, manager, q, True) for q in qs]

        us, out = _time(broadphase, qs)
        rows.append((label, us, np.mean(out == ref)))

    pool = pin.GeometryPool(model, geom, threads)
    batch = np.asfortranarray(qs.T)

    def parallel(qs):
        return ~np.asarray(pin.computeCollisionsInParallel(threads, pool, batch, True), dtype=bool)

    us, out = _time(parallel, qs)
    rows.append((f"(d) computeCollisionsInParallel, batch of {samples}, {threads} threads", us, np.mean(out == ref)))

    pairs = []
    for cp in geom.collisionPairs:
        a, b = geom.geometryObjects[cp.first], geom.geometryObjects[cp.second]
        pairs.append((a.geometry, a.parentJoint, a.placement, b.geometry, b.parentJoint, b.placement))
    req, res = coal.CollisionRequest(), coal.CollisionResult()

    def per_pair(qs):
        out = []
        for q in qs:
            pin.forwardKinematics(model, data, q)
            cache = {}
            hit = False
            for ga, ja, pa, gb, jb, pb in pairs:
                ta = cache.get((ja, id(pa)))
                if ta is None:
                    m = data.oMi[ja] * pa
                    ta = cache[(ja, id(pa))] = coal.Transform3s(m.rotation, m.translation)
                tb = cache.get((jb, id(pb)))
                if tb is None:
                    m = data.oMi[jb] * pb
                    tb = cache[(jb, id(pb))] = coal.Transform3s(m.rotation, m.translation)
                res.clear()
                if coal.collide(ga, ta, gb, tb, req, res):
                    hit = True
                    break
            out.append(not hit)
        return out

    us, out = _time(per_pair, qs, repeat=1)
    rows.append(("(e) Python loop of coal.collide, cached transforms", us, np.mean(out == ref)))
    rows.append(("CollisionChecker.is_state_valid (limits + (b) + counters)", ref_us, 1.0))
    return rows, checker.pair_count, float(np.mean(ref))


def main(argv=None) -> int:
    """Print the table."""
    parser = argparse.ArgumentParser(prog="python -m aastar_ros.robot.checkbench", description=__doc__.split("\n")[0])
    parser.add_argument("--scene", default=str(data_path("config", "scenes", "shelf.yaml")))
    parser.add_argument("--samples", type=int, default=5000)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--threads", type=int, default=2)
    args = parser.parse_args(argv)
    rows, pairs, valid = run(args.scene, args.samples, args.seed, args.threads)
    print(f"manutec r2, scene {args.scene}: {pairs} collision pairs, {args.samples} random states "
          f"({valid:.0%} valid), best of 3 runs")
    print(f"| {'method':62s} | us/state | agrees |")
    print(f"|{'-' * 64}|----------|--------|")
    for name, us, agree in rows:
        print(f"| {name:62s} | {us:8.2f} | {agree:6.1%} |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
