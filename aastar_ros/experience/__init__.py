"""Experience across requests: a roadmap of solved paths, its graph search and its store (SQLite or PostgreSQL).

Between the planning core and the robot layer: numpy, scipy and the standard library only (no ROS, no
Pinocchio or Coal; psycopg only once a PostgreSQL store is opened). The search sees the world only through the
validity answers it asks for.
"""

from .backends import RoadmapBackend, is_database_url, open_roadmap_store
from .errors import RoadmapError, RoadmapStoreError
from .roadmap import Change, MergePlan, Roadmap, RoadmapOptions, Usage, edge_key, eviction_order, merge_path
from .search import GOAL, START, QueryGraph, component, lazy_shortest_path, shortest_path
from .store import Added, RoadmapStore, default_roadmap_file, roadmap_file_beside

__all__ = [
    "Added", "Change", "GOAL", "MergePlan", "QueryGraph", "Roadmap", "RoadmapError", "RoadmapOptions",
    "RoadmapBackend", "RoadmapStore", "RoadmapStoreError", "START", "Usage", "component", "default_roadmap_file",
    "edge_key", "eviction_order", "is_database_url", "lazy_shortest_path", "merge_path", "open_roadmap_store",
    "roadmap_file_beside", "shortest_path",
]
