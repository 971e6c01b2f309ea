"""Process-level fault tests (issue 13): kill -9 of a node under the launcher, metrics delivered before a clean
exit, a stopped day, the recorder's log times, and the addresses DDS binds. Real node processes over DDS on
this run's own domain; docs/reliability.md says what each one checks."""

from __future__ import annotations

import json
import os
import re
import signal
import subprocess
import sys
import threading
import time

import numpy as np
import pytest

from conftest import DOMAIN, ROOT
from launch_scripts.processes import NodeProcess, find_executable, ros_env
from ros_helpers import spun_node, wait_until
from sim_node import topics as T
from sim_node.node_runtime import subscription

pytestmark = pytest.mark.ros

PY = sys.executable
LAUNCHER = ROOT / "launch_scripts" / "sim_and_mapper.py"
PROBE = "fault_probe"  # the test's own node: the sims below wait for it (wait_for_subscribers)


@pytest.fixture(scope="module")
def ros():
    """An rclpy node of the test process, spun in a background thread."""
    with spun_node(PROBE) as node:
        yield node




class Launch:
    """The launcher as a user runs it (``--json``), with its stderr read line by line as it comes."""

    def __init__(self, tmp_path, *args):
        cmd = [PY, str(LAUNCHER), *args, "--run-dir", str(tmp_path / "run"), "--domain", str(DOMAIN), "--json"]
        self.proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                                     env=dict(os.environ))
        self.err: list[str] = []
        self.out = ""
        self._threads = [threading.Thread(target=lambda: self.err.extend(self.proc.stderr), daemon=True),
                         threading.Thread(target=self._read_out, daemon=True)]
        for t in self._threads:
            t.start()

    def _read_out(self):
        self.out = self.proc.stdout.read()

    def pids(self, timeout=180) -> dict[str, int]:
        """The node pids, from the launcher's ``ready:`` line."""
        wait_until(lambda: any(line.startswith("ready:") for line in self.err) or self.proc.poll() is not None, timeout,
              "the launcher to be ready")
        line = next((x for x in self.err if x.startswith("ready:")), None)
        assert line is not None, "".join(self.err)
        return {name: int(pid) for name, pid in re.findall(r"(\w+) (\d+)", line.split("(pids:")[1])}

    def finish(self, timeout=240) -> tuple[int, dict, str]:
        try:
            code = self.proc.wait(timeout)
        finally:
            self.proc.kill()
        for t in self._threads:
            t.join(5)
        err = "".join(self.err)
        result = json.loads(self.out) if self.out.strip().startswith("{") else {}
        return code, result, err


def _bag_tables(bag, topic):
    """(step, log time, table) of every message of ``topic`` in a bag."""
    from chute_mapper.bag.bagfile import messages

    out = []
    for _, _, log_ns, msg in messages(bag, [topic]):
        table = T.parse_table(msg)
        out.append((int(table["step"][0]), log_ns, table))
    return out


def _answers_logged_at_their_step(bag) -> int:
    """Checks that every assignment is logged at its step's time, no later than the outcome of the same step;
    returns how many assignments were compared."""
    outcome_ns = {step: ns for step, ns, _ in _bag_tables(bag, T.FLOOR_OUTCOME)}
    state_ns = {step: ns for step, ns, _ in _bag_tables(bag, T.FLOOR_STATE)}
    answers = _bag_tables(bag, T.ASSIGNMENT)
    for step, ns, _ in answers:
        assert ns == state_ns[step], f"step {step}: the answer is not logged at its step's time"
        assert ns <= outcome_ns[step], f"step {step}: the answer is logged after the outcome that applied it"
    return len(answers)


