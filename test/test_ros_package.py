"""The package in a ROS workspace (issue 12, "A ROS workspace").

colcon sees pytest as the test dependency (else ``colcon test`` runs 0 tests and reports success); the node
executables are found in a workspace's ``<prefix>/lib/chute_mapper`` as well as next to the interpreter;
``share/chute_mapper/`` gets example params files and a launch file that names only installed executables and
declared parameters (checked with ``ast``: ``launch`` is not on PyPI); package.xml declares every dependency that has
a rosdep key and names the rest; and (slow) a throwaway colcon workspace builds the package and ``colcon test`` runs
its tests (``tools/colcon_check.py``).
"""

from __future__ import annotations

import ast
import json
import subprocess
import sys
import time
import xml.etree.ElementTree as ET
from pathlib import Path
from types import SimpleNamespace

import pytest

from chute_mapper.ros.params import MAPPER_PARAMS, RECORDER_PARAMS
from conftest import DOMAIN, ROOT
from ros_helpers import spun_node
from sim_node.config import load_yaml
from sim_node.params import SIM_PARAMS, rejection

TABLES = {"sim_node": SIM_PARAMS, "mapper_node": MAPPER_PARAMS, "recorder": RECORDER_PARAMS}
ROS_OWN = {"use_sim_time"}  # rclpy declares it on every node
LAUNCH = ROOT / "launch" / "sim_and_mapper.launch.py"
PARAMS = ROOT / "params"


# ------------------------------------------------------------------------------------------ setup.py
def _setup_kwargs() -> dict[str, ast.expr]:
    tree = ast.parse((ROOT / "setup.py").read_text())
    call = next(n for n in ast.walk(tree) if isinstance(n, ast.Call) and getattr(n.func, "id", "") == "setup")
    return {k.arg: k.value for k in call.keywords}


def _console_scripts() -> dict[str, str]:
    scripts = ast.literal_eval(_setup_kwargs()["entry_points"])["console_scripts"]
    return dict((s.strip() for s in line.split("=", 1)) for line in scripts)


def test_setup_py_declares_pytest_as_a_test_dependency_for_colcon():
    """colcon test picks pytest only for a package whose tests_require or extras_require['test'] names it."""
    extras = ast.literal_eval(_setup_kwargs()["extras_require"])
    assert "pytest" in extras["test"]
    pinned = {line.split("==")[0].strip().lower() for line in (ROOT / "requirements.txt").read_text().splitlines()
              if "==" in line and not line.startswith("#")}
    assert set(extras["test"]) <= pinned, "each test dependency is pinned in requirements.txt"


# ------------------------------------------------------------------------------------------ finding executables
@pytest.fixture
def places(tmp_path, monkeypatch):
    """A venv's bin (the interpreter's folder), a colcon install prefix registered in the ament index, a PATH."""
    import launch_scripts.processes as processes

    venv_bin, prefix, on_path = tmp_path / "venv" / "bin", tmp_path / "install" / "chute_mapper", tmp_path / "path"
    marker = prefix / "share" / "ament_index" / "resource_index" / "packages" / "chute_mapper"
    for folder in (venv_bin, prefix / "lib" / "chute_mapper", marker.parent, on_path):
        folder.mkdir(parents=True)
    marker.touch()
    monkeypatch.setattr(processes, "BIN", venv_bin)
    monkeypatch.setenv("AMENT_PREFIX_PATH", str(prefix))
    monkeypatch.setenv("PATH", str(on_path))
    return SimpleNamespace(bin=venv_bin, lib=prefix / "lib" / "chute_mapper", path=on_path,
                           find=processes.find_executable, module=processes)


def _exe(folder: Path, name: str = "sim_node", mode: int = 0o755) -> Path:
    path = folder / name
    path.write_text("#!/bin/sh\n")
    path.chmod(mode)
    return path


def test_an_executable_is_looked_for_next_to_the_interpreter_then_in_the_ament_prefix_then_on_path(places):
    for folder in (places.bin, places.lib, places.path):
        _exe(folder)
    assert places.find("sim_node") == places.bin / "sim_node"  # the project's venv first
    (places.bin / "sim_node").unlink()
    _exe(places.bin, mode=0o644)  # a file that cannot be run does not count
    assert places.find("sim_node") == places.lib / "sim_node"  # a colcon workspace's <prefix>/lib/chute_mapper
    (places.lib / "sim_node").unlink()
    assert places.find("sim_node") == places.path / "sim_node"
    (places.path / "sim_node").unlink()
    with pytest.raises(places.module.ExecutableNotFoundError) as exc:
        places.find("sim_node")
    msg = str(exc.value)
    for where in (places.bin / "sim_node", places.lib / "sim_node", places.path):
        assert str(where) in msg, msg
    assert "colcon build" in msg and "make venv" in msg


