"""The layers' dependencies point one way (README, "Layout"); these tests fail on the first import that breaks it.

sim_node (simulator, topic contract, its node) <- chute_mapper.mapping <- chute_mapper.bag
<- chute_mapper.learning <- chute_mapper.sweep <- chute_mapper.ros, reports <- cli.
Only learning/ imports torch; only the node modules import rclpy.
"""

import ast
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
LAYERS = ["mapping", "bag", "learning", "sweep", "ros", "reports", "cli"]  # each may import only those before it
RCLPY_MODULES = {"sim_node/node.py", "sim_node/node_runtime.py", "chute_mapper/ros/mapper_node.py",
                 "chute_mapper/ros/recorder_node.py"}


def _sources(*folders):
    for folder in folders:
        yield from sorted((ROOT / folder).rglob("*.py"))


def _imports(path: Path, top_level_only: bool = False):
    """Every module a file imports, with the line: absolute names (the project uses no relative imports)."""
    tree = ast.parse(path.read_text())
    nodes = tree.body if top_level_only else ast.walk(tree)
    for node in nodes:
        if isinstance(node, ast.Import):
            for alias in node.names:
                yield alias.name, node.lineno
        elif isinstance(node, ast.ImportFrom):
            assert node.level == 0, f"{path}:{node.lineno}: relative import; the project imports absolutely"
            yield node.module or "", node.lineno


def _layer(module: str) -> str | None:
    parts = module.split(".")
    if parts[0] != "chute_mapper" or len(parts) < 2:
        return None
    return parts[1] if parts[1] in LAYERS else None


def test_sim_node_imports_nothing_from_chute_mapper():
    bad = [f"{p.relative_to(ROOT)}:{line} imports {m}" for p in _sources("sim_node")
           for m, line in _imports(p) if m.split(".")[0] == "chute_mapper"]
    assert not bad, bad


def test_sim_node_runs_with_chute_mapper_unimportable():
    """The dynamic check: every sim_node module imports in a process where chute_mapper cannot be found."""
    modules = sorted(f"sim_node.{p.stem}" for p in (ROOT / "sim_node").glob("*.py") if p.stem != "__init__")
    code = (
        "import sys\n"
        "class Block:\n"
        "    def find_spec(self, name, path=None, target=None):\n"
        "        if name == 'chute_mapper' or name.startswith('chute_mapper.'):\n"
        "            raise ImportError('chute_mapper is blocked in this test')\n"
        "sys.meta_path.insert(0, Block())\n"
        f"import importlib\nfor m in {modules!r}: importlib.import_module(m)\n"
        "print('ok')\n"
    )
    out = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True, timeout=120)
    assert out.returncode == 0 and out.stdout.strip() == "ok", out.stderr[-2000:]


def test_each_chute_mapper_layer_imports_only_the_layers_below_it():
    bad = []
    for p in _sources("chute_mapper"):
        rel = p.relative_to(ROOT / "chute_mapper")
        own = rel.parts[0] if len(rel.parts) > 1 else rel.stem
        if own not in LAYERS:
            continue
        for m, line in _imports(p):
            other = _layer(m)
            if other is not None and LAYERS.index(other) > LAYERS.index(own):
                bad.append(f"chute_mapper/{rel}:{line} ({own}) imports {m} ({other})")
    assert not bad, bad


def test_only_learning_imports_torch():
    bad = [f"{p.relative_to(ROOT)}:{line} imports {m}" for p in _sources("chute_mapper", "sim_node", "launch_scripts")
           for m, line in _imports(p) if m.split(".")[0] == "torch"
           and not p.is_relative_to(ROOT / "chute_mapper" / "learning")]
    assert not bad, bad


def test_only_the_node_modules_import_rclpy_at_module_level():
    bad = [f"{p.relative_to(ROOT)}:{line} imports {m}" for p in _sources("chute_mapper", "sim_node")
           for m, line in _imports(p, top_level_only=True) if m.split(".")[0] == "rclpy"
           and str(p.relative_to(ROOT)) not in RCLPY_MODULES]
    assert not bad, bad


def test_launch_scripts_import_no_cli_module():
    bad = [f"{p.relative_to(ROOT)}:{line} imports {m}" for p in _sources("launch_scripts")
           for m, line in _imports(p) if m == "chute_mapper.cli" or m.startswith("chute_mapper.cli.")]
    assert not bad, bad


@pytest.mark.parametrize("layer", ["sim_node", "chute_mapper.mapping", "chute_mapper.bag"])
def test_the_ros_free_layers_load_neither_rclpy_nor_torch(layer):
    folder = ROOT.joinpath(*layer.split("."))
    skip = {"node", "node_runtime"}  # sim_node's ROS adapter and its runtime
    modules = sorted(f"{layer}.{p.stem}" for p in folder.glob("*.py") if p.stem not in skip | {"__init__"})
    code = (
        f"import importlib, sys\nfor m in {modules!r}: importlib.import_module(m)\n"
        "print(sorted(m for m in ('rclpy', 'torch') if m in sys.modules))\n"
    )
    out = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr[-2000:]
    assert out.stdout.strip() == "[]", f"importing {layer} loaded {out.stdout.strip()}"