# ---------------------------------------------------------------------------------------------- supervision
@pytest.mark.slow
def test_a_mapper_killed_under_the_launcher_is_restarted_and_the_day_completes(ros, tmp_path):
    outcomes = []
    sub = subscription(ros, T.FLOOR_OUTCOME, lambda m: outcomes.append(m))
    launch = Launch(tmp_path, "--scenario", "large_scale", "--group", "5", "--seed", "1", "--mode", "realtime",
                    "--step-period", "0.15", "--days", "1", "--respawn-delay", "0.5")
    try:
        pids = launch.pids()
        wait_until(lambda: len(outcomes) >= 20, 120, "20 steps")
        os.kill(pids["mapper_node"], signal.SIGKILL)
        killed_at = len(outcomes)
        code, res, err = launch.finish()
    finally:
        ros.destroy_subscription(sub)
    assert code == 0, err
    assert res["restarts"] == {"mapper_node": 1, "recorder": 0} and res["failed"] == [] and res["gave_up"] == {}
    assert "mapper_node killed by SIGKILL; restarting it in 0.5 s (restart 1 of at most 3)" in err
    assert "mapper_node restarted (pid" in err and "mapper_node is ready again" in err
    assert re.search(r"^day 0: step \d+/132, \d+ on the fallback so far$", err, flags=re.M)  # ~20 s: progress said
    day = res["days"][0]
    flags = np.array([int(t["fallback"][0]) for _, _, t in sorted(_bag_tables(tmp_path / "run" / "bag",
                                                                               T.FLOOR_OUTCOME))])
    assert len(flags) == 132 and day["fallback_steps"] == flags.sum() == day["missing_assignments"] > 0
    # the first mapper answered (in realtime a fresh mapper's first answer or two can come late: its warm-up)
    assert flags[2:killed_at - 2].sum() == 0
    first = killed_at - 2 + int(np.argmax(flags[killed_at - 2:]))
    resumed = np.flatnonzero(flags[first:] == 0)
    assert resumed.size > 0, "the restarted mapper never answered"
    print(f"mapper killed after {killed_at} steps; fallback steps {flags.sum()} (steps {first}.."
          f"{first + resumed[0] - 1}); the restarted mapper answered from step {first + resumed[0]}")
    _answers_logged_at_their_step(tmp_path / "run" / "bag")
    # every applied answer is in the bag, the restarted mapper's first ones too: the recorder discovers the new
    # publisher while that mapper already answers, and is sent what it published before the match
    recorded = {step for step, _, _ in _bag_tables(tmp_path / "run" / "bag", T.ASSIGNMENT)}
    lost = [int(t) for t in np.flatnonzero(flags == 0) if int(t) not in recorded]
    assert lost == []


@pytest.mark.slow
def test_a_recorder_killed_under_the_launcher_writes_a_new_segment_and_the_old_one_recovers(ros, tmp_path):
    from chute_mapper.bag.bagfile import BagError, info

    states = []
    sub = subscription(ros, T.FLOOR_STATE, lambda m: states.append(m))
    launch = Launch(tmp_path, "--scenario", "large_scale", "--mode", "realtime", "--step-period", "0.1",
                    "--no-mapper", "--days", "1", "--respawn-delay", "0.5")
    try:
        pids = launch.pids()
        wait_until(lambda: len(states) >= 40, 120, "40 steps")
        os.kill(pids["recorder"], signal.SIGKILL)
        killed_at = len(states)
        code, res, err = launch.finish()
    finally:
        ros.destroy_subscription(sub)
    assert code == 0, err
    bag, seg = tmp_path / "run" / "bag", tmp_path / "run" / "bag_1"
    assert res["restarts"] == {"recorder": 1} and res["bag_segments"] == [str(bag), str(seg)] and res["failed"] == []
    assert f"recording to {seg}; {bag} was left open: chute-mapper bag recover {bag} repairs it" in err
    with pytest.raises(BagError, match="metadata.yaml is missing"):
        info(bag)  # torn by the kill
    r = subprocess.run([str(find_executable("chute-mapper")), "bag", "recover", str(bag)], capture_output=True,
                       text=True, timeout=120)
    assert r.returncode == 0 and "recovered" in r.stdout, r.stdout + r.stderr
    before = [s for s, _, _ in _bag_tables(tmp_path / "run" / "bag_recovered", T.FLOOR_STATE)]
    after = [s for s, _, _ in _bag_tables(seg, T.FLOOR_STATE)]
    counts = {t.name: t.count for t in info(seg).topics}  # the new segment was closed: it opens as a bag
    assert counts["/floor/info"] == 1 and counts["/floor/day_metrics"] == 1  # latched: the new segment has them
    assert before == list(range(len(before))) and 0 < len(before) <= killed_at
    # the new segment starts with what the sim's publisher still held (its last 200 states: the whole day so far),
    # so no step is in neither segment; the overlap is written twice
    assert after == list(range(after[0], 132)) and after[0] <= before[-1] + 1
    print(f"recorder killed after {killed_at} steps: segment 0 recovers steps 0..{before[-1]}, segment 1 holds "
          f"{after[0]}..131")
    assert after[0] == 0
    from chute_mapper.bag.recorded import read_days

    (whole,) = read_days(seg)  # the restarted recorder's segment holds the complete day: training can use it
    assert whole.day == 0 and whole.arrivals.shape[0] == 132