def test_node_argv_runs_the_workspace_executable(places):
    _exe(places.lib, "mapper_node")
    argv = places.module.node_argv("mapper_node", {"solver": "dp"})
    assert argv == [str(places.lib / "mapper_node"), "--ros-args", "-p", "solver:=dp"]


def test_without_the_package_in_the_ament_index_the_error_says_why(places, monkeypatch):
    monkeypatch.delenv("AMENT_PREFIX_PATH")
    with pytest.raises(FileNotFoundError, match=r"chute_mapper is not in the ament index: .*AMENT_PREFIX_PATH"):
        places.find("recorder")
    other = places.lib.parents[2] / "other"  # a prefix that holds another package only
    (other / "share" / "ament_index" / "resource_index" / "packages").mkdir(parents=True)
    monkeypatch.setenv("AMENT_PREFIX_PATH", str(other))
    with pytest.raises(FileNotFoundError, match=r"not in the ament index: package 'chute_mapper' not found"):
        places.find("recorder")
    monkeypatch.setitem(sys.modules, "ament_index_python.packages", None)  # as where it is not installed
    with pytest.raises(FileNotFoundError, match="ament_index_python is not importable"):
        places.find("recorder")
    _exe(places.path, "recorder")
    assert places.find("recorder") == places.path / "recorder"


# ------------------------------------------------------------------------------------------ params files
def _example(node: str) -> dict:
    data = load_yaml(PARAMS / f"{node}.yaml")  # the project's loader: duplicate keys and bad YAML refused
    assert list(data) == [node], f"params/{node}.yaml is keyed by the node's name ({node}:)"
    assert list(data[node]) == ["ros__parameters"]
    return data[node]["ros__parameters"]


def _kind(v) -> str:
    if isinstance(v, list):
        return "list of " + ",".join(sorted({type(x).__name__ for x in v}))
    return type(v).__name__


@pytest.mark.parametrize("node", TABLES)
def test_the_example_params_file_of_each_node_sets_declared_parameters_to_accepted_values(node):
    table = TABLES[node]
    for name, value in _example(node).items():
        assert name in table or name in ROS_OWN, f"params/{node}.yaml: {name} is not a parameter of {node}"
        if name in table:  # a value of another type than the default's is refused by rclpy at declaration
            assert _kind(value) == _kind(table[name].default), f"{name}: {value!r}"
            assert rejection(table, name, value) is None, rejection(table, name, value)


@pytest.mark.parametrize("node", TABLES)
def test_rclpy_reads_the_example_params_file_with_the_declared_types(node):
    from rclpy.parameter import Parameter, parameter_dict_from_yaml_file

    read = parameter_dict_from_yaml_file(str(PARAMS / f"{node}.yaml"), target_nodes=[node])
    assert set(read) == set(_example(node))
    for name, msg in read.items():
        assert msg.value.type == Parameter.Type.from_parameter_value(TABLES[node][name].default).value, name


def test_the_example_simulator_runs_a_day_and_exits_as_the_launch_file_expects():
    sim = _example("sim_node")
    assert sim["days"] >= 1 and sim["exit_when_done"] is True
    assert "recorder" in sim["wait_for_subscribers"]  # the recorder hears the day from its start


# ------------------------------------------------------------------------------------------ the launch file
def _name(node: ast.expr) -> str:
    return node.id if isinstance(node, ast.Name) else node.attr if isinstance(node, ast.Attribute) else ""


def _calls(tree: ast.AST, name: str) -> list[ast.Call]:
    return [n for n in ast.walk(tree) if isinstance(n, ast.Call) and _name(n.func) == name]


def _value(tree: ast.Module, node: ast.expr):
    """A literal, or a module-level name bound to one (``PACKAGE``)."""
    if isinstance(node, ast.Name):
        for stmt in tree.body:
            if isinstance(stmt, ast.Assign) and any(_name(t) == node.id for t in stmt.targets):
                return ast.literal_eval(stmt.value)
    return ast.literal_eval(node)


def _share_path(call: ast.expr) -> list[str]:
    """``os.path.join(share, "params", "x.yaml")`` -> ["params", "x.yaml"] (``share``: the package's share)."""
    assert isinstance(call, ast.Call) and _name(call.func) == "join", ast.unparse(call)
    assert _name(call.args[0]) == "share", ast.unparse(call)
    return [ast.literal_eval(a) for a in call.args[1:]]


def _argument_defaults(tree: ast.Module) -> dict[str, list[str]]:
    return {ast.literal_eval(c.args[0]): _share_path(k.value) for c in _calls(tree, "DeclareLaunchArgument")
            for k in c.keywords if k.arg == "default_value"}


