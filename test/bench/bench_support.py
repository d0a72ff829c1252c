"""Helpers of the benchmark tests: the generated workcells they share, and the aastar command in a child process."""

import os
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
#: Two tune seeds: a boxes and a cylinders workcell (1000 % 8 = 0, 1001 % 8 = 1).
SEEDS = (1000, 1001)
#: Small workcells: two tasks, one free task, short proofs.
SMALL = ["--tasks", "2", "--free-tasks", "1", "--proof-checks", "100000"]


def child_env() -> dict:
    """Return the environment of a child `aastar` process (it bootstraps its own library path)."""
    env = dict(os.environ)
    env.pop("_ROS_WHEELS_BOOTSTRAP_COMPLETE", None)
    env["MPLBACKEND"] = "Agg"
    return env


def aastar(*args, timeout=300, check=True):
    """Run the aastar command in a child process; return the CompletedProcess."""
    proc = subprocess.run([sys.executable, "-m", "aastar_ros.cli", *map(str, args)], cwd=ROOT, env=child_env(),
                          capture_output=True, text=True, timeout=timeout)
    if check:
        assert proc.returncode == 0, proc.stdout[-2000:] + proc.stderr[-3000:]
    return proc
