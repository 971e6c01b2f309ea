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
