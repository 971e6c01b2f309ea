"""Process-level tests: real sim, mapper and recorder processes talking over DDS on this run's own domain."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import threading
import time

import numpy as np
import pytest

from conftest import DOMAIN, ROOT
from launch_scripts.processes import NodeProcess, ros_env
from ros_helpers import spun_node, wait_until
from sim_node.node_runtime import publisher, subscription

pytestmark = pytest.mark.ros  # every test here starts real node processes talking over DDS

PY = sys.executable
LAUNCHER = ROOT / "launch_scripts" / "sim_and_mapper.py"
REPLAY = ROOT / "launch_scripts" / "replay.py"


@pytest.fixture(scope="module")
def ros():
    """An rclpy node of the test process, spun in a background thread."""
    with spun_node("test_listener") as node:
        yield node




def _day_client(ros, ready, what):
    """A client of the sim's start_day service, once the service is up and ``ready()`` holds."""
    from std_srvs.srv import Trigger

    from sim_node import topics as T

    client = ros.create_client(Trigger, T.START_DAY_SERVICE)
    assert client.wait_for_service(timeout_sec=30)
    wait_until(ready, 30, what)
    return client


def _start_day(client, what="start_day"):
    from std_srvs.srv import Trigger

    fut = client.call_async(Trigger.Request())
    wait_until(fut.done, 30, what)
    return fut.result()


@pytest.fixture(scope="module")
def lockstep_run(tmp_path_factory):
    """One large-scale lockstep day with the shipped model, recorded: the launcher as a user runs it."""
    run_dir = tmp_path_factory.mktemp("lockstep")
    cmd = [PY, str(LAUNCHER), "--scenario", "large_scale", "--group", "21", "--days", "1", "--seed", "3",
           "--model", "default", "--run-dir", str(run_dir), "--domain", str(DOMAIN), "--json"]
    r = subprocess.run(cmd, capture_output=True, text=True, timeout=300, env=dict(os.environ))
    assert r.returncode == 0, r.stdout + r.stderr
    out = json.loads(r.stdout[r.stdout.index("{"):])
    return out, run_dir


def test_a_lockstep_day_over_ros_equals_the_in_process_day(lockstep_run, large_scale):
    from chute_mapper.learning.learned_policy import VDNPolicy
    from chute_mapper.learning.model_io import resolve_model
    from chute_mapper.mapping.runner import run_day

    out, _ = lockstep_run
    ros_day = out["days"][0]
    pol = VDNPolicy.load(resolve_model("default", "large_scale"), large_scale.config.floor)
    local = run_day(large_scale.floor(), pol, group=20, seed=3, day=0).to_dict()
    assert ros_day["fallback_steps"] == 0 and ros_day["missing_assignments"] == 0
    for k, v in local.items():
        assert ros_day[k] == pytest.approx(v), k


def test_the_bag_opens_in_rosbags_with_the_published_counts(lockstep_run):
    from rosbags.highlevel import AnyReader

    _, run_dir = lockstep_run
    bag = run_dir / "bag"
    steps = 132
    want = {"/floor/state": steps, "/chute_assignment": steps, "/floor/induction": steps, "/floor/outcome": steps,
            "/mapper/latency": steps, "/clock": steps + 1, "/floor/day_metrics": 1, "/floor/info": 1, "/mapper/info": 1,
            "/mapper/shift": steps, "/mapper/day_report": 1}
    with AnyReader([bag]) as reader:  # an independent reader, decoding from the definitions in the bag
        counts = {c.topic: c.msgcount for c in reader.connections}
        decoded = 0
        for conn, _, raw in reader.messages():
            reader.deserialize(raw, conn.msgtype)
            decoded += 1
    assert counts == want
    assert decoded == sum(want.values())
    meta = (bag / "metadata.yaml").read_text()
    assert "version: 9" in meta and "storage_identifier: mcap" in meta and "type_description_hash: RIHS01_" in meta


