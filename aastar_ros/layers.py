"""The package's layers: which part of aastar_ros may import which (docs/architecture.md).

A module may import from its own part and from parts of a lower rank, never from a part of the same or a
higher rank. A part is a folder (or top-level module) of the package, named as in an import; a sub-folder
listed on its own line (e.g. "robot.backend") overrides its folder. test/test_layers.py enforces the table on
every import statement of the package, lazy ones inside functions included.
"""

#: part of the package -> rank. A new folder needs one line here.
LAYERS = {
    "__init__": 0,      # the package itself (its version)
    "core": 0,          # the algorithm: matrix, lattice, search, learning, shortcut, files (numpy/scipy only)
    "paths": 1,         # where the package's data is: the checkout or the ament share directory
    "experience": 1,    # the roadmap of solved paths: graph, lazy graph search, SQLite store (numpy/scipy/sqlite3)
    "robot": 2,         # URDF model, scenes, Pinocchio + Coal checking, workspace guide, planner, trajectories
    "pipeline": 3,      # one plan request from start to trajectory, for every front end; the world; the matrix store
    "node": 4,          # the rclpy node and its front ends (own interfaces, MoveIt's), messages, client functions, demo
    "bench": 5,         # measurement tools: benchmark against OMPL, soak of the node
    "experiments": 5,   # the paper's 3D experiment
    "cli": 6,           # the `aastar` command (imports its subcommands by name, lazily)
    "layers": 6,        # this table
}

#: third-party package -> lowest rank that may import it (packages not listed: any rank).
EXTERNAL = {
    "ament_index_python": LAYERS["paths"],
    "pinocchio": LAYERS["robot"],
    "coal": LAYERS["robot"],
    "hppfcl": LAYERS["robot"],
    "rclpy": LAYERS["node"],
    "rcl_interfaces": LAYERS["node"],
    "builtin_interfaces": LAYERS["node"],
    "aastar_interfaces": LAYERS["node"],
    "ompl": LAYERS["bench"],
    "psycopg": LAYERS["experience"],   # the roadmap store on PostgreSQL (experience/pg_store.py)
    "aastar_native._robot": LAYERS["robot"],   # the compiled checks (Pinocchio + Coal); its _search: any rank
    "aastar_native._clearance": LAYERS["robot"],   # the trajectory step's distance queries (Pinocchio + Coal)
    "aastar_native._cartesian": LAYERS["robot"],   # the straight tool move's loops (Pinocchio)
}

#: Suffixes of ROS message packages (sensor_msgs, std_srvs, ...): the node's rank, like rclpy.
MESSAGE_PACKAGE_SUFFIXES = ("_msgs", "_srvs", "_actions")


def part_of(module: str) -> str | None:
    """Return the LAYERS key of a module of the package ("robot.checker" -> "robot"), or None if unlisted."""
    pieces = module.split(".")
    for n in range(len(pieces), 0, -1):
        key = ".".join(pieces[:n])
        if key in LAYERS:
            return key
    return None


def external_rank(name: str) -> int:
    """Return the lowest rank that may import a third-party module ("coal", "aastar_native._robot"; 0 = any).

    The longest listed prefix of the dotted name decides.
    """
    pieces = name.split(".")
    for n in range(len(pieces), 0, -1):
        key = ".".join(pieces[:n])
        if key in EXTERNAL:
            return EXTERNAL[key]
    if pieces[0].endswith(MESSAGE_PACKAGE_SUFFIXES):
        return LAYERS["node"]
    return 0