def _check_parameters(tree: ast.Module, node: str, entries: ast.expr) -> list[str]:
    """The params files (share paths) a Node's parameters use; asserts every inline parameter is declared."""
    files, defaults = [], _argument_defaults(tree)
    assert isinstance(entries, ast.List), ast.unparse(entries)
    for e in entries.elts:
        if isinstance(e, ast.Dict):
            for name, value in ast.literal_eval(e).items():
                assert name in TABLES[node] or name in ROS_OWN, f"{node}: {name} is not declared"
                assert name in ROS_OWN or rejection(TABLES[node], name, value) is None
        else:
            assert isinstance(e, ast.Call) and _name(e.func) == "LaunchConfiguration", ast.unparse(e)
            files.append(defaults[ast.literal_eval(e.args[0])])
    return files


def test_the_launch_file_names_only_installed_executables_and_declared_parameters():
    tree = ast.parse(LAUNCH.read_text())
    assert any(isinstance(f, ast.FunctionDef) and f.name == "generate_launch_description" for f in tree.body)
    scripts, started = _console_scripts(), []
    for call in _calls(tree, "Node"):
        kw = {k.arg: k.value for k in call.keywords}
        exe = _value(tree, kw["executable"])
        assert _value(tree, kw["package"]) == "chute_mapper"
        assert exe in scripts, f"{exe} is not a console script of setup.py"
        assert _value(tree, kw["name"]) == exe, "each node is named after its executable"
        for path in _check_parameters(tree, exe, kw["parameters"]):
            assert path == ["params", f"{exe}.yaml"], path
            _example(exe)  # there, keyed by the node's name (its values: the tests above)
        started.append(exe)
    assert sorted(started) == sorted(TABLES)
    assert _calls(tree, "get_package_share_directory")[0].args[0].id == "PACKAGE"


def test_the_launch_file_keeps_dds_on_loopback_with_the_installed_profile():
    tree = ast.parse(LAUNCH.read_text())
    env = {ast.literal_eval(c.args[0]): c.args[1] for c in _calls(tree, "SetEnvironmentVariable")}
    assert ast.literal_eval(env["ROS_AUTOMATIC_DISCOVERY_RANGE"]) == "LOCALHOST"
    assert ast.literal_eval(env["RMW_IMPLEMENTATION"]) == "rmw_fastrtps_cpp"
    profile = next(n.value for n in ast.walk(tree) if isinstance(n, ast.Assign) and _name(n.targets[0]) == "profile")
    assert _share_path(profile) == ["config", "fastdds_localhost.xml"]
    assert (ROOT / "chute_mapper" / "config" / "fastdds_localhost.xml").is_file()
    for var in ("FASTRTPS_DEFAULT_PROFILES_FILE", "FASTDDS_DEFAULT_PROFILES_FILE"):
        assert _name(env[var]) == "profile", var


# ------------------------------------------------------------------------------------------ package.xml
RUNTIME = ("chute_mapper", "sim_node", "launch_scripts", "launch")  # what runs: the packages, launchers, launch file
IMPORT_KEYS = {  # an import's rosdep key, where it differs from the import's name (ROS packages: the same)
    "numpy": "python3-numpy", "numba": "python3-numba", "yaml": "python3-yaml", "torch": "python3-torch",
    "scipy": "python3-scipy", "matplotlib": "python3-matplotlib", "tqdm": "python3-tqdm",
    "rosbags": "python3-rosbags-pip", "gymnasium": "python3-gymnasium-pip", "hypothesis": "python3-hypothesis",
    "pytest": "python3-pytest",
}
NO_ROSDEP_KEY = {"ortools", "mcap", "safetensors", "pettingzoo", "dacite", "ray"}  # rosdistro has none (2026-08)


def _third_party_imports(*folders: str) -> dict[str, str]:
    """Top-level modules imported by the files under ``folders`` that are neither the standard library nor the
    project's own (its packages, and the helpers the tests and launchers import by bare name): module -> a file."""
    own = {"chute_mapper", "sim_node", "launch_scripts", "__future__"}
    local = {p.stem for d in ("test", "launch_scripts", "bench") for p in (ROOT / d).glob("*.py")}
    found: dict[str, str] = {}
    for folder in folders:
        for path in sorted((ROOT / folder).rglob("*.py")):
            for node in ast.walk(ast.parse(path.read_text())):
                names = [a.name for a in node.names] if isinstance(node, ast.Import) else (
                    [node.module] if isinstance(node, ast.ImportFrom) and node.level == 0 and node.module else [])
                for top in (n.split(".")[0] for n in names):
                    if top not in sys.stdlib_module_names and top not in own | local:
                        found.setdefault(top, str(path.relative_to(ROOT)))
    return found