def test_the_in_set_day_is_monitored_and_never_handed_to_the_guard(lockstep_run):
    """Group 21, seed 3: an in-set day its monitor does not flag (statistic at most 1.9, threshold 3.57, checked in
    process), so the guarded mapper (its default guard) is the model all day, as the equality test above needs."""
    from chute_mapper.bag.recorded import read_days

    _, run_dir = lockstep_run
    (day,) = read_days(run_dir / "bag")
    r = day.mapper_report
    from chute_mapper.ros.params import MAPPER_PARAMS

    assert day.guard_switches == 0 and r["monitor"] == "on" and r["guard"] == MAPPER_PARAMS["guard"].default
    assert r["flagged_at"] is None and r["guard_decisions"] == 0 and r["complete"] and r["steps_observed"] == 132
    assert sorted(day.shift) == list(range(132))
    assert all(int(t["flagged_since"][0]) == -1 and t["guarded"][0] == 0 for t in day.shift.values())


def test_bag_log_times_are_simulated_time(lockstep_run):
    from chute_mapper.bag import bagfile

    _, run_dir = lockstep_run
    info = bagfile.info(run_dir / "bag")
    assert info.duration_s == pytest.approx(132 * 5 * 60)  # 11 simulated hours
    import datetime as dt

    start = dt.datetime.fromtimestamp(info.start_ns / 1e9, dt.timezone.utc)
    assert (start.hour, start.minute) == (6, 0)


def test_open_loop_replay_reproduces_every_recorded_assignment(lockstep_run):
    _, run_dir = lockstep_run
    r = subprocess.run(
        [
            PY, str(REPLAY), str(run_dir / "bag"), "--open-loop", "--model", "default",
            "--domain", str(DOMAIN), "--json", "--run-dir", str(run_dir / "replay"),
        ],
        capture_output=True, text=True, timeout=300, env=dict(os.environ),
    )
    assert r.returncode == 0, r.stdout + r.stderr
    res = json.loads(r.stdout[r.stdout.index("{"):])
    assert res["compared"] == 132 and res["equal"] == 132 and res["equal_pct"] == 100.0


def test_closed_loop_replay_reruns_the_recorded_induction(lockstep_run):
    _, run_dir = lockstep_run
    r = subprocess.run([PY, str(REPLAY), str(run_dir / "bag"), "--closed-loop", "--policy", "default", "--json"],
                       capture_output=True, text=True, timeout=300, env=dict(os.environ))
    assert r.returncode == 0, r.stdout + r.stderr
    day = json.loads(r.stdout)["days"][0]
    for k in ("throughput", "recirculation_amount", "recirculation_rate", "missed_departure"):
        assert day["replayed"][k] == pytest.approx(day["recorded"][k]), k  # same policy, same induction
    r = subprocess.run([PY, str(REPLAY), str(run_dir / "bag"), "--closed-loop", "--policy", "reactive", "--json"],
                       capture_output=True, text=True, timeout=300, env=dict(os.environ))
    day = json.loads(r.stdout)["days"][0]
    assert day["replayed"]["arrived"] == day["recorded"]["arrived"]  # the counterfactual sees the same packages


def _start(name, exe, params, env, run_dir):
    return NodeProcess.node(name, exe, params, env, run_dir)


