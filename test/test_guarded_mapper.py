"""The mapper's shift monitor and guard without DDS (issue 11; chute_mapper/ros/guarded_mapper.py): fed the sim's
tables in the sim's order it maps a day exactly as the in-process guarded policy, announces the switch and reports the
day; bad induction (wrong size, a day that starts mid-way, another day, a broken table) is warned about once a day
and never raises; a model without a calibration is served unguarded, saying why."""

import dataclasses
import datetime as dt
import shutil

import numpy as np
import pytest

from chute_mapper.learning.learned_policy import VDNPolicy
from chute_mapper.learning.model_io import resolve_model
from chute_mapper.learning.monitor_io import CALIBRATION_FILE, load_monitor
from chute_mapper.mapping.guard import guarded
from chute_mapper.mapping.runner import run_day
from chute_mapper.ros.guarded_mapper import Announcement, DayRecord, GuardedMapper, ShiftRow
from chute_mapper.ros.params import MAPPER_PARAMS
from sim_node import topics as T
from sim_node.floor import Floor
from sim_node.induction import GroupSet
from sim_node.params import rejection
from sim_node.seeds import day_seed

START = "2025-01-06"
SIM = {"seed": 0, "source": "group", "start_date": START}


@pytest.fixture(scope="module")
def large_model(large_scale):
    path = resolve_model("default", "large_scale")
    return path, VDNPolicy.load(path, large_scale.config.floor)


@pytest.fixture(scope="module")
def y5_floor(large_scale):
    return Floor(large_scale.config.floor, GroupSet([large_scale.history.out_of_set_distributions()[0]]))


def _mapper(scenario, model, guard="tuned_reactive", warnings=None, sim=SIM):
    path, policy = model
    warn = warnings.append if warnings is not None else None
    return GuardedMapper(policy, scenario.config, path, guard, sim, warn)


def _induction(step, day, arrived):
    return T.table_msg(T.INDUCTION_FIELDS, {"step": step, "day": day, "arrived": arrived}, len(arrived))


def _run(mapper, floor, group, seed, day=0):
    """A day as the sim runs it: each state decided, then the step's induction heard."""
    obs = floor.reset(day_seed(seed, day), group)
    while not floor.done:
        step = obs.step
        assert not mapper.waits_for_induction(day, step)  # in order, nothing is missing
        out = floor.step(mapper.decide(day, step, obs).action)
        mapper.on_induction(_induction(step, day, out.arrivals))
        obs = floor.observe()
    return floor.metrics()


def _items(mapper, kind):
    return [x for x in mapper.outbox if isinstance(x, kind)]


def test_an_out_of_set_day_is_mapped_as_the_in_process_guarded_policy_and_the_switch_is_announced(
        large_scale, large_model, y5_floor):
    cfg = large_scale.config.floor
    warnings = []
    mapper = _mapper(large_scale, large_model, warnings=warnings)
    assert mapper.monitor_info()["status"] == "on" and len(mapper.monitor_info()["groups"]) == 21
    got = _run(mapper, y5_floor, 0, seed=0)
    local = guarded(large_model[1], load_monitor(large_model[0], cfg), "tuned_reactive", cfg, "large_scale")
    want = run_day(y5_floor, local, 0, 0, 0)
    assert got.to_dict() == want.to_dict()
    rows = _items(mapper, ShiftRow)
    assert len(rows) == cfg.n_steps and all(r.n == 3 for r in rows)
    assert rows[0].columns["flagged_since"] == 0 and rows[0].columns["guarded"] == 1.0
    assert [a.switch for a in _items(mapper, Announcement)] == [{
        "day": 0, "step": 0, "guard_from": 1, "guard": "tuned_reactive",
        "statistic": pytest.approx(rows[0].columns["statistic"], abs=1e-4),
        "threshold": pytest.approx(rows[0].columns["threshold"], abs=1e-4)}]
    assert len(warnings) == 1 and "flagged the day at step 0" in warnings[0] and "from step 1" in warnings[0]
    (report,) = _items(mapper, DayRecord)
    v = report.values
    assert (v["switches"], v["flagged_at"], v["guard_from"], v["complete"]) == (1, 0, 1, True)
    assert (v["decisions"], v["guard_decisions"], v["steps_observed"]) == (cfg.n_steps, cfg.n_steps - 1, cfg.n_steps)
    assert report.stamp_ns == T.step_time_ns(dt.date(2025, 1, 6), cfg.n_steps, cfg.step_minutes)
    # the shift table as the node publishes it reads back with its fields named
    table = T.parse_table(T.table_msg(T.SHIFT_FIELDS, rows[5].columns, 3, float64=True, column=T.SHIFT_COLUMN))
    assert set(table) == set(T.SHIFT_FIELDS) and table["step"][0] == 5 and table["weight"].sum() <= 1 + 1e-9


