"""The topic contract's messages, and recorded days -> SAA groups and replay transitions (no processes)."""

import datetime as dt

import numpy as np
import pytest
import yaml
from rclpy.serialization import serialize_message
from std_msgs.msg import String

from chute_mapper.bag.bagfile import BagError, BagWriter
from chute_mapper.bag.recorded import bag_qos, read_days
from chute_mapper.learning.training.loop import reward_scale
from chute_mapper.learning.training.offline import load_recorded, transitions, week_label
from chute_mapper.mapping.baselines import ReactivePolicy
from sim_node import topics as T
from sim_node.floor import FEATURE_NAMES


def record_days(bag, scenario, dates, group=0, seed=0, policy=None):
    """What sim_node + recorder write for these days, produced in process."""
    cfg = scenario.config.floor
    w = BagWriter(bag)
    for t in T.RECORDED:
        w.add_topic(t, T.TYPES[t], bag_qos(t))
    info = T.floor_info_text(scenario.config, FEATURE_NAMES, scenario.groups.labels, {"mode": "lockstep"})
    w.write(T.FLOOR_INFO, serialize_message(String(data=info)), 0)
    floor = scenario.floor()
    pol = policy or ReactivePolicy(cfg)
    for day, date in enumerate(dates):
        obs = floor.reset([seed, day], group)
        while not floor.done:
            t = obs.step
            now = T.step_time_ns(date, t, cfg.step_minutes)
            w.write(T.FLOOR_STATE, serialize_message(T.state_msg(obs, day)), now)
            a = pol.act(obs)
            assignment = T.table_msg(T.ASSIGNMENT_FIELDS, {"step": t, "day": day, "new_chutes": a}, cfg.n_destinations)
            w.write(T.ASSIGNMENT, serialize_message(assignment), now)
            out = floor.step(a)
            induction = T.table_msg(
                T.INDUCTION_FIELDS, {"step": t, "day": day, "arrived": out.arrivals}, cfg.n_destinations
            )
            w.write(T.FLOOR_INDUCTION, serialize_message(induction), now)
            w.write(T.FLOOR_OUTCOME, serialize_message(T.table_msg(T.OUTCOME_FIELDS, {
                "step": t, "day": day, "new_chutes": a, "fallback": 0, "inducted": out.inducted, "sorted": out.sorted,
                "recirculated": out.recirculated, "released": out.released.astype(np.int32)}, cfg.n_destinations)), now)
            obs = floor.observe()
        m = floor.metrics()
        extra = {
            "day": day, "date": date.isoformat(), "group": group + 1,
            "group_label": scenario.groups.labels[group], "seed": seed,
        }
        end = T.step_time_ns(date, cfg.n_steps, cfg.step_minutes)
        w.write(T.DAY_METRICS, serialize_message(T.day_metrics_msg(m, extra, end, scenario.name)), end)
    w.close()
    return bag


def test_a_bag_records_the_qos_its_topics_publishers_offer():
    """What ``ros2 bag play`` offers when it plays our bags is what our publishers offer: the recorder (durable)
    can record a played bag, the nodes (volatile) can hear it."""
    from rclpy.qos import DurabilityPolicy

    for t in T.RECORDED:
        offered, recorded = T.qos(t, durable=True), bag_qos(t)
        assert recorded["depth"] == offered.depth and recorded["reliability"] == "reliable", t
        assert recorded["durability"] == "transient_local" and offered.durability == DurabilityPolicy.TRANSIENT_LOCAL
        assert T.qos(t).durability == (DurabilityPolicy.TRANSIENT_LOCAL if t in T.LATCHED
                                       else DurabilityPolicy.VOLATILE), t


def test_tables_round_trip_and_name_their_fields(large_scale):
    floor = large_scale.floor()
    obs = floor.reset(0, 3)
    floor.step(ReactivePolicy(large_scale.config.floor).act(obs))
    obs = floor.observe()
    msg = T.state_msg(obs, day=7)
    table = T.parse_table(msg, T.STATE_FIELDS)
    assert T.step_day(table) == (1, 7)
    back = T.observation_from_table(table, large_scale.config.floor)
    np.testing.assert_array_equal(back.features(), obs.features())
    assert msg.layout.dim[0].label == "field:" + ",".join(T.STATE_FIELDS)