def test_the_sims_death_ends_the_launchers_run_with_a_clear_message(tmp_path):
    launch = Launch(tmp_path, "--scenario", "simplified", "--mode", "realtime", "--step-period", "1.0",
                    "--no-mapper", "--no-record", "--days", "1")
    pids = launch.pids()
    time.sleep(1.0)
    os.kill(pids["sim_node"], signal.SIGKILL)
    code, res, err = launch.finish(60)
    assert code == 1, err
    line = "sim_node killed by SIGKILL while waiting for day 0 to finish: the run ends"
    assert f"sim_and_mapper: error: {line}" in err and "Traceback" not in err
    assert res["days"] == [] and res["failed"][0].startswith(line)


# ---------------------------------------------------------------------------------------------- delivery
@pytest.mark.slow
def test_a_sim_that_exits_when_done_delivers_its_day_metrics_every_time(ros, tmp_path):
    """30 short days, each by a sim that exits as soon as its day is done: every day's metrics arrive."""
    metrics, outcomes = {}, {}
    subs = [subscription(ros, T.DAY_METRICS, lambda m: metrics.setdefault(T.parse_day_metrics(m)["seed"], m)),
            subscription(ros, T.FLOOR_OUTCOME, lambda m: outcomes.setdefault(int(T.parse_table(m)["step"][0]), 0)),
            subscription(ros, T.FLOOR_STATE, lambda m: None)]  # what the sim's wait_for_subscribers looks for
    env = ros_env(DOMAIN, tmp_path / "ros_log")
    runs, lost, t0 = 30, [], time.monotonic()
    try:
        for seed in range(runs):
            sim = NodeProcess.node(f"sim{seed}", "sim_node", {
                "scenario": "simplified", "seed": seed, "days": 1, "exit_when_done": True, "mode": "lockstep",
                "assignment_timeout_s": 0.01, "wait_for_mapper_s": 0.0, "wait_for_subscribers": [PROBE],
                "wait_for_subscribers_s": 30.0}, env, tmp_path)
            code = sim.proc.wait(60)
            assert sim.stop() == 0 and code == 0, sim.tail()
            if seed not in metrics:
                time.sleep(1.0)  # a late one still counts, but it must have been sent before the exit
            if seed not in metrics:
                lost.append(seed)
    finally:
        for s in subs:
            ros.destroy_subscription(s)
    took = time.monotonic() - t0
    print(f"day metrics delivered by {runs - len(lost)} of {runs} sims that exited when done ({took:.0f} s)")
    assert lost == [], f"no day metrics from the sims of seeds {lost}"
    assert all(T.parse_day_metrics(m)["steps_run"] == 10 and not T.parse_day_metrics(m)["aborted"]
               for m in metrics.values())