def test_an_in_set_day_is_the_models_and_reports_no_switch(large_scale, large_model):
    mapper = _mapper(large_scale, large_model)
    got = _run(mapper, large_scale.floor(), 20, seed=3)
    want = run_day(large_scale.floor(), large_model[1], 20, 3, 0)
    assert got.to_dict() == want.to_dict()
    assert not _items(mapper, Announcement)
    (report,) = _items(mapper, DayRecord)
    assert report.values["switches"] == 0 and report.values["flagged_at"] is None
    assert report.values["guard_decisions"] == 0 and report.values["monitor"] == "on"


def test_guard_off_monitors_and_reports_but_never_switches(large_scale, large_model, y5_floor):
    mapper = _mapper(large_scale, large_model, guard="off")
    _run(mapper, y5_floor, 0, seed=0)
    (report,) = _items(mapper, DayRecord)
    assert report.values["flagged_at"] == 0 and report.values["switches"] == 0 and report.values["guard"] == "off"
    assert not _items(mapper, Announcement) and len(_items(mapper, ShiftRow)) == 132


def test_a_state_waits_only_for_the_one_missing_induction_while_the_guard_could_take_over(large_scale, large_model):
    """A model that does not read the induction (the paper's observation) under a guard that does not either: the
    state waits only while the guard could still take over. A model or guard that reads it (the shipped model,
    the tuned induction rule) waits for step t - 1's induction at every step."""
    from chute_mapper.learning.qnet import NetShape, SharedQNet
    from sim_node.floor import FEATURE_NAMES

    cfg = large_scale.config.floor
    paper = VDNPolicy(SharedQNet(NetShape(120, len(FEATURE_NAMES), cfg.action_max + 1, 16, (64, 64))), cfg)
    assert not paper.needs_induction and large_model[1].needs_induction
    mapper = _mapper(large_scale, (large_model[0], paper))
    obs = large_scale.floor().reset(day_seed(0, 0), 0)
    mapper.decide(0, 0, obs)
    assert mapper.waits_for_induction(0, 1)  # step 0's induction is missing
    assert not mapper.waits_for_induction(0, 2)  # two missing: one induction cannot make it current
    assert not mapper.waits_for_induction(1, 0)  # a new day: no induction it could see
    off = _mapper(large_scale, (large_model[0], paper), guard="off")
    assert not off.waits_for_induction(0, 1)  # the guard never decides
    reading = _mapper(large_scale, large_model, guard="off")
    reading.decide(0, 0, obs)
    assert reading.waits_for_induction(0, 1) and reading.waits_for_induction(0, 2)  # the model reads it
    by_guard = _mapper(large_scale, (large_model[0], paper), guard="tuned_induction")
    by_guard.decide(0, 0, obs)
    assert by_guard.waits_for_induction(0, 2)  # the guard would read it


def test_a_wrong_sized_table_is_warned_once_a_day_and_the_model_maps_the_day(large_scale, large_model):
    warnings = []
    mapper = _mapper(large_scale, large_model, warnings=warnings)
    floor = large_scale.floor()
    for day in (0, 1):
        obs = floor.reset(day_seed(0, day), 20)
        for step in range(3):
            mapper.decide(day, step, obs)
            mapper.on_induction(_induction(step, day, np.ones(119, dtype=np.int32)))  # the floor has 120
        assert not mapper.guard_active
    monitor = [w for w in warnings if "shift monitor" in w]
    assert len(monitor) == 2, warnings  # once on each day
    assert all("counts are shaped (119,)" in w and "for the rest of the day" in w for w in monitor)
    assert monitor[0].startswith("day 0:") and monitor[1].startswith("day 1:")
    # the shipped model reads the induction: a table it cannot use is none, warned about once a day too
    unusable = [w for w in warnings if "no usable induction" in w]
    assert len(unusable) == 2 and unusable[1].startswith("day 1:")
    (report,) = _items(mapper, DayRecord)  # day 0 closed when day 1 began, incomplete
    assert report.values["complete"] is False and "(119,)" in report.values["monitor_error"]
    assert report.values["decisions"] == 3 and report.values["guard_decisions"] == 0


