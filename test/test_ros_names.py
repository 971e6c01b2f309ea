"""Process-level (issue 12, "Names and parameters"): real nodes over DDS on this run's own domain. Nodes are named
after their executables and read params files keyed so; parameters refuse bad values at run time with a reason;
two namespaced floors share one domain without crosstalk; a recorder the sim waits for hears the whole day; the
launcher shows the nodes' warnings on its console."""

from __future__ import annotations

import os
import subprocess
import sys
import time

import pytest
import yaml

from conftest import DOMAIN, ROOT
from launch_scripts.processes import NodeProcess, ros_env
from ros_helpers import spun_node, wait_until
from sim_node import topics as T
from sim_node.node_runtime import subscription

pytestmark = pytest.mark.ros

LAUNCHER = ROOT / "launch_scripts" / "sim_and_mapper.py"


@pytest.fixture(scope="module")
def ros():
    """An rclpy node of the test process, spun in a background thread."""
    with spun_node("test_names") as node:
        yield node




def _params_file(tmp_path, node: str, params: dict):
    path = tmp_path / f"{node}.yaml"
    path.write_text(yaml.safe_dump({node: {"ros__parameters": params}}))
    return path


def _call(ros, srv_type, service: str, request):
    client = ros.create_client(srv_type, service)
    try:
        assert client.wait_for_service(timeout_sec=30), f"no service {service}"
        fut = client.call_async(request)
        wait_until(fut.done, 30, service)
        return fut.result()
    finally:
        ros.destroy_client(client)


def _get(ros, node: str, *names):
    from rcl_interfaces.srv import GetParameters
    from rclpy.parameter import parameter_value_to_python

    res = _call(ros, GetParameters, f"/{node}/get_parameters", GetParameters.Request(names=list(names)))
    return [parameter_value_to_python(v) for v in res.values]


def _set(ros, node: str, name: str, value):
    from rcl_interfaces.srv import SetParameters
    from rclpy.parameter import Parameter

    req = SetParameters.Request(parameters=[Parameter(name, value=value).to_parameter_msg()])
    (result,) = _call(ros, SetParameters, f"/{node}/set_parameters", req).results
    return result.successful, result.reason


def test_nodes_are_named_after_their_executables_and_refuse_bad_parameters_with_a_reason(ros, tmp_path):
    from rcl_interfaces.srv import DescribeParameters

    env = ros_env(DOMAIN, tmp_path / "ros_log")
    files = {
        "sim_node": {"scenario": "simplified", "wait_for_mapper_s": 3.5},
        "mapper_node": {"solver": "ortools"},
        "recorder": {"output": str(tmp_path / "bag"), "flush_period_s": 0.5},
    }
    procs = [NodeProcess.node(exe, exe, None, env, tmp_path, params_file=_params_file(tmp_path, exe, params))
             for exe, params in files.items()]
    try:
        for p in procs:
            p.wait_ready(90)
        wait_until(lambda: set(files) <= set(ros.get_node_names()), 30, "the three nodes on the graph")
        # each params file was keyed by the executable's name, and it applied
        assert _get(ros, "sim_node", "scenario", "wait_for_mapper_s") == ["simplified", 3.5]
        assert _get(ros, "mapper_node", "solver") == ["ortools"]
        assert _get(ros, "recorder", "flush_period_s") == [0.5]
        # only start-up counts: refused, with the reason
        ok, why = _set(ros, "mapper_node", "solver", "simplex")
        assert not ok and "read-only" in why and "solver" in why
        ok, why = _set(ros, "mapper_node", "model", "/nonexistent")
        assert not ok and "read-only" in why and "model" in why
        # writable, but the value is bad: refused, with the reason naming the parameter and the value
        assert _set(ros, "mapper_node", "torch_threads", 0) == (False, "parameter torch_threads = 0: must be >= 1")
        assert _set(ros, "sim_node", "wait_for_mapper_s", -1.0) == (
            False, "parameter wait_for_mapper_s = -1.0: must be >= 0")
        assert _set(ros, "mapper_node", "torch_threads", 2) == (True, "")
        assert _get(ros, "mapper_node", "torch_threads", "solver") == [2, "ortools"]
        res = _call(ros, DescribeParameters, "/mapper_node/describe_parameters",
                    DescribeParameters.Request(names=["solver", "torch_threads"]))
        assert [(d.read_only, bool(d.description)) for d in res.descriptors] == [(True, True), (False, True)]
    finally:
        codes = [p.stop() for p in procs]
    assert codes == [0, 0, 0], [p.tail() for p in procs]


def test_a_bad_start_up_parameter_is_one_line_naming_it_and_exit_status_2(tmp_path):
    env = ros_env(DOMAIN, tmp_path / "ros_log")
    cases = [("mapper_node", {"solver": "simplex"}, "mapper_node: error: parameter solver = 'simplex': must be one of"),
             ("sim_node", {"assignment_timeout_s": -2.0}, "sim_node: error: parameter assignment_timeout_s = -2.0"),
             ("recorder", {"topics": ["floor/nope"]}, "recorder: error: parameter topics = ['floor/nope']")]
    procs = [NodeProcess.node(f"{exe}_bad", exe, params, env, tmp_path) for exe, params, _ in cases]
    for p, (_, _, line) in zip(procs, cases):
        p.proc.wait(90)
        assert p.stop() == 2 and line in p.output() and "Traceback" not in p.output(), p.output()


