"""The paper experiment end to end on the reduced world: JSON, PNGs, table, and re-checked paths."""

import json

import numpy as np
import pytest

from aastar_ros import cli
from aastar_ros.experiments import paper3d
from aastar_ros.experiments.world3d import SMALL_WORLD, World3D

STEPS = 4


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory):
    out = tmp_path_factory.mktemp("paper")
    code = cli.main(["paper", "--world", "small", "--steps", str(STEPS), "--out", str(out), "--no-progress"])
    assert code == 0
    return out


def test_writes_strict_json_with_every_step(run_dir):
    data = json.loads((run_dir / "paper3d.json").read_text(), parse_constant=pytest.fail)
    assert [s["step"] for s in data["steps"]] == list(range(STEPS + 1))
    for key in ("path_points", "reference_points", "expansions", "cost", "time", "A"):
        assert all(key in s for s in data["steps"])
    a0 = np.array(data["steps"][0]["A"])
    np.testing.assert_array_equal(a0, np.array(data["initial_matrix"]))
    np.testing.assert_array_equal(np.abs(a0[:, :3]).sum(axis=1), np.ones(6))
    # Each update rewards top_k rows by one unit on every entry of their weight vectors.
    for series, top_k in ((data["steps"], 1), (data["compare"]["steps"], 3)):
        for before, after in zip(series, series[1:]):
            a, b = np.array(before["A"]), np.array(after["A"])
            changed = np.flatnonzero(np.any(a != b, axis=1))
            assert sorted(after["rewarded"]) == changed.tolist() and len(changed) <= top_k
            for i in changed:
                np.testing.assert_allclose(b[i], a[i] / np.abs(a[i]).max() * (np.abs(a[i]).max() + 1))
    # Learning shortens P_opt on this task (the paper's Fig. 4): fewer points after 4 steps than with A_0.
    assert data["steps"][STEPS]["path_points"] < data["steps"][0]["path_points"]
    # Standard A* is optimal, BFS is not allowed to beat it.
    assert data["astar"]["cost"] <= data["bfs"]["cost"]
    assert data["steps"][0]["path_points"] == data["astar"]["path_points"]


def test_paths_are_collision_free_in_a_fresh_world(run_dir):
    data = json.loads((run_dir / "paper3d.json").read_text())
    world = World3D(SMALL_WORLD)
    start, goal = world.start_goal()
    for rec in [data["bfs"], data["astar"], *data["steps"][1:]]:
        path = np.array(rec["path"])
        assert len(path) == rec["path_points"]
        np.testing.assert_array_equal(path[0], start)
        np.testing.assert_array_equal(path[-1], goal)
        assert all(world.is_state_valid(q) for q in path)
        assert all(world.is_motion_valid(a, b) for a, b in zip(path, path[1:]))


def test_draws_the_figures(run_dir):
    for name in ("fig3_paths.png", "fig4_learning.png"):
        data = (run_dir / name).read_bytes()
        assert data[:8] == b"\x89PNG\r\n\x1a\n" and len(data) > 5000


def test_table_puts_the_paper_beside_ours(run_dir, capsys):
    data = json.loads((run_dir / "paper3d.json").read_text())
    table = paper3d.markdown_table(data)
    lines = table.splitlines()
    assert lines[0].startswith("| algorithm | #P_opt paper | #P_opt ours")
    astar = next(line for line in lines if line.startswith("| standard A* |"))
    cells = [c.strip() for c in astar.split("|")[1:-1]]
    assert cells[1] == "137" and cells[2] == str(data["astar"]["path_points"])
    assert any(line.startswith("| AA* (3 learning steps) | 77 |") for line in lines)
    text = paper3d.report(data)
    assert "beside the paper's A_14" in text and "+7.0" in text


def test_bad_step_count_is_refused(tmp_path, capsys):
    assert cli.main(["paper", "--world", "small", "--steps", "-1", "--out", str(tmp_path)]) == 2
    assert "--steps must be >= 0" in capsys.readouterr().err