def test_tables_that_break_the_contract_are_named(large_scale, simplified):
    msg = T.table_msg(("step", "day", "x"), {"step": 1, "day": 0, "x": np.arange(4)}, 4)
    with pytest.raises(T.TopicError, match="lacks field"):
        T.parse_table(msg, T.ASSIGNMENT_FIELDS)
    msg.layout.dim[0].label = "rows"
    with pytest.raises(T.TopicError, match="not a field x destination"):
        T.parse_table(msg)
    obs = simplified.floor().reset(0, 0)
    with pytest.raises(T.TopicError, match="20 destinations, the floor info says 120"):
        T.observation_from_table(T.parse_table(T.state_msg(obs, 0)), large_scale.config.floor)


def _state_after_one_step(scenario):
    """A state table (field -> row) of a floor that has assigned some chutes."""
    floor = scenario.floor()
    floor.reset(0, 3)
    floor.step((np.arange(scenario.config.floor.n_destinations) < 4).astype(np.int64))  # a chute each for 0-3
    obs = floor.observe()
    assert obs.chutes_assigned.sum() == 4
    return {k: v.copy() for k, v in T.parse_table(T.state_msg(obs, 2), T.STATE_FIELDS).items()}


def _set_row(value):
    def change(table):
        table["chutes_assigned"][:] = 0  # keep the chute total consistent for budget changes
        table["chutes_available"][:] = value
    return change


def _set(field, index, value):
    def change(table):
        table[field][index] = value
    return change


def _set_all(field, value):
    def change(table):
        table[field][:] = value
    return change


# (what is wrong, how to break a good state, what the error must say); the simplified floor: 20 destinations,
# 10 chutes, 10 steps
BAD_STATES = [
    ("negative budget", _set_row(-5), "chutes_available is -5 at destination 0; it must be in 0..10"),
    ("budget over the floor's chutes", _set_row(11), "chutes_available is 11 at destination 0; it must be in 0..10"),
    ("budget not constant", lambda t: _set("chutes_available", 3, t["chutes_available"][0] + 1)(t),
     "chutes_available must be the same for every destination: .* at destination 3"),
    ("step not constant", _set("step", 7, 4), "step must be the same for every destination: 1 at destination 0, 4"),
    ("step -1", _set_all("step", -1), "step is -1 at destination 0; it must be in 0..9"),
    ("step past the day", _set_all("step", 500), "step is 500 at destination 0; it must be in 0..9"),
    ("day -3", _set_all("day", -3), "day is -3 at destination 0; it must be >= 0"),
    ("closed 2", _set("closed", 5, 2), "closed is 2 at destination 5; it must be in 0..1"),
    ("negative recirculation", _set("recirculated_total", 2, -1), "recirculated_total is -1 at destination 2"),
    ("negative last recirculation", _set("recirculated_last", 2, -4), "recirculated_last is -4 at destination 2"),
    ("negative load", _set("vehicle_load", 9, -7), "vehicle_load is -7 at destination 9"),
    ("negative steps to departure", _set("steps_to_departure", 0, -2), "steps_to_departure is -2 at destination 0"),
    ("negative chutes", _set("chutes_assigned", 1, -1), "chutes_assigned is -1 at destination 1"),
    ("chutes do not add up", lambda t: _set("chutes_assigned", 0, t["chutes_assigned"][0] + 1)(t),
     "chutes_available is .* and chutes_assigned sum to .*: together they must be the floor's 10 chutes"),
]


@pytest.mark.parametrize("what, change, error", BAD_STATES, ids=[c[0] for c in BAD_STATES])
def test_a_state_that_breaks_the_contract_or_the_floor_is_refused_naming_field_and_value(
        simplified, what, change, error):
    cfg = simplified.config.floor
    table = _state_after_one_step(simplified)
    T.observation_from_table(table, cfg)  # the good state passes
    change(table)
    with pytest.raises(T.TopicError, match=error):
        T.observation_from_table(table, cfg)


def test_a_floor_info_without_its_scenario_names_the_missing_key(simplified):
    good = yaml.safe_load(T.floor_info_text(simplified.config, FEATURE_NAMES, simplified.groups.labels, {}))
    no_scenario = {k: v for k, v in good.items() if k != "scenario"}
    with pytest.raises(T.TopicError, match="floor info has no 'scenario' key"):
        T.scenario_from_info(T.parse_floor_info(yaml.safe_dump(no_scenario)))
    with pytest.raises(T.TopicError, match="'scenario' = 'simplified', not a mapping"):
        T.scenario_from_info({**good, "scenario": "simplified"})
    no_config = {**good, "scenario": {k: v for k, v in good["scenario"].items() if k != "config"}}
    with pytest.raises(T.TopicError, match="scenario has no 'config' key"):
        T.scenario_from_info(no_config)