# ---------------------------------------------------------------------------------------------- a stopped day
def test_a_stopped_day_ends_its_bag_at_the_last_step_that_ran_and_says_it_was_aborted(ros, tmp_path):
    from chute_mapper.bag.bagfile import info, messages

    outcomes, metrics = [], []
    subs = [subscription(ros, T.FLOOR_OUTCOME, lambda m: outcomes.append(int(T.parse_table(m)["step"][0]))),
            subscription(ros, T.DAY_METRICS, lambda m: metrics.append(T.parse_day_metrics(m))),
            subscription(ros, T.FLOOR_STATE, lambda m: None)]  # what the sim's wait_for_subscribers looks for
    env = ros_env(DOMAIN, tmp_path / "ros_log")
    bag = tmp_path / "bag"
    rec = NodeProcess.node("recorder", "recorder", {"output": str(bag)}, env, tmp_path)
    sim = NodeProcess.node("sim", "sim_node", {
        "scenario": "simplified", "days": 1, "mode": "realtime", "step_period_s": 0.4, "wait_for_mapper_s": 0.0,
        "wait_for_subscribers": ["recorder", PROBE], "wait_for_subscribers_s": 60.0}, env, tmp_path)
    try:
        rec.wait_ready(90)
        wait_until(lambda: len(outcomes) >= 4, 90, "4 steps")
        sim.proc.send_signal(signal.SIGINT)  # stop the day
        assert sim.proc.wait(30) == 0, sim.tail()
        wait_until(lambda: metrics, 10, "the aborted day's metrics")
    finally:
        sim.stop()
        assert rec.stop() == 0, rec.tail()
        for s in subs:
            ros.destroy_subscription(s)
    ran = max(outcomes) + 1
    assert 4 <= ran < 10 and outcomes == list(range(ran))
    assert (metrics[0]["aborted"], metrics[0]["steps_run"]) == (True, ran)
    cfg = T.scenario_from_info(T.parse_floor_info(next(m for _, _, _, m in messages(bag, [T.FLOOR_INFO])).data)).floor
    import datetime as dt

    last_step_ns = T.step_time_ns(dt.date.fromisoformat(metrics[0]["date"]), ran - 1, cfg.step_minutes)
    b = info(bag)
    assert b.end_ns == last_step_ns, "the bag does not end at the last step that ran"
    assert b.duration_s == pytest.approx((ran - 1) * cfg.step_minutes * 60)  # not the whole day's 5 h
    clocks = [T.clock_ns(m) for _, _, _, m in messages(bag, [T.CLOCK])]
    assert len(clocks) == ran and max(clocks) == last_step_ns  # no end-of-day clock
    (recorded,) = [T.parse_day_metrics(m) for _, _, _, m in messages(bag, [T.DAY_METRICS])]
    assert (recorded["aborted"], recorded["steps_run"]) == (True, ran)
    assert "aborted after" in sim.output()


# ---------------------------------------------------------------------------------------------- late joiners
def test_a_recorder_that_matches_a_publisher_late_still_records_what_it_sent_and_other_readers_do_not(ros, tmp_path):
    """Every contract publisher keeps its last messages for a reader that asks for them (the recorder): a mapper
    that answers before the recorder has matched its publisher loses nothing from the bag. A node's own
    subscription stays volatile: it hears only what comes after it joined."""
    from chute_mapper.bag.bagfile import messages
    from sim_node.node_runtime import publisher

    pub = publisher(ros, T.ASSIGNMENT)
    n_dest = 3
    for step in range(5):
        answer = {"step": np.full(n_dest, step), "day": np.zeros(n_dest, int), "new_chutes": np.arange(n_dest) + step}
        pub.publish(T.table_msg(T.ASSIGNMENT_FIELDS, answer, n_dest))
    heard = []
    sub = subscription(ros, T.ASSIGNMENT, heard.append)  # joins after the five
    env = ros_env(DOMAIN, tmp_path / "ros_log")
    bag = tmp_path / "bag"
    rec = NodeProcess.node("recorder", "recorder", {"output": str(bag), "topics": [T.relative(T.ASSIGNMENT)]},
                           env, tmp_path)
    try:
        rec.wait_ready(90)
        wait_until(lambda: pub.get_subscription_count() >= 2, 60, "the recorder to match the test's publisher")
        time.sleep(1.5)  # the five are sent to the recorder on the match; what the volatile reader would get, too
    finally:
        assert rec.stop() == 0, rec.tail()
        ros.destroy_subscription(sub)
        ros.destroy_publisher(pub)
    recorded = [T.parse_table(m) for _, _, _, m in messages(bag, [T.ASSIGNMENT])]
    assert [int(t["step"][0]) for t in recorded] == list(range(5))
    assert all((t["new_chutes"] == np.arange(n_dest) + int(t["step"][0])).all() for t in recorded)
    assert heard == []