def test_a_day_that_starts_mid_way_and_another_days_induction_are_warned_and_ignored(large_scale, large_model):
    warnings = []
    mapper = _mapper(large_scale, large_model, guard="off", warnings=warnings)  # no switch on an empty step
    arrived = np.zeros(120, dtype=np.int32)
    mapper.on_induction(_induction(0, 3, arrived))  # day 3 from its start
    mapper.on_induction(_induction(7, 2, arrived))  # an earlier day's table, late
    mapper.on_induction(_induction(8, 2, arrived))  # once a day
    assert mapper.guarded.monitor.next_step == 1 and mapper.guarded.monitor_error is None
    mapper.on_induction(_induction(5, 4, arrived))  # day 4 heard from step 5: it started mid-way
    assert "the day starts mid-way" in mapper.guarded.monitor_error
    broken = _induction(6, 4, arrived)
    broken.layout.dim[0].size = 2  # the field label names 3 fields
    mapper.on_induction(broken)
    assert len(warnings) == 3, warnings
    assert "ignoring floor/induction of day 2 (step 7): day 3 is being served" in warnings[0]
    assert "the day starts mid-way" in warnings[1] and "breaks the contract" in warnings[2]
    assert all(w.startswith(f"day {d}:") for w, d in zip(warnings, (3, 4, 4)))


def test_a_model_without_a_calibration_is_served_unguarded_saying_why(tmp_path, large_scale, large_model):
    model = tmp_path / "m"
    shutil.copytree(large_model[0], model)
    (model / CALIBRATION_FILE).unlink()
    mapper = GuardedMapper(large_model[1], large_scale.config, model, "tuned_reactive", SIM)
    info = mapper.monitor_info()
    assert info["status"] == "off" and f"chute-mapper shift-calibrate --model {model}" in info["reason"]
    floor = large_scale.floor()
    obs = floor.reset(day_seed(0, 0), 0)
    assert mapper.waits_for_induction(0, 1) == large_model[1].needs_induction  # no guard: only the model could read it
    mapper.decide(0, 0, obs)
    mapper.on_induction(_induction(131, 0, floor.step(np.zeros(120, dtype=np.int64)).arrivals))
    assert not _items(mapper, ShiftRow)
    (report,) = _items(mapper, DayRecord)
    assert report.values["monitor"] == "off" and report.values["switches"] == 0
    assert "shift_calibration.json is missing" in report.values["monitor_error"]


def test_a_scenario_without_tuned_knobs_is_guarded_by_the_plain_reactive_rule(large_scale, large_model):
    custom = dataclasses.replace(large_scale.config, name="my_floor")
    mapper = GuardedMapper(large_model[1], custom, large_model[0], "tuned_reactive", SIM)
    assert mapper.guard_used == "reactive" and "no tuned reactive rule for scenario 'my_floor'" in mapper.guard_note
    assert mapper.monitor_info()["guard"] == "reactive"


def test_the_guard_parameter_is_checked_and_read_only():
    assert MAPPER_PARAMS["guard"].default == "tuned_induction" and MAPPER_PARAMS["guard"].read_only
    assert rejection(MAPPER_PARAMS, "guard", "reactive") is None
    assert "must be one of off, reactive, tuned_reactive, tuned_induction" in rejection(MAPPER_PARAMS, "guard",
                                                                                       "always")
    assert "read-only" in rejection(MAPPER_PARAMS, "guard", "off", at_startup=False)


def test_the_day_report_round_trips_with_its_types():
    values = {"day": 2, "date": "2025-01-08", "guard": "tuned_reactive", "monitor": "on", "flagged_at": None,
              "guard_from": 4, "switches": 1, "statistic_max": 12.5, "threshold": 3.57, "monitor_error": None,
              "steps_observed": 132, "decisions": 132, "guard_decisions": 128, "complete": True}
    msg = T.mapper_day_report_msg(values, 5_000_000_123, "large_scale")
    assert (msg.header.stamp.sec, msg.header.stamp.nanosec) == (5, 123)
    assert T.parse_mapper_day_report(msg) == values
