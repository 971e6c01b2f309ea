"""Issue 13, "Bad inputs": every bad input, given as a user gives it (a command line of ``chute-mapper``, of a
launcher or of a node executable, run as a subprocess), ends at once with a non-zero status and ONE line on stderr
that names the problem (the file, field or value): no traceback, and every file it was given is left as it was,
nothing half-written in its place. Then ``--help`` of each node, and the warning ``evaluate`` gives for a model
trained on another scenario digest (as the mapper does).

Each case is a row of ``CASES``: an id, the command line (``{name}`` stands for a path built by ``inputs``), and a
regex the one stderr line must match. Nodes run with ``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST`` and a random
``ROS_DOMAIN_ID`` in 1-101; one that starts instead of refusing is killed by the timeout (and the case fails).
"""

from __future__ import annotations

import hashlib
import os
import random
import re
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PY = sys.executable
CLI = [PY, "-m", "chute_mapper.cli"]
SIM = [PY, "-m", "sim_node.node"]
MAPPER = [PY, "-m", "chute_mapper.ros.mapper_node"]
RECORDER = [PY, "-m", "chute_mapper.ros.recorder_node"]
LAUNCH = [PY, str(ROOT / "launch_scripts" / "sim_and_mapper.py")]
REPLAY = [PY, str(ROOT / "launch_scripts" / "replay.py")]
TIMEOUT_S = 60  # a refusal takes a few seconds (imports); a node that starts instead is killed here
SIMPLIFIED_MODEL = ROOT / "chute_mapper" / "models" / "simplified"
DEMO_BAG = ROOT / "bags" / "demo"

pytestmark = pytest.mark.slow  # about 40 processes, each importing torch or rclpy

