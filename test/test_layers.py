"""Every import of the package goes downwards: the layer table of aastar_ros/layers.py, checked with ast."""

from __future__ import annotations

import ast
import re
from pathlib import Path

from aastar_ros import layers

REPO = Path(__file__).resolve().parents[1]
PACKAGE = REPO / "aastar_ros"


def module_name(path: Path, root: Path) -> str:
    """Return a file's module path inside the package: robot/checker.py -> "robot.checker"."""
    parts = list(path.relative_to(root).with_suffix("").parts)
    if parts[-1] == "__init__" and len(parts) > 1:
        parts.pop()
    return ".".join(parts)


def imports(path: Path, root: Path):
    """Yield (line, imported name) for every import in a file: package modules relative to the package root
    ("core.search.plan"), third-party ones as "<external>.name"."""
    module = module_name(path, root)
    is_package = path.name == "__init__.py"
    # The package a relative import starts from: the module's own package.
    here = module.split(".") if is_package else module.split(".")[:-1]
    if module == "__init__":
        here = []
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.Import):
            for alias in node.names:
                yield node.lineno, alias.name
        elif isinstance(node, ast.ImportFrom):
            if node.level == 0:
                for alias in node.names:
                    yield node.lineno, f"{node.module}.{alias.name}"
                continue
            base = here[:len(here) - (node.level - 1)] if node.level > 1 else here
            prefix = ".".join(["aastar_ros", *base, *([node.module] if node.module else [])])
            for alias in node.names:
                yield node.lineno, f"{prefix}.{alias.name}"


def violations(root: Path, table=layers) -> list[str]:
    """Return every import under root that goes up or sideways in the table, and every module it lacks."""
    found = []
    for path in sorted(root.rglob("*.py")):
        module = module_name(path, root)
        part = table.part_of(module)
        where = path.relative_to(root.parent)
        if part is None:
            found.append(f"{where}: module {module!r} is in no layer: add its folder to LAYERS")
            continue
        rank = table.LAYERS[part]
        for line, name in imports(path, root):
            top, _, rest = name.partition(".")
            if top == "aastar_ros":
                target = table.part_of(rest)
                if target is None or target == part:
                    continue
                if table.LAYERS[target] >= rank:
                    found.append(f"{where}:{line}: {part} (rank {rank}) imports {rest} from {target} "
                                 f"(rank {table.LAYERS[target]})")
            elif table.external_rank(name) > rank:
                found.append(f"{where}:{line}: {part} (rank {rank}) imports {name}, allowed from rank "
                             f"{table.external_rank(name)}")
    return found


def test_no_module_imports_from_a_layer_above_its_own():
    found = violations(PACKAGE)
    assert not found, "\n".join(found)


def test_the_check_finds_upward_sideways_and_external_imports(tmp_path):
    """Guard the guard: a fake package with one import of each wrong kind, and a folder the table lacks."""
    root = tmp_path / "aastar_ros"
    for folder in ("core", "robot", "bench", "experiments", "extra"):
        (root / folder).mkdir(parents=True)
        (root / folder / "__init__.py").write_text("")
    (root / "__init__.py").write_text("")
    (root / "core" / "bad.py").write_text("def f():\n    from ..robot.model import RobotModel\n")
    (root / "core" / "ros.py").write_text("import rclpy\n")
    (root / "robot" / "ok.py").write_text("from ..core import bad\nfrom . import sibling\nimport numpy\n")
    (root / "bench" / "side.py").write_text("from aastar_ros.experiments import paper3d\n")
    (root / "extra" / "new.py").write_text("")
    (root / "core" / "compiled.py").write_text("from aastar_native import _search\nfrom aastar_native import _robot\n")
    found = violations(root)
    assert len(found) == 6, found
    assert any("core/compiled.py:2" in f and "aastar_native._robot" in f for f in found)
    assert any("core/bad.py:2: core (rank 0) imports robot.model.RobotModel from robot" in f for f in found)
    assert any("core/ros.py:1" in f and "rclpy" in f for f in found)
    assert any("bench/side.py:1: bench (rank 5) imports experiments.paper3d" in f for f in found)
    assert sum("extra" in f and "no layer" in f for f in found) == 2


def test_the_layer_table_is_the_one_in_the_docs():
    page = (REPO / "docs" / "architecture.md").read_text()
    rows = dict(re.findall(r"^\| `([\w.]+)` \| (\d+) \|", page, flags=re.M))
    assert {name: int(rank) for name, rank in rows.items()} == layers.LAYERS
