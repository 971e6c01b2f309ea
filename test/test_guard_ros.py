"""The guarded mapper over DDS (issue 11): real sim, mapper and recorder processes. On a Year-5 day (the sim's
``induction`` parameter) the mapper's shift monitor flags the day, the guard maps the rest of it, the switch is
announced on mapper/info, and the bag shows it (mapper/shift, mapper/day_report) with the day mapped exactly as the
in-process guarded policy maps it. The in-set day is test_ros_system.py's recorded lockstep day (no switch)."""

from __future__ import annotations

import time

import pytest
import yaml

from chute_mapper.ros.params import MAPPER_PARAMS
from conftest import DOMAIN
from launch_scripts.processes import NodeProcess, ros_env

pytestmark = pytest.mark.ros  # about 10 s: not slow

Y5 = "Y5 w01-13"
SEED = 0
GUARD = MAPPER_PARAMS["guard"].default  # the mapper runs with its default guard


@pytest.fixture(scope="module")
def out_of_set_bag(tmp_path_factory):
    """One lockstep large-scale day drawn from Year 5, with the shipped model (guard: its default), recorded."""
    tmp = tmp_path_factory.mktemp("guard_ros")
    env = ros_env(DOMAIN, tmp / "ros_log")
    bag = tmp / "bag"
    rec = NodeProcess.node("recorder", "recorder", {"output": str(bag)}, env, tmp)
    mapper = NodeProcess.node("mapper", "mapper_node", {"model": "default"}, env, tmp)
    sim = NodeProcess.node("sim", "sim_node", {
        "scenario": "large_scale", "induction": Y5, "seed": SEED, "days": 1, "exit_when_done": True,
        "wait_for_mapper_s": 90.0, "wait_for_subscribers": ["recorder"], "wait_for_subscribers_s": 90.0}, env, tmp)
    try:
        for p in (rec, mapper, sim):
            p.wait_ready(90)
        sim.proc.wait(240)
        time.sleep(1.0)  # the mapper's day report and the switch reach the recorder
    finally:
        codes = [p.stop() for p in (sim, mapper, rec)]
    assert codes == [0, 0, 0], sim.tail() + mapper.tail()
    return bag, mapper.output()


def _in_process(large_scale):
    from chute_mapper.learning.learned_policy import VDNPolicy
    from chute_mapper.learning.model_io import resolve_model
    from chute_mapper.learning.monitor_io import load_monitor
    from chute_mapper.mapping.guard import guarded
    from chute_mapper.mapping.runner import run_day
    from sim_node.floor import Floor
    from sim_node.induction import GroupSet
    from sim_node.session import out_of_set_distribution

    cfg = large_scale.config.floor
    path = resolve_model("default", "large_scale")
    policy = guarded(VDNPolicy.load(path, cfg), load_monitor(path, cfg), GUARD, cfg, "large_scale")
    floor = Floor(cfg, GroupSet([out_of_set_distribution(large_scale, Y5)]))
    return run_day(floor, policy, 0, SEED, 0), policy.day_report()


def test_a_guarded_mapper_over_ros_switches_on_a_year_5_day_and_the_bag_shows_it(out_of_set_bag, large_scale):
    from chute_mapper.bag.bagfile import messages
    from chute_mapper.bag.recorded import read_days
    from sim_node import topics as T

    bag, log = out_of_set_bag
    (day,) = read_days(bag)
    want, local_report = _in_process(large_scale)
    assert local_report["switches"] == 1 and local_report["guard_from"] == 1
    # the day's record: the mapper's report next to the sim's metrics
    r = day.mapper_report
    assert r is not None and day.guard_switches == 1
    assert (r["flagged_at"], r["guard_from"], r["guard"], r["complete"]) == (0, 1, GUARD, True)
    assert (r["decisions"], r["guard_decisions"], r["steps_observed"]) == (132, 131, 132)
    assert day.metrics["group_label"] == Y5 and day.metrics["induction"] == Y5 and day.metrics["fallback_steps"] == 0
    for k, v in want.to_dict().items():  # the guard decided from the same step as in process
        assert day.metrics[k] == pytest.approx(v), k
    # every step's reading, the flag from step 0 on, the guard deciding from step 1
    assert sorted(day.shift) == list(range(132))
    assert all(int(day.shift[s]["flagged_since"][0]) == 0 and day.shift[s]["guarded"][0] == 1 for s in day.shift)
    assert day.shift[0]["statistic"][0] > day.shift[0]["threshold"][0]
    # the switch on mapper/info, after the summary it extends, and in the log as a warning
    infos = [yaml.safe_load(m.data) for _, _, _, m in messages(bag, [T.MAPPER_INFO])]
    assert len(infos) == 2 and "switch" not in infos[0] and infos[0]["shift_monitor"]["status"] == "on"
    assert infos[1]["switch"]["day"] == 0 and infos[1]["switch"]["step"] == 0
    assert infos[1]["switch"]["guard_from"] == 1 and infos[1]["switch"]["statistic"] > infos[1]["switch"]["threshold"]
    labels = infos[0]["shift_monitor"]["groups"]
    assert len(labels) == 21 and labels[int(day.shift[0]["group_index"][0])].startswith("Y")
    assert "[WARN]" in log and "the shift monitor flagged the day at step 0" in log and "Traceback" not in log


def test_chute_mapper_shift_prints_the_mappers_recorded_switch(out_of_set_bag, capsys):
    from chute_mapper.cli import main

    bag, _ = out_of_set_bag
    assert main(["shift", str(bag)]) == 0
    text = capsys.readouterr().out
    assert "day 0 (2025-01-06, group 0): flagged at step 0" in text
    assert (f"recorded by the mapper: guard {GUARD}, flagged at step 0 (0:05), {GUARD} mapped from "
            "step 1; 1 switch(es), 131 of 132 decisions by the guard") in text
