"""ROS domains of the suite, claimed so that two test runs on one machine never share one at the same time.

Every test module that starts ROS 2 takes a domain of its own: the run's domain (ROS_DOMAIN_ID) plus an offset
(from the module's name, or a fixed one). Two runs at once (two clones, a benchmark beside the suite) would still
meet on some domains, and a node of one run then answers the other run's requests: a planning scene request
answered from another node's world looks like a lost object. So each domain in use is held with an exclusive
lock on a file in the temporary folder (flock: released by the kernel when the process ends, even on SIGKILL);
a domain another process holds is skipped for the next free one, and so is one where a short probe already
sees ROS nodes (a run whose lock files this machine cannot see, a benchmark, a node left running). Claims of a
module are released when the module ends (test/conftest.py), the run's own domain when the run ends.
"""

from __future__ import annotations

import atexit
import fcntl
import os
import tempfile
import time
import warnings
import zlib
from pathlib import Path

LOCK_DIR = Path(tempfile.gettempdir()) / "aastar_ros_test_domains"
FIRST, COUNT = 10, 90          # domains 10..99: clear of 0 (the default) and valid for any RMW's port formula
# How long a probe listens for nodes already on a domain before it is taken [s] (0: no probe).
PROBE_S = float(os.environ.get("AASTAR_TEST_DOMAIN_PROBE_S", "0.5"))

_held: dict[str, tuple[int, object]] = {}     # key -> (domain, open lock file)
_RUN_KEY = "<run>"


def _lock(domain: int):
    """Return the open lock file of `domain` when this process now holds it, else None."""
    LOCK_DIR.mkdir(parents=True, exist_ok=True)
    handle = open(LOCK_DIR / f"{domain}.lock", "a+")
    try:
        fcntl.flock(handle, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except OSError:
        handle.close()
        return None
    handle.seek(0)
    handle.truncate()
    handle.write(f"{os.getpid()}\n")
    handle.flush()
    return handle


def _busy(domain: int) -> list[str]:
    """Return the ROS nodes already on `domain` (seen within PROBE_S; [] when none, or no probe)."""
    if PROBE_S <= 0:
        return []
    import rclpy

    context = rclpy.Context()
    rclpy.init(context=context, domain_id=domain)
    try:
        node = rclpy.create_node(f"aastar_test_domain_probe_{os.getpid()}", context=context)
        try:
            end = time.monotonic() + PROBE_S
            while True:
                others = [n for n in node.get_node_names() if not n.startswith("aastar_test_domain_probe_")]
                if others or time.monotonic() >= end:
                    return others
                time.sleep(0.05)
        finally:
            node.destroy_node()
    finally:
        rclpy.try_shutdown(context=context)


def _claim(key: str, preferred: int) -> int:
    if key in _held:
        return _held[key][0]
    for step in range(COUNT):
        domain = (preferred - FIRST + step) % COUNT + FIRST
        handle = _lock(domain)
        if handle is None:
            continue
        others = _busy(domain)
        if others:
            # Another machine's run behind the same loopback, a benchmark, a node left running: not ours to share.
            warnings.warn(f"ROS domain {domain} already has nodes {sorted(others)[:5]}; taking the next free one")
            handle.close()
            continue
        _held[key] = (domain, handle)
        return domain
    warnings.warn(f"every ROS domain {FIRST}..{FIRST + COUNT - 1} is held by other test runs; using {preferred}")
    return preferred


def claim_run_domain() -> int:
    """Hold the run's ROS_DOMAIN_ID, or the next free one if another run holds it (then set in the environment).

    A domain outside 10..99 chosen by hand is held as it is, or kept with a warning if another process holds it.
    """
    wanted = int(os.environ.get("ROS_DOMAIN_ID") or os.getpid() % COUNT + FIRST)
    if FIRST <= wanted < FIRST + COUNT:
        domain = _claim(_RUN_KEY, wanted)
    else:
        handle = _lock(wanted)
        if handle is None:
            warnings.warn(f"ROS_DOMAIN_ID {wanted} is held by another test run; keeping it as asked")
        else:
            _held[_RUN_KEY] = (wanted, handle)
        domain = wanted
    os.environ["ROS_DOMAIN_ID"] = str(domain)
    return domain


def claim(key: str, offset: int | None = None) -> int:
    """Return the domain of `key` (a module's or a test's name), held until release_modules().

    It is the run's domain plus `offset` (default: from the name, 0..36, as the node tests have always used),
    or the next domain no other process holds.
    """
    if offset is None:
        offset = zlib.crc32(key.encode()) % 37
    base = int(os.environ.get("ROS_DOMAIN_ID", str(FIRST)))
    return _claim(key, (base + offset) % COUNT + FIRST)


def release_modules() -> None:
    """Release every claim but the run's own domain."""
    for key in [k for k in _held if k != _RUN_KEY]:
        _domain, handle = _held.pop(key)
        handle.close()


@atexit.register
def _release_all() -> None:
    for _domain, handle in _held.values():
        handle.close()
    _held.clear()
