"""The benchmark keeps what it measured: a record per plan as it ends, tables rebuilt from them, time budget, kill."""

import json
import signal
import subprocess
import sys
import time

import pytest

from aastar_ros.bench.compare import pair_ratios, per_type, targets_issue13
from aastar_ros.core import native
from bench_support import ROOT, SEEDS, aastar, child_env

BENCH = ["--repetitions", "1", "--budget", "10", "--simplify-time", "0.1", "--no-progress"]


def _lines(path):
    return [json.loads(line) for line in path.read_text().splitlines()]


@pytest.fixture(scope="module")
def run(workcells, tmp_path_factory):
    """A finished run on the generated folder with the default planners of generated workcells."""
    out = tmp_path_factory.mktemp("bench")
    proc = aastar("bench", workcells, *BENCH, "--out", out, "--markdown", out / "page.md")
    return out, proc


def test_a_run_appends_one_record_per_plan_between_a_header_and_an_end(run, workcells):
    out, proc = run
    lines = _lines(out / "records.jsonl")
    kinds = [line["kind"] for line in lines]
    assert kinds[0] == "run" and kinds[-1] == "end" and kinds[1:3] == ["task_set", "task_set"]
    head = lines[0]
    assert head["planners"] == {"aastar_unit": "AA* before learning (unit matrix)", "rrtconnect": "OMPL RRTConnect"}
    assert head["seeds"]["workcells"] == f"{SEEDS[0]}-{SEEDS[1]}" and head["seeds"]["range"] == "tune"
    compiled = "native" if native.available() else "python"     # what the robot planner picks by default
    assert head["backend"] == f"search {compiled}, checks {compiled}" and head["versions"]["aastar_ros"]
    plans = [line for line in lines if line["kind"] == "plan"]
    assert len(plans) == 2 * 2 * 2                       # 2 workcells x 2 tasks x 2 planners
    assert lines[-1]["stopped"] == "done" and lines[-1]["plans"] == len(plans)
    for rec in plans:
        assert rec["type"] in ("boxes", "cylinders") and rec["seed"] in SEEDS and rec["rep"] == 0
        assert rec["success"] is True and rec["time"] > 0 and rec["path_valid"] is True
        assert rec["ended_s"] > 0
        if rec["planner"] == "aastar_unit":
            assert rec["backend"] == head["backend"]
        else:
            assert rec["simplified_length"] > 0 and rec["simplify_time"] >= 0
    # Interleaved: per task both planners, one after the other.
    order = [(r["task_set"], r["task"]) for r in plans]
    assert all(order[i] == order[i + 1] for i in range(0, len(order), 2))


def test_the_page_names_command_commit_machine_seeds_and_the_targets(run):
    out, proc = run
    page = (out / "page.md").read_text()
    assert not (out / "bench.md").exists()
    assert page.startswith("# Benchmarks\n")
    for words in ("Command: `aastar bench ", "Commit: ", "planner backend: ", "cores (shared",
                  f"Seeds: workcells {SEEDS[0]}-{SEEDS[1]} (tune range", "## Targets (issue 13)",
                  "## Per workcell type", "| boxes | 1 | 2 | 2/2 | 2/2 |", "| cylinders | 1 | 2 |",
                  "success where RRTConnect succeeds within 10 s", "## Every task"):
        assert words in page, words
    assert page in proc.stdout


def test_the_tables_are_rebuilt_from_the_records_alone(run, tmp_path):
    out, _ = run
    proc = aastar("bench", "--from-records", out / "records.jsonl", "--markdown", tmp_path / "again.md")
    assert (tmp_path / "again.md").read_text() == (out / "page.md").read_text()
    assert "8 plan records" in proc.stdout


def test_a_time_budget_stops_new_plans_and_still_writes_the_tables(workcells, tmp_path):
    proc = aastar("bench", workcells, *BENCH, "--out", tmp_path, "--time-budget", "0.001")
    lines = _lines(tmp_path / "records.jsonl")
    assert [line["kind"] for line in lines] == ["run", "task_set", "task_set", "end"]
    assert lines[-1]["stopped"] == "time budget"
    assert "stopped: time budget (time budget 0.001 s); 0 plan records" in (tmp_path / "bench.md").read_text()
    assert "time budget of 0.001 s reached" in proc.stdout + proc.stderr


