"""Persistence: round trip of every field, atomic writes under SIGKILL, corrupt and mismatched files."""

import json
import math
import os
import random
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from aastar_ros.core import (AdaptiveMatrix, LearnedMatrix, LearningRule, MatrixFileError,
                             load_matrix, plan, save_matrix)

NAMES = ["shoulder", "elbow", "wrist"]
HERE = Path(__file__).resolve().parent
REPO = HERE.parents[1]


def learned_state():
    """A learned matrix after three steps with reward, decay and pruning (so moves changed too)."""
    initial = AdaptiveMatrix.unit([0.1, 0.2, 0.05], cost=[1.0, 2.0, 0.5], names=NAMES)
    rule = LearningRule(increment=0.5, top_k=2, min_share=0.1, proportional=True, decay=0.4,
                        prune_threshold=0.5, seed=11, keep_best_by="expansions", max_weight=9.0)
    lm = LearnedMatrix.fresh(initial, rule, quantum=1e-5)
    for goal in ((0.5, 0.4, 0.1), (0.3, 0.6, -0.1), (0.5, 0.4, 0.1)):
        lm = lm.update(plan(lm.matrix, (0, 0, 0), goal, lambda q: True, lambda a, b: True))
    assert any(e["pruned"] for e in lm.history) and lm.best_score < math.inf
    return lm


def test_round_trip_keeps_every_field(tmp_path):
    lm = learned_state()
    path = tmp_path / "sub" / "matrix.json"
    save_matrix(path, lm)
    back = load_matrix(path, names=NAMES)
    assert back == lm
    for field in ("initial", "matrix", "rule", "step", "history", "best", "best_step", "best_score",
                  "quantum", "names"):
        assert getattr(back, field) == getattr(lm, field), field
    assert np.array_equal(back.matrix.base_moves, lm.matrix.base_moves)
    assert np.array_equal(back.matrix.weights, lm.matrix.weights)
    data = json.loads(path.read_text())
    assert data["format"] == "aastar_ros/learned-matrix" and data["version"] == 1
    assert data["names"] == NAMES and data["step"] == 3
    assert path.read_text().count("\n") > 20  # indented, readable by a person
    assert [p.name for p in path.parent.iterdir()] == ["matrix.json"]  # no temporary file left


def test_round_trip_of_a_fresh_state(tmp_path):
    lm = LearnedMatrix.fresh(AdaptiveMatrix.unit([1.0, 1.0]))
    save_matrix(tmp_path / "m.json", lm)
    back = load_matrix(tmp_path / "m.json")
    assert back == lm and back.best_score == math.inf and back.history == ()


def test_overwrite_replaces_the_old_content(tmp_path):
    lm = learned_state()
    path = tmp_path / "m.json"
    save_matrix(path, lm.reset())
    save_matrix(path, lm)
    assert load_matrix(path) == lm


def load_state_ok(path):
    back = load_matrix(path)
    n = back.step
    w = back.matrix.weights
    assert w.shape == (2000, 7)
    assert np.all(w == n + 1.0), "weights of different states mixed in one file"
    assert len(back.history) == n and all(e["step"] == i + 1 for i, e in enumerate(back.history))
    return n


def test_atomic_write_survives_sigkill(tmp_path):
    """Kill a child that keeps rewriting a big matrix file, 30 times: at random moments, or aimed at a write.

    After every kill the file loads and holds one complete state (weights all n + 1, n history entries),
    Leftover temporary files show that some kills landed inside a write.
    """
    rnd = random.Random(20240613)
    path = tmp_path / "learned.json"
    env = dict(os.environ, PYTHONPATH=str(REPO) + os.pathsep + os.environ.get("PYTHONPATH", ""))
    leftovers = 0
    for trial in range(30):
        child = subprocess.Popen([sys.executable, str(HERE / "atomic_writer_child.py"), str(path)],
                                 stdout=subprocess.PIPE, env=env, cwd=str(REPO))
        try:
            assert child.stdout.readline().strip() == b"ready"
            if trial % 2:
                time.sleep(rnd.uniform(0.0, 0.3))
            else:
                # Aim at the write itself: kill the moment a temporary file exists (within 2 s).
                deadline = time.monotonic() + 2.0
                while time.monotonic() < deadline and not any(
                        e.name != path.name for e in os.scandir(tmp_path)):
                    pass
            child.send_signal(signal.SIGKILL)
        finally:
            child.kill()
            child.wait()
            child.stdout.close()
        assert child.returncode == -signal.SIGKILL
        n = load_state_ok(path)
        assert n >= 0
        temps = [p for p in tmp_path.iterdir() if p.name != path.name]
        leftovers += bool(temps)
        for p in temps:
            p.unlink()
    assert leftovers >= 1, "no kill landed during a write; the test proved nothing"