# id, command line, the one stderr line (regex; {name} is the path, escaped), paths that must not exist afterwards
CASES = [
    # ---- chute-mapper
    ("simulate --seed -1", CLI + ["simulate", "--seed", "-1"], r"^chute-mapper simulate: error: argument --seed: "
     r"must be >= 0, got -1 \(see chute-mapper simulate --help\)$", []),
    ("scenario with a key twice", CLI + ["simulate", "--scenario", "{dup_scenario}"],
     r"^chute-mapper: error: {dup_scenario}: not valid YAML at line 9, column 3: key 'n_chutes' is given twice "
     r"\(first on line 8\)", []),
    ("scenario n_chutes: true", CLI + ["simulate", "--scenario", "{bool_scenario}"],
     r"^chute-mapper: error: {bool_scenario}: field 'floor.n_chutes' should be int, got True$", []),
    ("scenario not YAML", CLI + ["simulate", "--scenario", "{bad_yaml}"],
     r"^chute-mapper: error: {bad_yaml}: not valid YAML at line \d+, column \d+: ", []),
    ("evaluate --model NaN weights", CLI + ["evaluate", "--scenario", "simplified", "--model", "{nan_model}"],
     r"^chute-mapper: error: {nan_model}/weights.safetensors: tensor '[\w.]+' has 1 non-finite value\(s\) "
     r"\(first: nan\)", []),
    ("evaluate --model inf weights", CLI + ["evaluate", "--scenario", "simplified", "--model", "{inf_model}"],
     r"^chute-mapper: error: {inf_model}/weights.safetensors: tensor '[\w.]+' has 1 non-finite value\(s\) "
     r"\(first: inf\)", []),
    ("evaluate --out FILE", CLI + ["evaluate", "--policy", "reactive", "--out", "{taken}"],
     r"^chute-mapper evaluate: error: argument --out: {taken} exists and is not a directory \(see ", []),
    ("evaluate --out under a FILE", CLI + ["evaluate", "--policy", "reactive", "--out", "{taken}/sub"],
     r"^chute-mapper evaluate: error: argument --out: {taken} is a file, not a folder", []),
    ("evaluate --seeds 0,-1", CLI + ["evaluate", "--policy", "reactive", "--seeds", "0,-1"],
     r"^chute-mapper evaluate: error: argument --seeds: must be >= 0, got -1", []),
    ("train --from-bags bad chunk", CLI + ["train", "--algo", "marl", "--from-bags", "{bad_bag}", "--out", "{new}/m"],
     r"^chute-mapper: error: {bad_bag}: no usable recorded day \({bad_bag}: cannot read its messages .*bag recover",
     ["{new}/m"]),
    ("train --out FILE", CLI + ["train", "--algo", "marl", "--out", "{taken}"],
     r"^chute-mapper train: error: argument --out: {taken} exists and is not a directory", []),
    ("train --summary-days -1", CLI + ["train", "--algo", "marl", "--summary-days", "-1", "--out", "{new}/m"],
     r"^chute-mapper train: error: argument --summary-days: must be >= 0, got -1", ["{new}/m"]),
    ("train --seed -1", CLI + ["train", "--algo", "marl", "--seed", "-1", "--out", "{new}/m"],
     r"^chute-mapper train: error: argument --seed: must be >= 0, got -1", ["{new}/m"]),
    ("history --pick -3", CLI + ["history", "--pick", "-3"],
     r"^chute-mapper history: error: argument --pick: must be >= 0, got -3", []),
    ("bag echo --width -5", CLI + ["bag", "echo", "{demo}", "--topic", "/floor/state", "--width", "-5"],
     r"^chute-mapper: error: --width must be >= 1, got -5$", []),
    ("bag recover --out FILE", CLI + ["bag", "recover", "{demo}", "--out", "{taken}"],
     r"^chute-mapper: error: .*{taken} exists and is not a directory", []),
    # ---- the launchers
    ("launcher --days -1", LAUNCH + ["--days", "-1", "--run-dir", "{new}/run"],
     r"^sim_and_mapper.py: error: argument --days: must be >= 0, got -1", ["{new}/run"]),
    ("launcher --days 0", LAUNCH + ["--days", "0", "--run-dir", "{new}/run"],
     r"^sim_and_mapper.py: error: argument --days: must be >= 1 \(0 runs one day per --history-dates", ["{new}/run"]),
    ("launcher --step-period 0", LAUNCH + ["--mode", "realtime", "--step-period", "0", "--run-dir", "{new}/run"],
     r"^sim_and_mapper.py: error: argument --step-period: must be > 0, got 0", ["{new}/run"]),
    ("launcher --assignment-timeout -1", LAUNCH + ["--assignment-timeout", "-1", "--run-dir", "{new}/run"],
     r"^sim_and_mapper.py: error: argument --assignment-timeout: must be > 0, got -1", ["{new}/run"]),
    ("replay --timeout -1", REPLAY + ["{demo}", "--open-loop", "--timeout", "-1", "--run-dir", "{new}/run"],
     r"^replay.py: error: argument --timeout: must be > 0, got -1", ["{new}/run"]),
    # ---- sim_node
    ("sim_node seed:=-1", SIM + ["--ros-args", "-p", "seed:=-1"], r"^sim_node: error: parameter seed = -1: "
     r"must be >= 0$", []),
    ("sim_node group:=0", SIM + ["--ros-args", "-p", "group:=0"], r"^sim_node: error: parameter group = 0: "
     r"must be >= 1$", []),
    ("sim_node group:=99", SIM + ["--ros-args", "-p", "group:=99"], r"^sim_node: error: group 99 does not exist in "
     r"scenario 'large_scale' \(groups are 1..21\)$", []),
    ("sim_node group:=abc", SIM + ["--ros-args", "-p", "group:=abc"], r"^sim_node: error: parameter group: .*'abc' "
     r"of type 'STRING', expecting type 'INTEGER'", []),
    ("sim_node days:=-1", SIM + ["--ros-args", "-p", "days:=-1"], r"^sim_node: error: parameter days = -1: "
     r"must be >= 0$", []),
    ("sim_node assignment_timeout_s:=-1.0", SIM + ["--ros-args", "-p", "assignment_timeout_s:=-1.0"],
     r"^sim_node: error: parameter assignment_timeout_s = -1.0: must be > 0$", []),
    ("sim_node wait_for_mapper_s:=-1.0", SIM + ["--ros-args", "-p", "wait_for_mapper_s:=-1.0"],
     r"^sim_node: error: parameter wait_for_mapper_s = -1.0: must be >= 0$", []),
    ("sim_node wait_for_subscribers_s:=-2.0", SIM + ["--ros-args", "-p", "wait_for_subscribers_s:=-2.0"],
     r"^sim_node: error: parameter wait_for_subscribers_s = -2.0: must be >= 0$", []),
    ("sim_node step_period_s:=0.0", SIM + ["--ros-args", "-p", "step_period_s:=0.0"],
     r"^sim_node: error: parameter step_period_s = 0.0: must be > 0$", []),
    ("sim_node scenario with a key twice", SIM + ["--ros-args", "-p", "scenario:={dup_scenario}"],
     r"^sim_node: error: {dup_scenario}: not valid YAML at line 9, column 3: key 'n_chutes' is given twice", []),
    ("sim_node missing --params-file", SIM + ["--ros-args", "--params-file", "{new}/missing.yaml"],
     r"^sim_node: error: --params-file {new}/missing.yaml: cannot read \(No such file or directory\)$", []),
    ("sim_node --params-file not YAML", SIM + ["--ros-args", "--params-file", "{bad_yaml}"],
     r"^sim_node: error: --params-file {bad_yaml}: not valid YAML at line \d+, column \d+: ", []),
    ("sim_node --params-file with a key twice", SIM + ["--ros-args", "--params-file", "{dup_params}"],
     r"^sim_node: error: --params-file {dup_params}: not valid YAML at line 4, column 5: key 'seed' is given "
     r"twice \(first on line 3\)", []),
    ("sim_node --params-file not a mapping", SIM + ["--ros-args", "--params-file", "{list_params}"],
     r"^sim_node: error: --params-file {list_params}: expected a mapping of node names", []),
    ("sim_node --params-file rcl refuses", SIM + ["--ros-args", "--params-file", "{rcl_bad_params}"],
     r"^sim_node: error: .*params file.*{rcl_bad_params}", []),
    ("sim_node malformed -p", SIM + ["--ros-args", "-p", "seed"],
     r"^sim_node: error: Couldn't parse parameter override rule: '-p seed'", []),
    ("sim_node argument outside --ros-args", SIM + ["--seed", "5"],
     r"^sim_node: error: unrecognized argument\(s\) --seed 5: parameters are given as --ros-args -p", []),
    # ---- mapper_node
    ("mapper_node torch_threads:=0", MAPPER + ["--ros-args", "-p", "torch_threads:=0"],
     r"^mapper_node: error: parameter torch_threads = 0: must be >= 1$", []),
    ("mapper_node model:=missing", MAPPER + ["--ros-args", "-p", "model:={new}/nomodel"],
     r"^mapper_node: error: parameter model = '{new}/nomodel': must be default", []),
    # ---- recorder
    ("recorder output:=/proc/x", RECORDER + ["--ros-args", "-p", "output:=/proc/x"],
     r"^recorder: error: /proc/x: cannot create the bag \(No such file or directory\)$", []),
    ("recorder output:=FILE", RECORDER + ["--ros-args", "-p", "output:={taken}"],
     r"^recorder: error: parameter output = '{taken}': {taken} exists and is not a directory$", []),
    ("recorder flush_period_s:=-1.0", RECORDER + ["--ros-args", "-p", "flush_period_s:=-1.0", "-p",
                                                  "output:={new}/torn"],
     r"^recorder: error: parameter flush_period_s = -1.0: must be >= 0.1$", ["{new}/torn"]),
    ("recorder flush_period_s:=0.0", RECORDER + ["--ros-args", "-p", "flush_period_s:=0.0", "-p",
                                                 "output:={new}/busy"],
     r"^recorder: error: parameter flush_period_s = 0.0: must be >= 0.1$", ["{new}/busy"]),
]

