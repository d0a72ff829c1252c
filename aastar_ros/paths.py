"""Locate the package's data: URDFs and config files.

Two layouts exist. In a source checkout (also when installed editable into
the project venv, which has no ament index for this package) the data lives
beside the Python package at the repository root. In a ROS install space
(colcon) it lives in the ament share directory of ``aastar_ros``.
"""

from functools import lru_cache
from pathlib import Path

PACKAGE = "aastar_ros"


@lru_cache(maxsize=1)
def share_dir() -> Path:
    """Return the folder holding package.xml, urdf/ and config/."""
    root = Path(__file__).resolve().parent.parent
    # The resource marker exists only at the repository root, never in site-packages.
    if (root / "package.xml").is_file() and (root / "resource" / PACKAGE).is_file():
        return root
    try:
        from ament_index_python.packages import (
            PackageNotFoundError,
            get_package_share_directory,
        )
    except ImportError as exc:  # pragma: no cover - ament_index_python ships with rclpy
        raise FileNotFoundError(
            f"{PACKAGE} data not found beside {root} and ament_index_python is not importable"
        ) from exc
    try:
        return Path(get_package_share_directory(PACKAGE))
    except (PackageNotFoundError, ValueError) as exc:
        raise FileNotFoundError(
            f"{PACKAGE} data not found: no package.xml and resource/{PACKAGE} in {root}, and the ament index "
            f"has no {PACKAGE} (is AMENT_PREFIX_PATH set? source install/setup.bash): {exc}"
        ) from exc


def urdf_dir() -> Path:
    """Return the folder of the bundled URDF (and SRDF) files."""
    return share_dir() / "urdf"


def config_dir() -> Path:
    """Return the folder of the bundled YAML configuration and scenes."""
    return share_dir() / "config"
