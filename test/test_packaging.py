"""The repository root is an ament_python ROS package; a built wheel must carry the ROS index files."""

import subprocess
import sys
import xml.etree.ElementTree as ET
import zipfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def test_package_xml_is_format3_ament_python():
    root = ET.parse(ROOT / "package.xml").getroot()
    assert root.tag == "package" and root.get("format") == "3"
    assert root.findtext("name") == "chute_mapper"
    assert root.find("export/build_type").text == "ament_python"
    assert (ROOT / "resource" / "chute_mapper").exists()


def test_required_layout_exists():
    for p in ("package.xml", "setup.py", "chute_mapper", "sim_node", "launch_scripts", "test", "bags", "bench", "docs"):
        assert (ROOT / p).exists(), p


def test_wheel_installs_the_ament_index_marker_and_package_xml(tmp_path):
    r = subprocess.run(
        [
            sys.executable, "-m", "pip", "wheel", "--no-deps", "--no-build-isolation", "-q",
            "-w", str(tmp_path), str(ROOT),
        ],
        capture_output=True, text=True, timeout=300,
    )
    assert r.returncode == 0, r.stderr
    wheel = next(tmp_path.glob("chute_mapper-*.whl"))
    names = zipfile.ZipFile(wheel).namelist()
    data = [n for n in names if ".data/data/" in n]
    assert any(n.endswith("share/ament_index/resource_index/packages/chute_mapper") for n in data)
    assert any(n.endswith("share/chute_mapper/package.xml") for n in data)
    assert any(n.endswith("sim_node/scenarios/large_scale.yaml") for n in names)
    assert "chute_mapper/config/fastdds_localhost.xml" in names  # the loopback-only DDS profile (docs/reliability.md)
    assert any(n.endswith("share/chute_mapper/config/fastdds_localhost.xml") for n in data)
    for node in ("sim_node", "mapper_node", "recorder"):  # example params files, keyed by the node's name
        assert any(n.endswith(f"share/chute_mapper/params/{node}.yaml") for n in data), node
    assert any(n.endswith("share/chute_mapper/launch/sim_and_mapper.launch.py") for n in data)
    entry = next(n for n in names if n.endswith("entry_points.txt"))
    text = zipfile.ZipFile(wheel).read(entry).decode()
    assert "chute-mapper = chute_mapper.cli:main" in text