def _package_xml():
    root = ET.parse(ROOT / "package.xml", ET.XMLParser(target=ET.TreeBuilder(insert_comments=True))).getroot()
    deps = {kind: {e.text.strip() for e in root.iter(kind)} for kind in ("depend", "exec_depend", "test_depend")}
    comments = " ".join(" ".join(e.text.split()) for e in root.iter() if e.tag is ET.Comment)
    return deps, comments


def test_every_runtime_import_is_a_package_xml_dependency_or_named_as_having_no_rosdep_key():
    deps, comments = _package_xml()
    run = deps["depend"] | deps["exec_depend"]
    missing = [f"{m} ({where}): no <exec_depend>{IMPORT_KEYS.get(m, m)}</exec_depend>"
               for m, where in _third_party_imports(*RUNTIME).items()
               if IMPORT_KEYS.get(m, m) not in run and m not in NO_ROSDEP_KEY]
    assert not missing, missing
    missing = [f"{m} ({where}): no <test_depend>{IMPORT_KEYS.get(m, m)}</test_depend>"
               for m, where in _third_party_imports("test").items()
               if IMPORT_KEYS.get(m, m) not in run | deps["test_depend"] and m not in NO_ROSDEP_KEY]
    assert not missing, missing
    requirements = (ROOT / "requirements.txt").read_text()
    for m in NO_ROSDEP_KEY:
        assert f" {m} (" in comments, f"package.xml's comment does not name {m} as having no rosdep key"
        assert f"\n{m}==" in requirements, f"{m} is not pinned in requirements.txt"
        assert m not in run | deps["test_depend"]


def test_package_xml_declares_the_test_tools_and_the_launch_packages():
    deps, _ = _package_xml()
    assert {"python3-pytest", "python3-pytest-timeout", "python3-hypothesis"} <= deps["test_depend"]
    assert {"launch", "launch_ros", "ament_index_python"} <= deps["exec_depend"]


# ------------------------------------------------------------------------------------------ real nodes (ROS)
@pytest.fixture
def ros_client():
    with spun_node("test_ros_package") as node:
        yield node


def _get_parameters(node, target: str, names: list[str]) -> list:
    from rcl_interfaces.srv import GetParameters
    from rclpy.parameter import parameter_value_to_python

    client = node.create_client(GetParameters, f"/{target}/get_parameters")
    try:
        assert client.wait_for_service(timeout_sec=30), f"no /{target}/get_parameters"
        fut = client.call_async(GetParameters.Request(names=names))
        end = time.monotonic() + 30
        while not fut.done() and time.monotonic() < end:
            time.sleep(0.02)
        return [parameter_value_to_python(v) for v in fut.result().values]
    finally:
        node.destroy_client(client)


@pytest.mark.ros
def test_the_example_params_files_apply_in_the_real_nodes(ros_client, tmp_path):
    """Each node, started as the launch file starts it (its executable, its example params file), holds the file's
    values (the sim told to run no day, the recorder to write in tmp_path, by -p after the file)."""
    from launch_scripts.processes import NodeProcess, ros_env

    env = ros_env(DOMAIN, tmp_path / "ros_log")
    overrides = {"sim_node": {"days": 0}, "mapper_node": {}, "recorder": {"output": str(tmp_path / "bag")}}
    procs = [NodeProcess.node(n, n, overrides[n], env, tmp_path, params_file=PARAMS / f"{n}.yaml") for n in TABLES]
    try:
        for p in procs:
            p.wait_ready(120)
        for node in TABLES:
            expected = {k: v for k, v in _example(node).items() if k not in overrides[node]}
            assert _get_parameters(ros_client, node, list(expected)) == list(expected.values()), node
    finally:
        for p in procs:
            p.stop()


# ------------------------------------------------------------------------------------------ colcon (slow)
@pytest.mark.slow
@pytest.mark.timeout(1800)
def test_colcon_builds_the_package_and_colcon_test_runs_its_tests():
    """tools/colcon_check.py: a throwaway venv (the project's pins + colcon), a workspace, colcon build and
    colcon test over a small selection (the tests above, the packaging and layer tests, the console script)."""
    r = subprocess.run([sys.executable, str(ROOT / "tools" / "colcon_check.py"), "--json"], capture_output=True,
                       text=True, timeout=1700)
    assert r.stdout.strip(), r.stderr[-4000:]
    out = json.loads(r.stdout.strip().splitlines()[-1])
    assert out["packages_built"] == ["chute_mapper"], out
    assert out["tests"] > 0 and out["failures"] == 0 and out["errors"] == 0, (out, r.stderr[-4000:])
    assert r.returncode == 0 and out["ok"], (out, r.stderr[-4000:])
