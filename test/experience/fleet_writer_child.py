"""Child process of the fleet tests: a fleet node's roadmap store adding random paths, printing each acknowledged.

Usage: python fleet_writer_child.py URL PREFIX SPOOL SEED COUNT. Prints "ready", then per acknowledged path
"acked <json [start, goal]> stored|queued"; after COUNT paths (0 = until killed) waits for the queue to drain,
prints "drained <stored> <duplicates>" and exits.
"""

import json
import sys

import numpy as np

from aastar_ros.experience import RoadmapOptions
from aastar_ros.experience.fleet import FleetRoadmapStore

JOINTS = [f"joint_{i}" for i in range(1, 7)]


def main() -> None:
    url, prefix, spool, seed, count = sys.argv[1], sys.argv[2], sys.argv[3], int(sys.argv[4]), int(sys.argv[5])
    rng = np.random.default_rng(seed)
    store = FleetRoadmapStore(url, "manutec_r2", JOINTS, RoadmapOptions(max_nodes=100000, max_edge_length=10.0),
                              log=lambda level, msg: print(f"log {level} {msg.splitlines()[0]}", flush=True),
                              spool=spool, prefix=prefix, db_timeout_s=0.25, retry_s=0.2)
    print("ready", flush=True)
    k = 0
    while count == 0 or k < count:
        points = rng.uniform(-3.0, 3.0, (int(rng.integers(2, 5)), 6))
        added = store.add_path(points)
        print("acked " + json.dumps([points[0].tolist(), points[-1].tolist()]) +
              (" queued" if added.queued else " stored"), flush=True)
        k += 1
    ok = store.flush(60.0)
    store.close()
    print(f"drained {int(ok)} {store.stored} {store.duplicates}", flush=True)


if __name__ == "__main__":
    main()
