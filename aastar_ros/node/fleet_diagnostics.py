"""The fleet store's state on /diagnostics (diagnostic_msgs/DiagnosticArray), once a second in the fleet mode.

One DiagnosticStatus per store: "<node>: roadmap store" and "<node>: matrix store", level OK, or WARN while the
store is degraded (the server away), with the reason as message and the queue's figures as values. The names and
hardware_id hold the server, database and schema (never the password).
"""

from __future__ import annotations

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue


def store_status(name: str, store, values: dict) -> DiagnosticStatus:
    degraded = getattr(store, "degraded", None)
    return DiagnosticStatus(
        level=DiagnosticStatus.WARN if degraded else DiagnosticStatus.OK, name=name,
        message=f"degraded: {degraded.splitlines()[0]}" if degraded else "ok", hardware_id=str(store.path),
        values=[KeyValue(key=str(k), value=str(v)) for k, v in values.items()])


def fleet_diagnostics(node_name: str, roadmap_store, matrix_store, stamp) -> DiagnosticArray:
    """Return the DiagnosticArray of a fleet node's stores (either may be None: left out)."""
    array = DiagnosticArray()
    array.header.stamp = stamp
    if roadmap_store is not None and hasattr(roadmap_store, "status"):
        array.status.append(store_status(f"{node_name}: roadmap store", roadmap_store, roadmap_store.status()))
    if matrix_store is not None and hasattr(matrix_store, "degraded"):
        array.status.append(store_status(f"{node_name}: matrix store", matrix_store,
                                         {"version": matrix_store.version, "learning_step": matrix_store.learned.step,
                                          "conflicts": matrix_store.conflicts}))
    return array
