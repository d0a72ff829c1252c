"""Disabled self-collision pairs: sampled, deterministic, and the committed SRDF is what the tool produces."""

import re
import subprocess
import sys
import xml.etree.ElementTree as ET

from aastar_ros.robot.model import MANUTEC_SRDF, MANUTEC_URDF, PACKAGE_ROOT
from aastar_ros.robot.srdf_tool import compute_disabled_pairs, render_srdf

ADJACENT = {frozenset(p) for p in [("base_link", "link_1"), ("link_1", "link_2"), ("link_2", "link_3"),
                                   ("link_3", "link_4"), ("link_4", "link_5"), ("link_5", "link_6")]}


def _pairs(text):
    root = ET.fromstring(text.split("?>", 1)[1])
    return {(frozenset((e.get("link1"), e.get("link2"))), e.get("reason")) for e in root.iter("disable_collisions")}


def test_regeneration_with_few_samples_is_deterministic():
    a = render_srdf(*compute_disabled_pairs(MANUTEC_URDF, samples=300, seed=7), command="cmd")
    b = render_srdf(*compute_disabled_pairs(MANUTEC_URDF, samples=300, seed=7), command="cmd")
    assert a == b
    # Fewer samples can only disable more pairs as "Never" (fewer chances to see a collision).
    full = {p for p, r in _pairs(MANUTEC_SRDF.read_text()) if r == "Never"}
    few = {p for p, r in _pairs(a) if r == "Never"}
    assert full <= few


def test_committed_srdf_has_the_adjacent_pairs_and_its_regeneration_command():
    text = MANUTEC_SRDF.read_text()
    pairs = _pairs(text)
    assert {p for p, r in pairs if r == "Adjacent"} == ADJACENT
    assert all(r in ("Adjacent", "Default", "Always", "Never") for _, r in pairs)
    assert "python -m aastar_ros.robot.srdf_tool urdf/manutec_r2.urdf -o urdf/manutec_r2.srdf -n 20000 -s 0" in text


def test_committed_srdf_is_reproduced_by_its_header_command(tmp_path):
    text = MANUTEC_SRDF.read_text()
    command = re.search(r"Regenerate with:\n\s*python -m aastar_ros\.robot\.srdf_tool (.*)\n", text).group(1).split()
    out = tmp_path / "r2.srdf"
    command[command.index("-o") + 1] = str(out)
    subprocess.run([sys.executable, "-m", "aastar_ros.robot.srdf_tool", *command, "--quiet"], check=True,
                   cwd=PACKAGE_ROOT, capture_output=True)
    assert _pairs(out.read_text()) == _pairs(text)
    # Everything else too: groups, end effector, named states and the header (which names its output file).
    assert out.read_text().replace(str(out), "urdf/manutec_r2.srdf") == text