def test_floor_info_carries_the_whole_scenario(large_scale):
    text = T.floor_info_text(large_scale.config, FEATURE_NAMES, large_scale.groups.labels, {"seed": 1})
    info = T.parse_floor_info(text)
    assert T.scenario_from_info(info).digest() == large_scale.config.digest()
    with pytest.raises(T.TopicError, match="format"):
        T.parse_floor_info(yaml.safe_dump({"format": "other"}))


def test_recorded_days_come_back_exactly(tmp_path, simplified):
    dates = [dt.date(2025, 1, 6), dt.date(2025, 1, 7)]
    bag = record_days(tmp_path / "b", simplified, dates, group=3)
    days = read_days(bag)
    assert [d.date for d in days] == dates and all(d.group == 4 for d in days)
    floor = simplified.floor()
    pol = ReactivePolicy(simplified.config.floor)
    for rd in days:
        floor.reset_recorded(rd.arrivals)
        obs = floor.observe()
        while not floor.done:
            floor.step(pol.act(obs))
            obs = floor.observe()
        m = floor.metrics().to_dict()
        for k in ("throughput", "recirculation_amount", "arrived"):
            assert m[k] == rd.metrics[k]


def test_offline_groups_by_week_and_seeds_transitions(tmp_path, large_scale):
    dates = [dt.date(2021, 2, 3), dt.date(2024, 11, 20)]  # a Year-1 day and a Year-4 day
    record_days(tmp_path / "b", large_scale, dates, group=0)
    data = load_recorded(tmp_path)  # the bag is found under the directory given
    assert data.scenario.groups.labels == ["Y1 w01-11", "Y4 w43-52"]
    assert week_label(dt.date(2021, 2, 3), large_scale.config) == "Y1 w01-11"
    trs = transitions(data, reward_scale(data.scenario))
    assert len(trs) == 2 * 132
    s, a, r, s2, b2, done, g, kept = trs[0]
    assert s.shape == (120, len(FEATURE_NAMES)) and r.shape == (120,) and not done and trs[131][5]
    np.testing.assert_allclose(data.scenario.groups.probs()[0].sum(), 1.0)


def test_a_grouping_file_overrides_the_week_rule(tmp_path, simplified):
    record_days(tmp_path / "b", simplified, [dt.date(2025, 1, 6), dt.date(2025, 1, 7)])
    g = tmp_path / "groups.yaml"
    g.write_text("2025-01-06: monday\n2025-01-07: tuesday\n")
    data = load_recorded(tmp_path / "b", grouping=g)
    assert data.scenario.groups.labels == ["monday", "tuesday"]
    g.write_text("2025-01-06: monday\n")
    with pytest.raises(Exception, match="no group for 2025-01-07"):
        load_recorded(tmp_path / "b", grouping=g)


def test_one_bad_bag_is_skipped_unless_strict(tmp_path, simplified):
    record_days(tmp_path / "all" / "good", simplified, [dt.date(2025, 1, 6)])
    bad = tmp_path / "all" / "bad"
    bad.mkdir()
    (bad / "bad_0.mcap").write_bytes(b"not a bag")
    logs = []
    data = load_recorded(tmp_path / "all", log=logs.append)
    assert len(data.days) == 1 and len(data.skipped) == 1 and "bad" in data.skipped[0] and logs
    with pytest.raises(BagError, match="bad"):
        load_recorded(tmp_path / "all", strict=True)
    with pytest.raises(BagError, match="no usable recorded day"):
        load_recorded(bad)


def test_offline_transitions_see_the_previous_steps_induction_as_the_floor_does(tmp_path, simplified):
    """An ``induction`` model trained from bags sees what it would see on the floor: step t's features carry step
    t - 1's recorded induction (zeros at step 0), feature for feature equal to the in-process observation."""
    from chute_mapper.learning.observation import INDUCTION_FEATURE, training_observation

    record_days(tmp_path / "b", simplified, [dt.date(2025, 1, 6)], group=2)
    data = load_recorded(tmp_path)
    obs_set = training_observation("induction", simplified.name)
    assert obs_set.names[-1] == INDUCTION_FEATURE
    trs = transitions(data, reward_scale(data.scenario), obs_set)
    floor, pol = simplified.floor(), ReactivePolicy(simplified.config.floor)
    floor.reset_recorded(data.days[0].arrivals)
    obs = floor.observe()
    for t in range(simplified.config.floor.n_steps):
        np.testing.assert_array_equal(trs[t][0], obs_set.features(obs))
        floor.step(pol.act(obs))
        obs = floor.observe()
    k = simplified.config.floor.chute_capacity
    assert not trs[0][0][:, -1].any()
    np.testing.assert_allclose(trs[5][0][:, -1], data.days[0].arrivals[4] / k, rtol=1e-6)
    assert trs[5][0][:, -1].sum() > 0