def test_killing_the_mapper_mid_day_falls_back_and_a_restarted_mapper_is_used_again(ros, tmp_path):
    from sim_node import topics as T

    env = ros_env(DOMAIN, tmp_path / "ros_log")
    outcomes, metrics = [], []
    s1 = subscription(ros, T.FLOOR_OUTCOME, lambda m: outcomes.append(T.parse_table(m)))
    s2 = subscription(ros, T.DAY_METRICS, lambda m: metrics.append(T.parse_day_metrics(m)))
    sim = _start(
        "sim",
        "sim_node",
        {"scenario": "large_scale", "group": 5, "mode": "realtime", "step_period_s": 0.1, "seed": 1},
        env,
        tmp_path,
    )
    mapper = _start("mapper", "mapper_node", {"model": "default"}, env, tmp_path)
    mapper2 = None
    try:
        sim.wait_ready(60)
        mapper.wait_ready(60)
        client = _day_client(ros, lambda: ros.count_subscribers(T.FLOOR_STATE) >= 1, "the mapper to subscribe")
        assert _start_day(client).success
        wait_until(lambda: len(outcomes) >= 25, 60, "25 steps")
        mapper.kill()  # SIGKILL, mid-day
        killed_at = len(outcomes)
        wait_until(lambda: len(outcomes) >= killed_at + 5, 30, "steps without a mapper")
        mapper2 = _start("mapper2", "mapper_node", {"model": "default"}, env, tmp_path)
        mapper2.wait_ready(60)
        wait_until(lambda: len(metrics) >= 1, 120, "the end of the day")
    finally:
        for p in (sim, mapper, mapper2):
            if p is not None:
                p.stop()
        ros.destroy_subscription(s1)
        ros.destroy_subscription(s2)
    flags = np.array([int(o["fallback"][0]) for o in sorted(outcomes, key=lambda o: int(o["step"][0]))])
    assert len(flags) == 132 and metrics[0]["fallback_steps"] == flags.sum() > 0
    assert flags[:20].sum() == 0  # the first mapper answered
    first_fallback = int(np.argmax(flags))
    resumed = np.flatnonzero(flags[first_fallback:] == 0)
    assert resumed.size > 0, "the restarted mapper was never used"
    assert metrics[0]["missing_assignments"] == flags.sum()


def test_sigkill_of_the_recorder_loses_about_the_last_second_and_recover_repairs_the_bag(ros, tmp_path):
    from rosbags.highlevel import AnyReader

    from chute_mapper.bag.bagfile import BagError, info, recover
    from sim_node import topics as T

    env = ros_env(DOMAIN, tmp_path / "ros_log")
    states, metrics = [], []
    s1 = subscription(ros, T.FLOOR_STATE, lambda m: states.append(time.monotonic()))
    s2 = subscription(ros, T.DAY_METRICS, lambda m: metrics.append(m))
    bag = tmp_path / "bag"
    rec = _start("recorder", "recorder", {"output": str(bag)}, env, tmp_path)
    sim = _start(
        "sim",
        "sim_node",
        {"scenario": "large_scale", "group": 2, "mode": "realtime", "step_period_s": 0.05, "fallback": "reactive"},
        env,
        tmp_path,
    )
    try:
        rec.wait_ready(60)
        sim.wait_ready(60)
        client = _day_client(ros, lambda: ros.count_subscribers(T.FLOOR_STATE) >= 2, "the recorder to subscribe")
        _start_day(client)
        wait_until(lambda: len(states) >= 80, 60, "80 steps")
        rec.kill()  # SIGKILL: no chance to close the bag
        sent_before_kill = len(states)
        wait_until(lambda: len(metrics) >= 1, 60, "the end of the day")
    finally:
        sim.stop()
        rec.stop()
        ros.destroy_subscription(s1)
        ros.destroy_subscription(s2)
    with pytest.raises(BagError, match="metadata.yaml is missing"):
        info(bag)
    rep = recover(bag)
    per_second = 1 / 0.05
    assert rep.per_topic["/floor/state"] >= sent_before_kill - 1.5 * per_second - 2
    assert rep.per_topic["/floor/state"] <= sent_before_kill
    with AnyReader([rep.output]) as reader:
        n = sum(1 for c, _, raw in reader.messages() if reader.deserialize(raw, c.msgtype) is not None)
    assert n == rep.messages and info(rep.output).message_count == rep.messages


def test_ctrl_c_stops_the_launcher_cleanly_and_leaves_a_valid_bag(tmp_path):
    import signal

    from chute_mapper.bag.bagfile import info

    cmd = [PY, str(LAUNCHER), "--scenario", "large_scale", "--mode", "realtime", "--step-period", "0.05",
           "--run-dir", str(tmp_path), "--domain", str(DOMAIN)]
    launcher = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, env=dict(os.environ))
    lines: list[str] = []
    reader = threading.Thread(target=lambda: lines.extend(launcher.stdout), daemon=True)
    reader.start()
    try:
        wait_until(lambda: any(line.startswith("ready:") for line in lines), 120, "the launcher to be ready")
        time.sleep(2.0)  # about 40 of the day's 132 steps
        launcher.send_signal(signal.SIGINT)
        code = launcher.wait(60)
    finally:
        launcher.kill()
    reader.join(5)
    out = "".join(lines)
    assert code == 130, out
    assert "interrupted: stopping every process" in out
    counts = {t.name: t.count for t in info(tmp_path / "bag").topics}  # closed: metadata and summary written
    assert 10 < counts["/floor/state"] < 132 and counts["/floor/info"] == 1
    left = subprocess.run(["pgrep", "-f", str(tmp_path)], capture_output=True, text=True).stdout.split()
    assert left == [], f"processes left running: {left}"


