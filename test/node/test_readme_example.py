"""The README's first plan from Python runs as printed, in a process of its own, against a running node."""

from __future__ import annotations

import os
import re
import subprocess
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[2]


def readme_python_example() -> str:
    """Return the first python code block after the README's heading "A first plan from Python"."""
    text = (REPO / "README.md").read_text()
    section = text[text.index("## A first plan from Python"):]
    match = re.search(r"```python\n(.*?)```", section, flags=re.S)
    assert match, "no python block under 'A first plan from Python'"
    return match.group(1)


def test_the_readme_python_example_plans(ros, tmp_path):
    code = readme_python_example()
    assert len(code.strip().splitlines()) <= 12
    ros.start_planner(matrix_file=str(tmp_path / "matrix.json"))   # the defaults: the table workcell
    env = {**os.environ, "ROS_DOMAIN_ID": str(ros.domain_id)}
    done = subprocess.run([sys.executable, "-c", code], cwd=REPO, env=env, capture_output=True, text=True,
                          timeout=120)
    assert done.returncode == 0, done.stderr[-2000:]
    assert done.stdout.startswith("1 planned "), done.stdout
