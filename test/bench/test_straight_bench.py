"""straight-bench's lines (aastar_ros/bench/straight_bench.py): with --lines new no call repeats a line the node
could answer from its straight-move memory; with --lines repeat the four lines come back in turns."""

from __future__ import annotations

import numpy as np

from aastar_ros.bench.straight_bench import LINES, line_offset
from aastar_ros.pipeline.cartesian_memory import POSITION_TOLERANCE_M


def test_new_lines_are_never_within_the_memorys_tolerance_of_each_other():
    ends = [line_offset(k, "new", i) for k in range(60) for i in (0, 1)]
    for a in range(len(ends)):
        for b in range(a + 1, len(ends)):
            assert np.linalg.norm(ends[a] - ends[b]) > POSITION_TOLERANCE_M, (a, b)
    # Each still a 0.3 m line along its direction (the shift across it is small).
    assert all(abs(np.linalg.norm(e) - 0.3) < 1e-5 for e in ends)


def test_repeated_lines_come_back_in_turns_the_same_for_both_interfaces():
    for k in range(12):
        assert np.array_equal(line_offset(k, "repeat", 0), np.array(LINES[k % len(LINES)]))
        assert np.array_equal(line_offset(k, "repeat", 1), line_offset(k, "repeat", 0))