def _start(workcells, out):
    return subprocess.Popen([sys.executable, "-m", "aastar_ros.cli", "bench", str(workcells), *BENCH,
                             "--repetitions", "200", "--out", str(out)], cwd=ROOT, env=child_env(),
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def _wait_for_plans(path, count, proc, timeout=120.0):
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        assert proc.poll() is None, proc.stderr.read()[-3000:]
        if path.exists() and sum('"kind": "plan"' in line for line in path.read_text().splitlines()) >= count:
            return
        time.sleep(0.05)
    raise AssertionError(f"fewer than {count} plan records in {path} within {timeout} s")


def test_a_killed_run_keeps_every_finished_record(workcells, tmp_path):
    proc = _start(workcells, tmp_path)
    try:
        _wait_for_plans(tmp_path / "records.jsonl", 3, proc)
    finally:
        proc.kill()
        proc.communicate()
    text = (tmp_path / "records.jsonl").read_text()
    lines = [json.loads(line) for line in text.splitlines() if line.endswith("}")]
    assert all(line["kind"] != "end" for line in lines)
    plans = [line for line in lines if line["kind"] == "plan"]
    assert len(plans) >= 3 and all(p["time"] > 0 for p in plans)
    rebuilt = aastar("bench", "--from-records", tmp_path / "records.jsonl")
    page = (tmp_path / "bench.md").read_text()
    assert "stopped: killed (the record file has no end line)" in page and page in rebuilt.stdout
    assert f"{len(plans)} plan records" in page


@pytest.mark.parametrize("signum", [signal.SIGINT, signal.SIGTERM])
def test_an_interrupted_run_writes_the_tables_of_what_it_measured(workcells, tmp_path, signum):
    proc = _start(workcells, tmp_path)
    try:
        _wait_for_plans(tmp_path / "records.jsonl", 2, proc)
        proc.send_signal(signum)
        stdout, stderr = proc.communicate(timeout=120)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 130, stdout[-3000:] + stderr[-3000:]
    lines = _lines(tmp_path / "records.jsonl")
    assert lines[-1]["kind"] == "end" and lines[-1]["stopped"] == "interrupted"
    assert "stopped: interrupted" in (tmp_path / "bench.md").read_text()


def test_an_earlier_record_file_is_moved_aside_not_overwritten(workcells, tmp_path):
    (tmp_path / "records.jsonl").write_text("earlier\n")
    aastar("bench", workcells, *BENCH, "--out", tmp_path, "--time-budget", "0.001")
    assert (tmp_path / "records.jsonl.1").read_text() == "earlier\n"
    assert _lines(tmp_path / "records.jsonl")[0]["kind"] == "run"


def test_usage_errors(workcells, tmp_path):
    for args, words in ((["--planners", "rrtconnect,nope"], "unknown planner 'nope'"),
                        (["--seeds", "9-5"], "A <= B"), ([tmp_path / "missing.yaml"], "task file not found")):
        proc = aastar("bench", *args, "--out", tmp_path, check=False)
        assert proc.returncode == 2 and words in proc.stderr, proc.stderr
    (tmp_path / "bad.jsonl").write_text('{"kind": "plan"}\n')
    proc = aastar("bench", "--from-records", tmp_path / "bad.jsonl", check=False)
    assert proc.returncode == 2 and "not a benchmark record file" in proc.stderr


def _rec(planner, task, time_s, success=True, **extra):
    base = {"planner": planner, "task_set": "w", "scene": "w", "type": "slot", "task": task, "rep": 0,
            "success": success, "time": time_s, "path_valid": True, "collision_time": 0.0, "expansions": 10}
    return {**base, **extra}


def test_ratios_pair_the_same_task_and_repetition():
    records = [_rec("rrtconnect", "a", 0.1, simplified_length=2.0, simplify_time=0.1),
               _rec("aastar_unit", "a", 0.2, path_length=1.0),
               _rec("node", "a", 0.05, trajectory_valid=True),
               _rec("rrtconnect", "b", 0.1, simplified_length=2.0, simplify_time=0.0),
               _rec("aastar_unit", "b", 0.4, path_length=3.0, path_valid=False),
               _rec("rrtconnect", "c", 40.0, simplified_length=2.0),       # RRTConnect beyond 30 s: not counted
               _rec("aastar_unit", "c", 1.0, success=False),
               _rec("rrtconnect", "d", 1.0, success=False),
               _rec("aastar_unit", "d", 1.0, success=False),
               _rec("node_free", "f", 0.015, trajectory_valid=True)]
    rows = {r["key"][1]: r for r in pair_ratios(records)}
    assert rows["a"]["time_ratio"] == pytest.approx(2.0) and rows["a"]["length_ratio"] == pytest.approx(0.5)
    assert rows["a"]["node_ratio"] == pytest.approx(0.25)
    assert rows["b"]["time_ratio"] == pytest.approx(4.0) and rows["b"]["aa_invalid"]
    assert rows["c"]["time_ratio"] is None and rows["d"]["rrt_ok"] is False
    (slot, total) = per_type(records)
    assert slot["type"] == "slot" and total["type"] == "all"
    assert slot["time_ratio_median"] == pytest.approx(3.0) and slot["time_ratio_max"] == pytest.approx(4.0)
    assert (slot["rrt_solved"], slot["aa_solved"], slot["aa_invalid"]) == (3, 2, 1)
    assert slot["free_roundtrip_median"] == pytest.approx(0.015)
    targets = {t["target"].split(",")[0]: t for t in targets_issue13(records)}
    assert targets["success where RRTConnect succeeds within 30 s"]["measured"] == "2/2 (100 %)"
    assert targets["paths failing the dense re-check (robot/verify.py"]["measured"] == "1 of 2"
    assert targets["whole request through the node (service round trip"]["met"] is True
    assert targets["service round trip"]["met"] is True
    assert targets["planning time (search + shortcut) / RRTConnect solve (raw first path)"]["met"] is False