def _in_process_day(scenario, group: int, seed: int) -> dict:
    from chute_mapper.learning.learned_policy import VDNPolicy
    from chute_mapper.learning.model_io import resolve_model
    from chute_mapper.mapping.runner import run_day

    pol = VDNPolicy.load(resolve_model("default", scenario.name), scenario.config.floor)
    return run_day(scenario.floor(), pol, group=group - 1, seed=seed, day=0).to_dict()


def test_two_namespaced_floors_share_one_domain_without_crosstalk(ros, tmp_path, simplified):
    env = ros_env(DOMAIN, tmp_path / "ros_log")
    sites = {"/site1": (2, 11), "/site2": (8, 12)}  # namespace -> (group, seed): days that differ
    metrics = {ns: [] for ns in sites}
    root_states = []
    subs = [subscription(ros, T.DAY_METRICS, metrics[ns].append, namespace=ns) for ns in sites]
    subs.append(subscription(ros, T.FLOOR_STATE, root_states.append))  # the default namespace: nobody publishes
    procs = []
    for ns, (group, seed) in sites.items():
        sim = {"scenario": "simplified", "group": group, "seed": seed, "days": 1, "wait_for_mapper_s": 90.0}
        procs.append(NodeProcess.node(f"sim{ns[-1]}", "sim_node", sim, env, tmp_path, namespace=ns))
        procs.append(NodeProcess.node(f"mapper{ns[-1]}", "mapper_node", {"model": "default"}, env, tmp_path,
                                      namespace=ns))
    try:
        wait_until(lambda: all(metrics.values()), 150, "both floors to finish their day")
        topics = {name for name, _ in ros.get_topic_names_and_types()}
    finally:
        codes = [p.stop() for p in procs]
        for s in subs:
            ros.destroy_subscription(s)
    assert codes == [0, 0, 0, 0], [p.tail() for p in procs]
    days = {ns: T.parse_day_metrics(m[0]) for ns, m in metrics.items()}
    for ns, (group, seed) in sites.items():
        m = days[ns]
        print(f"{ns}: group {m['group']} seed {m['seed']} arrived {m['arrived']} throughput {m['throughput']} "
              f"recirculation {m['recirculation_rate']:.4f} fallback {m['fallback_steps']} "
              f"stale {m['stale_assignments']} duplicate {m['duplicate_assignments']}")
        assert (m["group"], m["seed"]) == (group, seed)
        # each sim heard only its own mapper: every step answered once, nothing stale or duplicated
        assert m["fallback_steps"] == m["missing_assignments"] == 0
        assert m["stale_assignments"] == m["duplicate_assignments"] == m["malformed_assignments"] == 0
        for k, v in _in_process_day(simplified, group, seed).items():
            assert m[k] == pytest.approx(v), (ns, k)
    assert days["/site1"]["throughput"] != days["/site2"]["throughput"]  # two different days, each its own
    for ns in sites:
        assert {T.resolve(t, ns) for t in (T.FLOOR_STATE, T.ASSIGNMENT, T.FLOOR_INFO, T.MAPPER_INFO)} <= topics
    assert "/clock" in topics and not root_states
    assert not {T.FLOOR_INFO, T.FLOOR_OUTCOME, T.ASSIGNMENT, T.MAPPER_INFO} & topics, sorted(topics)


def test_a_recorder_the_sim_waits_for_hears_the_day_from_its_first_message(tmp_path):
    from chute_mapper.bag.bagfile import info

    env = ros_env(DOMAIN, tmp_path / "ros_log")
    bag = tmp_path / "bag"
    sim = NodeProcess.node("sim", "sim_node", {
        "scenario": "simplified", "days": 1, "exit_when_done": True, "wait_for_mapper_s": 90.0,
        "wait_for_subscribers": ["recorder"], "wait_for_subscribers_s": 90.0}, env, tmp_path)
    mapper = NodeProcess.node("mapper", "mapper_node", {"model": "default"}, env, tmp_path)
    rec = None
    try:
        mapper.wait_ready(90)
        time.sleep(3.0)  # a lockstep day of the simplified floor takes well under a second: it would be over
        assert sim.returncode is None, sim.tail()
        rec = NodeProcess.node("recorder", "recorder", {"output": str(bag)}, env, tmp_path)
        sim.proc.wait(90)
        time.sleep(1.5)  # the mapper's latched mapper/info reaches a late joiner some time after the match
    finally:
        codes = [p.stop() for p in (sim, mapper, rec) if p is not None]
    assert codes == [0, 0, 0], sim.tail()
    assert "without every declared subscriber" not in sim.output()
    counts = {t.name: t.count for t in info(bag).topics}
    steps = 10
    # every message of the day, under the default namespace's names that bags have always had
    assert counts == {"/clock": steps + 1, "/floor/info": 1, "/floor/state": steps, "/floor/induction": steps,
                      "/floor/outcome": steps, "/floor/day_metrics": 1, "/chute_assignment": steps,
                      "/mapper/latency": steps, "/mapper/info": 1, "/mapper/shift": steps, "/mapper/day_report": 1}


def test_the_launcher_shows_node_warnings_on_its_console(tmp_path):
    cmd = [sys.executable, str(LAUNCHER), "--scenario", "simplified", "--no-mapper", "--no-record", "--mode",
           "realtime", "--step-period", "0.05", "--days", "1", "--run-dir", str(tmp_path), "--domain", str(DOMAIN)]
    r = subprocess.run(cmd, capture_output=True, text=True, timeout=180, env=dict(os.environ))
    assert r.returncode == 0, r.stdout + r.stderr
    relayed = [line for line in r.stderr.splitlines() if line.startswith("[sim_node] [WARN]")]
    assert len(relayed) == 10 and all("applying the fallback" in line for line in relayed), r.stderr