def test_the_launcher_fails_when_a_node_fails(tmp_path):
    cmd = [PY, str(LAUNCHER), "--scenario", "simplified", "--model", str(tmp_path / "no_such_model"), "--no-record",
           "--run-dir", str(tmp_path / "run"), "--domain", str(DOMAIN)]
    r = subprocess.run(cmd, capture_output=True, text=True, timeout=180, env=dict(os.environ))
    assert r.returncode == 1, r.stdout + r.stderr
    # a model path that is not a directory is a bad parameter: status 2 at start-up, relayed by the launcher
    assert "mapper_node exited with status 2" in r.stderr and "no_such_model" in r.stderr
    assert "[mapper_node] mapper_node: error: parameter model = " in r.stderr


def test_the_mapper_refuses_a_model_for_another_floor(tmp_path):
    from chute_mapper.learning.model_io import resolve_model

    env = ros_env(DOMAIN, tmp_path / "ros_log")
    sim = _start("sim", "sim_node", {"scenario": "simplified"}, env, tmp_path)
    mapper = _start("mapper", "mapper_node", {"model": str(resolve_model("default", "large_scale"))}, env, tmp_path)
    try:
        sim.wait_ready(60)
        mapper.proc.wait(60)
    finally:
        sim.stop()
        code = mapper.stop()
    assert code == 3
    out = mapper.output()
    assert "does not fit this floor" in out and "120 agents" in out and "has 20" in out


def test_the_sim_ignores_stale_duplicate_and_infeasible_answers(ros, tmp_path):
    from sim_node import topics as T

    env = ros_env(DOMAIN, tmp_path / "ros_log")
    pub = publisher(ros, T.ASSIGNMENT)
    metrics = []

    def answer(msg):
        table = T.parse_table(msg, T.STATE_FIELDS)
        step, day = T.step_day(table)
        zeros = np.zeros(20, dtype=np.int32)

        def send(s, a):
            pub.publish(T.table_msg(T.ASSIGNMENT_FIELDS, {"step": s, "day": day, "new_chutes": a}, 20))

        if step == 2:
            send(step, np.ones(20, dtype=np.int32))  # 20 new chutes, 10 free: infeasible
        elif step == 3:
            send(step + 5, zeros)  # answers another step: stale, and this step's answer never comes
        elif step == 4:
            send(step, zeros)
            send(step, zeros)  # a duplicate
        else:
            send(step, zeros)

    s1 = subscription(ros, T.FLOOR_STATE, answer)
    s2 = subscription(ros, T.DAY_METRICS, lambda m: metrics.append(T.parse_day_metrics(m)))
    sim = _start(
        "sim",
        "sim_node",
        {"scenario": "simplified", "assignment_timeout_s": 0.5, "fallback": "none"},
        env,
        tmp_path,
    )
    try:
        sim.wait_ready(60)
        # our own endpoints matched to the sim's (not just the graph), as the sim itself waits for a mapper's
        client = _day_client(
            ros, lambda: s1.get_publisher_count() >= 1 and pub.get_subscription_count() >= 1, "the sim to connect"
        )
        _start_day(client)
        wait_until(lambda: len(metrics) >= 1, 60, "the end of the day")
        _start_day(client, "the second start_day")
    finally:
        sim.stop()
        ros.destroy_subscription(s1)
        ros.destroy_subscription(s2)
        ros.destroy_publisher(pub)
    m = metrics[0]
    assert m["infeasible_assignments"] == 1
    assert m["missing_assignments"] == 1
    assert m["duplicate_assignments"] >= 1
    assert m["stale_assignments"] >= 1
    assert m["fallback_steps"] == 2
    assert "fallback" in sim.output() and "infeasible" in sim.output()