def write(tmp_path, data, text=None):
    path = tmp_path / "bad.json"
    path.write_text(text if text is not None else json.dumps(data))
    return path


def good_data():
    from aastar_ros.core.persistence import to_dict
    return to_dict(learned_state())


@pytest.mark.parametrize("mutate,problem", [
    (lambda d: d.update(format="something/else"), "field 'format'"),
    (lambda d: d.update(version=2), "format version 2 is not supported"),
    (lambda d: d.pop("version"), "format version None"),
    (lambda d: d.pop("names"), "missing field 'names'"),
    (lambda d: d.update(step=-1), "'step' is -1"),
    (lambda d: d.update(step="3"), "field 'step' must be int"),
    (lambda d: d.update(step=2), "'history' has 3 entries but 'step' is 2"),
    (lambda d: d["history"].pop(), "'history' has 2 entries but 'step' is 3"),
    (lambda d: d["current"].pop("weights"), "missing field 'current.weights'"),
    (lambda d: d["best"].pop("step"), "missing field 'best.step'"),
    (lambda d: d["initial"].update(moves="x"), "field 'initial.moves' must be list"),
    (lambda d: d["current"].update(moves=d["current"]["moves"][:-1], costs=d["current"]["costs"][:-1],
                                   weights=d["current"]["weights"][:-1]), "'current' has shape (5, 3)"),
    (lambda d: d["initial"].update(costs=d["initial"]["costs"][:-1]), "costs must have one entry per row"),
    (lambda d: d["current"]["weights"][0].pop(), "current"),
    (lambda d: d["best"]["weights"][2].append(1.0), "best"),
    (lambda d: d["current"]["weights"][1].__setitem__(0, -1.0), "every weight must be > 0"),
    (lambda d: d["initial"]["costs"].__setitem__(0, 0.0), "every cost must be > 0"),
    (lambda d: d.update(names=["a", "b"]), "expected 3 dimension names, got 2"),
    (lambda d: d["rule"].update(increment=-1), "LearningRule.increment"),
    (lambda d: d["rule"].update(colour="red"), "colour"),
])
def test_corrupt_files_raise_matrix_file_error(tmp_path, mutate, problem):
    data = good_data()
    mutate(data)
    path = write(tmp_path, data)
    with pytest.raises(MatrixFileError) as info:
        load_matrix(path)
    assert info.value.path == str(path)
    assert str(path) in str(info.value)
    assert problem in str(info.value), str(info.value)


def test_truncated_and_non_json_files(tmp_path):
    text = json.dumps(good_data(), indent=1)
    path = write(tmp_path, None, text[: len(text) // 2])
    with pytest.raises(MatrixFileError, match="not valid JSON") as info:
        load_matrix(path)
    assert str(path) in str(info.value) and "line" in str(info.value)
    with pytest.raises(MatrixFileError, match="top level must be a JSON object"):
        load_matrix(write(tmp_path, [1, 2, 3]))
    (tmp_path / "bin.json").write_bytes(b"\xff\xfe\x00garbage")
    with pytest.raises(MatrixFileError, match="cannot be read"):
        load_matrix(tmp_path / "bin.json")


def test_file_of_other_dimensions_is_refused_with_both_name_lists(tmp_path):
    path = tmp_path / "m.json"
    save_matrix(path, learned_state())
    with pytest.raises(MatrixFileError) as info:
        load_matrix(path, names=["shoulder", "elbow", "hand"])
    message = str(info.value)
    assert str(path) in message
    assert "['shoulder', 'elbow', 'wrist']" in message and "['shoulder', 'elbow', 'hand']" in message
    assert load_matrix(path, names=NAMES).names == tuple(NAMES)