SCENARIO = (ROOT / "sim_node" / "scenarios" / "simplified.yaml").read_text()


def _flip_a_chunk(bag: Path) -> None:
    """64 bytes flipped in the middle chunk of the bag's MCAP file (as test_bag_tools does)."""
    from test_bag_tools import _chunks, _flip

    f = next(bag.glob("*.mcap"))
    start, end, _ = _chunks(f)[len(_chunks(f)) // 2]
    _flip(f, start + (end - start) // 2)


def _model_with(path: Path, value: float) -> None:
    """The shipped simplified model, with one weight set to ``value``."""
    from safetensors.torch import load_file, save_file

    shutil.copytree(SIMPLIFIED_MODEL, path)
    tensors = load_file(str(path / "weights.safetensors"))
    name = next(k for k, t in tensors.items() if t.is_floating_point())
    tensors[name].view(-1)[0] = value
    save_file(tensors, str(path / "weights.safetensors"))


@pytest.fixture(scope="module")
def inputs(tmp_path_factory) -> dict[str, Path]:
    """The files the cases are given (under given/, which no case may change) and new/, where nothing may appear."""
    given, new = tmp_path_factory.mktemp("given"), tmp_path_factory.mktemp("new")
    assert "n_chutes: 10\n" in SCENARIO and SCENARIO.splitlines()[7] == "  n_chutes: 10"  # line 8
    paths = {"given": given, "new": new, "demo": DEMO_BAG, "taken": given / "taken.txt",
             "dup_scenario": given / "dup_scenario.yaml", "bool_scenario": given / "bool_scenario.yaml",
             "bad_yaml": given / "bad.yaml", "dup_params": given / "dup_params.yaml",
             "list_params": given / "list_params.yaml", "rcl_bad_params": given / "rcl_bad_params.yaml",
             "nan_model": given / "nan_model", "inf_model": given / "inf_model", "bad_bag": given / "bad_bag"}
    paths["taken"].write_text("mine, not to be overwritten\n")
    paths["dup_scenario"].write_text(SCENARIO.replace("n_chutes: 10\n", "n_chutes: 10\n  n_chutes: 12\n"))
    paths["bool_scenario"].write_text(SCENARIO.replace("n_chutes: 10\n", "n_chutes: true\n"))
    paths["bad_yaml"].write_text("floor: [n_chutes: 10\nname: x\n")
    paths["dup_params"].write_text("sim_node:\n  ros__parameters:\n    seed: 1\n    seed: 2\n")
    paths["list_params"].write_text("- sim_node\n- seed: 1\n")
    paths["rcl_bad_params"].write_text("sim_node:\n  seed: 1\n")  # no ros__parameters level
    _model_with(paths["nan_model"], float("nan"))
    _model_with(paths["inf_model"], float("inf"))
    shutil.copytree(DEMO_BAG, paths["bad_bag"])
    _flip_a_chunk(paths["bad_bag"])
    return paths


def _fingerprint(folder: Path) -> dict[str, str]:
    return {str(p.relative_to(folder)): hashlib.sha256(p.read_bytes()).hexdigest() if p.is_file() else "dir"
            for p in sorted(folder.rglob("*"))}


def _env(tmp: Path) -> dict[str, str]:
    """conftest's environment (its DDS profile included), a domain of the case's own, logs in its folder."""
    env = dict(os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST",
               ROS_DOMAIN_ID=str(random.SystemRandom().randint(1, 101)), ROS_LOG_DIR=str(tmp / "ros_log"),
               PYTHONPATH=os.pathsep.join(filter(None, [str(ROOT), str(ROOT / "test"), os.environ.get("PYTHONPATH")])))
    env.pop("_ROS_WHEELS_BOOTSTRAP_COMPLETE", None)  # as launch_scripts/processes.py: a child bootstraps its own
    return env


def _run(argv: list[str], tmp: Path) -> subprocess.CompletedProcess:
    """``argv`` in an empty working directory ``tmp/cwd`` (a node's default output would land there)."""
    cwd = tmp / "cwd"
    cwd.mkdir()
    try:
        return subprocess.run(argv, cwd=cwd, env=_env(tmp), capture_output=True, text=True, timeout=TIMEOUT_S)
    except subprocess.TimeoutExpired as exc:
        pytest.fail(f"still running after {TIMEOUT_S} s: it started instead of refusing; stderr: {exc.stderr!r}")


@pytest.mark.parametrize("argv, pattern, absent", [c[1:] for c in CASES], ids=[c[0] for c in CASES])
def test_a_bad_input_is_one_line_naming_it_and_nothing_is_clobbered(inputs, tmp_path, argv, pattern, absent):
    names = {k: str(v) for k, v in inputs.items()}
    argv = [a.format(**names) for a in argv]
    before = _fingerprint(inputs["given"])
    r = _run(argv, tmp_path)
    assert r.returncode != 0, f"accepted: {argv}\n{r.stdout[-2000:]}\n{r.stderr[-2000:]}"
    assert "Traceback" not in r.stderr, r.stderr
    lines = [ln for ln in r.stderr.splitlines() if ln.strip()]
    assert len(lines) == 1, f"not one line on stderr: {r.stderr!r}"
    assert re.search(pattern.format(**{k: re.escape(v) for k, v in names.items()}), lines[0]), lines[0]
    assert _fingerprint(inputs["given"]) == before, "an input file was changed"
    for path in absent:
        assert not Path(path.format(**names)).exists(), f"{path.format(**names)} was created"
    assert not any((tmp_path / "cwd").iterdir()), f"left in the working directory: {list((tmp_path / 'cwd').iterdir())}"


@pytest.mark.parametrize("node, module", [("sim_node", SIM), ("mapper_node", MAPPER), ("recorder", RECORDER)])
def test_help_of_a_node_lists_its_parameters_and_starts_nothing(tmp_path, node, module):
    from chute_mapper.ros.params import MAPPER_PARAMS, RECORDER_PARAMS
    from sim_node.params import SIM_PARAMS

    specs = {"sim_node": SIM_PARAMS, "mapper_node": MAPPER_PARAMS, "recorder": RECORDER_PARAMS}[node]
    r = _run(module + ["--help"], tmp_path)
    assert r.returncode == 0 and "Traceback" not in r.stderr, r.stderr
    assert r.stdout.startswith(f"usage: {node} ") and "READY" not in r.stdout
    text = " ".join(r.stdout.split())
    for name, spec in specs.items():
        assert f"{name} (" in text and f"default {spec.default!r}" in text, name
        assert " ".join(spec.description.split()) in text, name
    assert not any((tmp_path / "cwd").iterdir()), "the node started (the recorder: it made a bag)"


def test_evaluate_warns_of_a_model_trained_on_another_scenario_digest(tmp_path):
    """The mapper logs it; the CLI says the same on stderr (and evaluates)."""
    from sim_node.config import load_scenario

    other = tmp_path / "simplified_costly.yaml"
    other.write_text(SCENARIO.replace("chute_cost: 0.0", "chute_cost: 1.5"))
    digest = load_scenario(other).digest()
    r = _run(CLI + ["evaluate", "--scenario", str(other), "--model", str(SIMPLIFIED_MODEL), "--groups", "1",
                    "--days", "1", "--no-progress"], tmp_path)
    assert r.returncode == 0, r.stderr
    want = (f"chute-mapper: warning: model {SIMPLIFIED_MODEL} was trained on scenario 'simplified' digest "
            f"e4b008b5e9bb5393; this floor is 'simplified' digest {digest} (same shape, other parameters)")
    assert want in r.stderr.splitlines(), r.stderr
