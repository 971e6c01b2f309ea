"""The launcher's supervision without ROS (issue 13): which dead node is restarted, when, how often, and what a
restart starts (launch_scripts/supervision.py, NodeProcess.respawn)."""

import subprocess
import sys
import time
from pathlib import Path

import pytest

from launch_scripts.processes import NodeProcess
from launch_scripts.supervision import Supervisor, describe_exit, segment_path


def test_a_dead_sim_ends_the_run_with_a_line_saying_so():
    sup = Supervisor(retries=3, delay_s=1.0)
    v = sup.died("sim_node", -9, now=10.0, during="waiting for day 0 to finish")
    assert v.action == "end_run"
    assert v.message == ("sim_node killed by SIGKILL while waiting for day 0 to finish: the run ends (only the "
                         "mapper and the recorder are restarted)")


def test_a_dead_mapper_is_restarted_after_the_delay_at_most_retries_times():
    sup = Supervisor(retries=2, delay_s=1.5)
    v = sup.died("mapper_node", -9, now=10.0)
    assert (v.action, v.at) == ("respawn", 11.5)
    assert "restarting it in 1.5 s (restart 1 of at most 2)" in v.message
    assert sup.died("mapper_node", -9, now=10.5) is None  # the same death, seen again: already handled
    assert sup.due_now(11.0) == [] and sup.due_now(11.5) == ["mapper_node"]
    assert sup.respawned("mapper_node") == 1 and not sup.handled("mapper_node")
    assert sup.died("mapper_node", 1, now=20.0).action == "respawn"
    assert sup.respawned("mapper_node") == 2
    v = sup.died("mapper_node", -11, now=30.0)  # the third death: retries used up
    assert v.action == "give_up" and "killed by SIGSEGV after 2 restart(s)" in v.message
    assert sup.died("mapper_node", -11, now=31.0) is None and sup.due_now(100.0) == []
    assert sup.restarts == {"mapper_node": 2, "recorder": 0}
    assert sup.failures() == ["mapper_node killed by SIGSEGV after 2 restart(s): --respawn-retries 2 used up, "
                              "not restarted"]


def test_a_node_that_refused_its_configuration_is_not_restarted():
    sup = Supervisor()
    for code, why in ((2, "a bad parameter"), (3, "it refused the floor or its model")):
        name = "recorder" if code == 2 else "mapper_node"
        v = sup.died(name, code, now=0.0)
        assert v.action == "give_up" and f"exited with status {code} ({why}): not restarted" in v.message
    assert sup.restarts == {"mapper_node": 0, "recorder": 0} and len(sup.failures()) == 2


def test_zero_retries_means_no_restart_and_bad_settings_are_refused():
    assert Supervisor(retries=0).died("recorder", -9, now=0.0).action == "give_up"
    with pytest.raises(ValueError, match="must be >= 0"):
        Supervisor(retries=-1)
    with pytest.raises(ValueError, match="must be >= 0"):
        Supervisor(delay_s=-0.5)


def test_exits_are_described_by_signal_name_or_status():
    assert describe_exit(-9) == "killed by SIGKILL"
    assert describe_exit(-15) == "killed by SIGTERM"
    assert describe_exit(1) == "exited with status 1"
    assert describe_exit(-200) == "killed by signal 200"


def test_a_restarted_recorder_writes_the_next_bag_segment():
    bag = Path("/runs/x/bag")
    assert [segment_path(bag, n) for n in range(3)] == [bag, Path("/runs/x/bag_1"), Path("/runs/x/bag_2")]


def test_respawn_starts_the_process_again_with_changed_parameters_into_the_same_log(tmp_path, monkeypatch):
    import launch_scripts.processes as processes

    script = tmp_path / "fake_node"  # a "node" executable that prints READY and the arguments it got
    script.write_text(f"#!{sys.executable}\nimport sys\nprint('READY', sys.argv[1:], flush=True)\n")
    script.chmod(0o755)
    monkeypatch.setattr(processes, "BIN", tmp_path)
    p = NodeProcess.node("rec", "fake_node", {"output": "bag", "flush_period_s": 1.0}, {}, tmp_path)
    assert p.proc.wait(30) == 0
    first_pid = p.pid
    with pytest.raises(RuntimeError, match="still running"):
        q = NodeProcess("sleeper", [sys.executable, "-c", "import time; time.sleep(30)"], {}, tmp_path)
        try:
            q.respawn()
        finally:
            q.kill()
    p.respawn(output="bag_1")
    assert p.proc.wait(30) == 0 and p.pid != first_pid and p.starts == 2
    assert "'output:=bag_1'" in p.output() and "'output:=bag'" not in p.output()  # this start's output only
    assert "'flush_period_s:=1.0'" in p.output()  # the other parameters kept
    log = p.log_path.read_text()
    assert log.count("READY") == 2  # both starts, appended
    assert p.stop() == 0


def test_the_launcher_refuses_bad_respawn_options_in_one_line():
    launcher = str(Path(__file__).resolve().parents[1] / "launch_scripts" / "sim_and_mapper.py")
    for flag, value, why in (("--respawn-retries", "-1", "must be >= 0, got -1"),
                             ("--respawn-delay", "-0.5", "must be >= 0, got -0.5"),
                             ("--respawn-delay", "nan", "must be a finite number")):
        t0 = time.monotonic()
        r = subprocess.run([sys.executable, launcher, flag, value], capture_output=True, text=True, timeout=60)
        assert r.returncode == 2 and r.stderr.count("\n") == 1, r.stderr
        assert f"argument {flag}: {why}" in r.stderr and time.monotonic() - t0 < 30
