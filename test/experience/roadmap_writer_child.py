"""Child process of the crash tests: add random paths to a roadmap store and print each one once committed.

Usage: python roadmap_writer_child.py STORE SEED [MAX_NODES]. Prints "ready", then per committed path
"acked <json [start, goal]>"; runs until killed.
"""

import json
import sys

import numpy as np

from aastar_ros.experience import RoadmapOptions, RoadmapStore

JOINTS = [f"joint_{i}" for i in range(1, 7)]


def main() -> None:
    path, seed = sys.argv[1], int(sys.argv[2])
    max_nodes = int(sys.argv[3]) if len(sys.argv) > 3 else 100000
    rng = np.random.default_rng(seed)
    store = RoadmapStore(path, "manutec_r2", JOINTS, RoadmapOptions(max_nodes=max_nodes), log=lambda *a: None)
    print("ready", flush=True)
    while True:
        points = rng.uniform(-2.0, 2.0, (int(rng.integers(2, 6)), 6))
        store.add_path(points)
        print("acked " + json.dumps([points[0].tolist(), points[-1].tolist()]), flush=True)


if __name__ == "__main__":
    main()