def _lean_on_arrivals(model, scenario):
    """Make an untrained induction model's decisions hinge on the arrivals feature (its input weights x 50), and
    check that they do: a day decided with zeros for the arrivals goes differently."""
    import dataclasses

    import torch

    from chute_mapper.learning.learned_policy import VDNPolicy
    from chute_mapper.learning.model_io import read_manifest, save_model
    from sim_node.seeds import day_seed

    pol = VDNPolicy.load(model, scenario.config.floor)
    with torch.no_grad():
        pol.net.body[0].weight[:, -1] *= 50.0
    manifest = json.loads((model / "manifest.json").read_text())
    assert read_manifest(model).floor.observation[-1] == "arrived_last"
    save_model(model, pol.net, manifest)

    class Blind(VDNPolicy):
        def decide(self, obs):
            return super().decide(dataclasses.replace(obs, arrived_last=0 * obs.arrived_last))

    def actions(policy):
        floor, got = scenario.floor(), []
        obs = floor.reset(day_seed(5, 0), 3)
        while not floor.done:
            got.append(policy.act(obs))
            floor.step(got[-1])
            obs = floor.observe()
        return np.stack(got)

    pol = VDNPolicy.load(model, scenario.config.floor)
    seeing = actions(pol)
    assert seeing.sum() > 0 and not np.array_equal(seeing, actions(Blind(pol.net, scenario.config.floor,
                                                                         observation=pol.observation)))


def test_an_induction_model_over_ros_equals_in_process_and_replays_exactly(tmp_path, simplified):
    """A model whose observation has the previous step's induction (floor/induction, not floor/state): over DDS
    the mapper waits for it and maps the day as in process; open-loop replay sends the bag's induction, so every
    recorded assignment is reproduced."""
    from chute_mapper.learning.learned_policy import VDNPolicy
    from chute_mapper.learning.training.config import default_train_config
    from chute_mapper.learning.training.train import TrainJob, run_job
    from chute_mapper.mapping.runner import run_day

    cfg = default_train_config("simplified").with_overrides(
        episodes=1, observation="induction", learning_starts=10**9, eval_every=0, checkpoint_every=0,
        warm_start_days=4, warm_start_updates=200)  # it assigns chutes like the tuned rule, then leans on arrivals
    model = run_job(TrainJob("marl", simplified, cfg, 0, tmp_path / "model", summary_days=0, progress=False)).path
    _lean_on_arrivals(model, simplified)
    run_dir = tmp_path / "run"
    cmd = [PY, str(LAUNCHER), "--scenario", "simplified", "--group", "4", "--days", "1", "--seed", "5",
           "--model", str(model), "--run-dir", str(run_dir), "--domain", str(DOMAIN), "--json"]
    r = subprocess.run(cmd, capture_output=True, text=True, timeout=300, env=dict(os.environ))
    assert r.returncode == 0, r.stdout + r.stderr
    ros_day = json.loads(r.stdout[r.stdout.index("{"):])["days"][0]
    pol = VDNPolicy.load(model, simplified.config.floor)
    local = run_day(simplified.floor(), pol, group=3, seed=5, day=0).to_dict()
    assert ros_day["fallback_steps"] == 0
    for k, v in local.items():
        assert ros_day[k] == pytest.approx(v), k
    r = subprocess.run([PY, str(REPLAY), str(run_dir / "bag"), "--open-loop", "--model", str(model),
                        "--domain", str(DOMAIN), "--json", "--run-dir", str(run_dir / "replay")],
                       capture_output=True, text=True, timeout=300, env=dict(os.environ))
    assert r.returncode == 0, r.stdout + r.stderr
    res = json.loads(r.stdout[r.stdout.index("{"):])
    n = simplified.config.floor.n_steps
    assert res["compared"] == n and res["equal"] == n
