"""Child process of the journal kill test: answer random paths through a RoadmapWriter, print each acknowledgement.

Usage: python journal_writer_child.py STORE SEED. Prints "ready", then per path whose submit returned (the point
where the node's answer leaves) "acked <json [start, goal]>"; runs until killed.
"""

import json
import sys
import time
from types import SimpleNamespace

import numpy as np

from aastar_ros.experience import RoadmapOptions, RoadmapStore
from aastar_ros.pipeline.roadmap_writer import RoadmapWriter

JOINTS = [f"joint_{i}" for i in range(1, 7)]


def main() -> None:
    path, seed = sys.argv[1], int(sys.argv[2])
    rng = np.random.default_rng(seed)
    store = RoadmapStore(path, "manutec_r2", JOINTS, RoadmapOptions(max_nodes=100000), log=lambda *a: None)
    writer = RoadmapWriter(SimpleNamespace(store=store), store.path)
    print(f"ready {writer.recovered}", flush=True)
    while True:
        points = rng.uniform(-2.0, 2.0, (int(rng.integers(2, 6)), 6))
        writer.submit(SimpleNamespace(final_path=points, extra={}))
        print("acked " + json.dumps([points[0].tolist(), points[-1].tolist()]), flush=True)
        time.sleep(0.003)    # answers come a few milliseconds apart; some are still queued at each kill


if __name__ == "__main__":
    main()
