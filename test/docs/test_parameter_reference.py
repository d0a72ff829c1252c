"""The node's parameters, its YAML file and the parameter tables of the docs say the same."""

from __future__ import annotations

import re
from pathlib import Path

import pytest
import yaml

from aastar_ros import paths
from aastar_ros.node.planner_node import PARAMETERS

REPO = Path(__file__).resolve().parents[2]
REFERENCE = REPO / "docs" / "ros_interface.md"
ROW = re.compile(r"^\| `([\w.]+)` \| `([^`]*)` \| (.+) \|$")


def parameter_rows(page: Path) -> dict[str, str]:
    """Return name -> default text of every row of the `| parameter | default | meaning |` tables of a page."""
    rows, inside = {}, False
    for line in page.read_text().splitlines():
        if line.startswith("| parameter | default | meaning |"):
            inside = True
            continue
        if inside and not line.startswith("|"):
            inside = False
        match = ROW.match(line) if inside else None
        if match:
            assert match.group(1) not in rows, f"{page.name}: {match.group(1)} listed twice"
            rows[match.group(1)] = match.group(2)
        elif inside and not line.startswith("| ---"):
            pytest.fail(f"{page.name}: parameter row not of the form | `name` | `default` | meaning |: {line}")
    return rows


def as_text(value) -> str:
    """Return a default as the tables write it (YAML spelling)."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, str):
        return value if value else '""'
    return repr(value)


def test_yaml_defaults_equal_the_declared_parameters():
    data = yaml.safe_load((paths.config_dir() / "aastar_planner.yaml").read_text())
    params = data["aastar_planner"]["ros__parameters"]

    def flat(d, prefix=""):
        for key, value in d.items():
            if isinstance(value, dict):
                yield from flat(value, f"{prefix}{key}.")
            else:
                yield f"{prefix}{key}", value

    from_file = dict(flat(params))
    assert set(from_file) == set(PARAMETERS)
    for name, (default, description) in PARAMETERS.items():
        assert from_file[name] == default and type(from_file[name]) is type(default), name
        assert description


def test_the_reference_lists_every_declared_parameter_with_its_default():
    rows = parameter_rows(REFERENCE)
    assert sorted(set(PARAMETERS) - set(rows)) == [], "declared but not in docs/ros_interface.md#parameters"
    assert sorted(set(rows) - set(PARAMETERS)) == [], "in docs/ros_interface.md#parameters but not declared"
    for name, (default, _) in PARAMETERS.items():
        assert rows[name] == as_text(default), f"{name}: the reference says {rows[name]}, the node {default!r}"


@pytest.mark.parametrize("page", [REPO / "README.md", *sorted((REPO / "docs").glob("*.md"))],
                         ids=lambda p: p.name)
def test_every_parameter_table_agrees_with_the_node(page):
    for name, text in parameter_rows(page).items():
        assert name in PARAMETERS, f"{page.name}: {name} is no parameter of the node"
        assert text == as_text(PARAMETERS[name][0]), f"{page.name}: {name} default {text}"


def test_the_table_check_sees_a_wrong_default(tmp_path):
    """Guard the guard: a row with another default or an unknown name is found."""
    page = tmp_path / "p.md"
    page.write_text("| parameter | default | meaning |\n| --- | --- | --- |\n| `epsilon` | `5.0` | inflation |\n"
                    "| `no_such` | `1` | x |\n")
    rows = parameter_rows(page)
    assert rows == {"epsilon": "5.0", "no_such": "1"}
    assert rows["epsilon"] != as_text(PARAMETERS["epsilon"][0]) and "no_such" not in PARAMETERS
