"""Seed ranges: tune and report seeds never meet, the sweep refuses report seeds, the bench names its range."""

import subprocess
import sys

import pytest

from aastar_ros.bench.seeds import (REPORT_PAGE_SEEDS, REPORT_SEEDS, TUNE_SEEDS, SeedRangeError, format_seeds,
                                    parse_seeds, range_label, require_tune_seeds)
from bench_support import ROOT, child_env


def test_tune_and_report_ranges_are_disjoint():
    assert TUNE_SEEDS.step == REPORT_SEEDS.step == 1
    assert not set(TUNE_SEEDS) & set(REPORT_SEEDS)
    assert TUNE_SEEDS.stop <= REPORT_SEEDS.start or REPORT_SEEDS.stop <= TUNE_SEEDS.start
    assert set(parse_seeds(REPORT_PAGE_SEEDS)) <= set(REPORT_SEEDS)
    assert min(TUNE_SEEDS) >= 1


def test_seed_lists_parse_and_print_back():
    assert parse_seeds("1000-1003") == (1000, 1001, 1002, 1003)
    assert parse_seeds(" 7, 9-10 ,12") == (7, 9, 10, 12)
    assert format_seeds([12, 7, 9, 10]) == "7,9-10,12"
    assert parse_seeds(format_seeds(range(9000, 9024))) == tuple(range(9000, 9024))
    for bad, words in (("x", "not a seed"), ("5-3", "A <= B"), ("0", ">= 1"), ("4,4", "twice"), (",", "no seed")):
        with pytest.raises(SeedRangeError, match=words):
            parse_seeds(bad)


def test_range_labels():
    assert range_label([1000, 1001]) == "tune"
    assert range_label([9000]) == "report"
    assert range_label([None, None]) == "bundled"
    assert range_label([1000, 9000]) == "mixed (report, tune)"
    assert range_label([20]) == "outside both ranges"


def test_tuning_takes_tune_seeds_only():
    require_tune_seeds([1000, 4999])
    with pytest.raises(SeedRangeError, match=r"refuses report seeds \(9000-9001\)"):
        require_tune_seeds([1000, 9000, 9001])
    with pytest.raises(SeedRangeError, match="tune seeds only"):
        require_tune_seeds([5])


def _sweep(*args):
    return subprocess.run([sys.executable, str(ROOT / "scripts" / "planner_sweep.py"), *args], cwd=ROOT,
                          env=child_env(), capture_output=True, text=True, timeout=120)


def test_the_sweep_refuses_report_seeds_before_generating_anything(tmp_path):
    proc = _sweep("--seeds", "1000,9003", "--workcells", str(tmp_path / "w"))
    assert proc.returncode != 0 and "refuses report seeds (9003)" in proc.stderr, proc.stderr
    assert not (tmp_path / "w").exists()


def test_the_sweep_refuses_a_folder_of_report_workcells_and_bundled_sets(tmp_path):
    scene = ROOT / "config" / "scenes" / "table.yaml"
    tasks = tmp_path / "tasks"
    tasks.mkdir()
    body = "tasks:\n  - {name: a, start: [0.0, 0.3, 1.2, 0.0, 0.5, 0.0], goal: [0.6, 0.5, 1.0, 0.0, 0.8, 0.0]}\n"
    (tasks / "boxes_9000.yaml").write_text(f"scene: {scene}\nworkcell: {{type: boxes, seed: 9000}}\n" + body)
    proc = _sweep("--workcells", str(tmp_path))
    assert proc.returncode != 0 and "refuses report seeds (9000)" in proc.stderr, proc.stderr
    (tasks / "boxes_9000.yaml").write_text(f"scene: {scene}\n" + body)
    proc = _sweep("--workcells", str(tmp_path))
    assert proc.returncode != 0 and "not a generated workcell" in proc.stderr, proc.stderr