# ---------------------------------------------------------------------------------------------- log times
def test_in_a_recorded_lockstep_day_every_answer_is_logged_at_its_step_before_the_outcome(ros, tmp_path):
    from chute_mapper.bag.bagfile import info

    env = ros_env(DOMAIN, tmp_path / "ros_log")
    bag = tmp_path / "bag"
    rec = NodeProcess.node("recorder", "recorder", {"output": str(bag)}, env, tmp_path)
    mapper = NodeProcess.node("mapper", "mapper_node", {"model": "default"}, env, tmp_path)
    sim = None
    try:
        rec.wait_ready(90)
        # the sim waits for the recorder on its own topics; nothing waits for the recorder to match the mapper's
        # publishers (chute_assignment, mapper/latency): what they sent before the match reaches it all the same
        sim = NodeProcess.node("sim", "sim_node", {
            "scenario": "large_scale", "days": 1, "exit_when_done": True, "wait_for_mapper_s": 120.0,
            "wait_for_subscribers": ["recorder"], "wait_for_subscribers_s": 120.0}, env, tmp_path)
        sim.proc.wait(300)
    finally:
        codes = [p.stop() for p in (sim, mapper, rec) if p is not None]
    assert codes == [0, 0, 0], sim.tail()
    assert _answers_logged_at_their_step(bag) == 132
    b = info(bag)
    assert b.duration_s == pytest.approx(132 * 5 * 60)  # a complete day: 06:00 to the end-of-day clock at 17:00


# ---------------------------------------------------------------------------------------------- network
def test_every_port_a_participant_listens_on_is_bound_to_loopback(ros, tmp_path):
    from chute_mapper.ros.dds import PROFILE_VARS, bound_sockets, listening_off_loopback

    env = ros_env(DOMAIN, tmp_path / "ros_log")
    bare = {k: v for k, v in env.items() if k not in PROFILE_VARS}  # the same, without the project's profile
    procs = {"profile": NodeProcess.node("sim", "sim_node", {"scenario": "simplified"}, env, tmp_path),
             "bare": NodeProcess.node("sim_bare", "sim_node", {"scenario": "simplified"}, bare, tmp_path)}
    try:
        for p in procs.values():
            p.wait_ready(90)
        time.sleep(1.5)  # discovery under way: every transport has opened what it opens
        found = {k: bound_sockets(p.pid) for k, p in procs.items()}
        found["test process"] = bound_sockets(os.getpid())  # conftest's environment
    finally:
        for p in procs.values():
            p.stop()
    for k, socks in found.items():
        print(f"{k}: " + ", ".join(map(str, socks)))
    assert listening_off_loopback(found["bare"], DOMAIN), "the check would not see a participant bound to 0.0.0.0"
    for k in ("profile", "test process"):
        socks = found[k]
        assert [s for s in socks if s.proto.startswith("tcp")] == []
        assert listening_off_loopback(socks, DOMAIN) == [], k
        assert any(s.loopback and s.port in range(7400 + 250 * DOMAIN, 7650 + 250 * DOMAIN) for s in socks)
        # what is left off loopback: the RMW's own send sockets (docs/reliability.md, "Network")
        assert len([s for s in socks if not s.loopback]) <= 2, k
