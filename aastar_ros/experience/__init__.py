"""Experience across requests: a roadmap of solved paths, its graph search and its SQLite store.

Between the planning core and the robot layer: numpy, scipy and the standard library only (no ROS, no
Pinocchio or Coal). The search sees the world only through the validity answers it asks for.
"""

from .errors import RoadmapError, RoadmapStoreError
from .roadmap import Change, MergePlan, Roadmap, RoadmapOptions, Usage, edge_key, eviction_order, merge_path
from .search import GOAL, START, QueryGraph, component, lazy_shortest_path, shortest_path
from .store import Added, RoadmapStore, default_roadmap_file, roadmap_file_beside

__all__ = [
    "Added", "Change", "GOAL", "MergePlan", "QueryGraph", "Roadmap", "RoadmapError", "RoadmapOptions",
    "RoadmapStore", "RoadmapStoreError", "START", "Usage", "component", "default_roadmap_file", "edge_key",
    "eviction_order", "lazy_shortest_path", "merge_path", "roadmap_file_beside", "shortest_path",
]
