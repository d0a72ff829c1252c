"""Build the aastar_ros ament_python package."""

import os
from glob import glob

from setuptools import find_namespace_packages, setup

PACKAGE = "aastar_ros"
HERE = os.path.dirname(os.path.abspath(__file__))


def tree(folder, patterns):
    """Map share/<pkg>/<subfolder> to the files under folder matching patterns.

    Keep the folder structure, so relative paths inside scene files
    (meshes next to the scene) still resolve in the install space.
    """
    grouped = {}
    for pattern in patterns:
        for path in glob(os.path.join(folder, "**", pattern), recursive=True):
            if os.path.isfile(path):
                target = os.path.join("share", PACKAGE, os.path.dirname(path))
                grouped.setdefault(target, []).append(path)
    return [(target, sorted(files)) for target, files in sorted(grouped.items())]


# setuptools wants data file paths relative to setup.py.
os.chdir(HERE)

MESH_PATTERNS = ["*.stl", "*.STL", "*.obj", "*.dae", "*.ply"]

data_files = [
    ("share/ament_index/resource_index/packages", ["resource/" + PACKAGE]),
    ("share/" + PACKAGE, ["package.xml"]),
]
data_files += tree("urdf", ["*"])
data_files += tree("config", ["*.yaml"])
data_files += tree(os.path.join("config", "scenes"), MESH_PATTERNS)

setup(
    name=PACKAGE,
    version="0.1.0",
    # Namespace search, so a layer folder without __init__.py is still installed.
    packages=find_namespace_packages(include=[PACKAGE, PACKAGE + ".*"], exclude=["*.__pycache__"]),
    data_files=data_files,
    install_requires=["setuptools"],
    zip_safe=True,
    maintainer="aastar_ros maintainers",
    maintainer_email="maintainer@aastar-ros.org",
    description="Adaptive Advanced A* joint-space motion planning as a ROS 2 node.",
    license="BSD-3-Clause",
    python_requires=">=3.10",
    entry_points={
        "console_scripts": [
            "aastar_planner = aastar_ros.node.planner_node:main",
            "aastar_mock_controller = aastar_ros.node.mock_controller:main",
            "aastar = aastar_ros.cli:main",
        ],
    },
)
