"""Recorded days: what a bag says about each simulated day, read without ROS.

A day is complete when the bag holds its floor info, one induction and one outcome table for every step,
and its day metrics; states and assignments are read when present, and so are the mapper's shift monitor readings
(``mapper/shift``) and its day report (``mapper/day_report``: the guard's switches that day), which bags recorded
before issue 11 lack. This is what closed-loop replay and
offline training work from.
"""

from __future__ import annotations

import datetime as dt
from collections import defaultdict
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from chute_mapper.bag.bagfile import BagError, messages, qos_profile
from sim_node import topics as T
from sim_node.config import ScenarioConfig


def bag_qos(topic: str) -> dict:
    """The QoS a contract topic's publishers offer (sim_node.topics.qos, durable) in rosbag2's metadata layout: what
    ``ros2 bag play`` offers in turn, so the recorder can record a played bag."""
    if topic in T.LATCHED:
        return qos_profile(durability="transient_local", depth=100 if topic in T.DAY_TOPICS else 1)
    return qos_profile(durability="transient_local", depth=T.STEP_DEPTH)


@dataclass
class RecordedDay:
    bag: Path
    day: int
    date: dt.date
    group: int | None  # 1-based, as the simulator reported it
    scenario: ScenarioConfig
    arrivals: np.ndarray  # (T, D)
    applied: np.ndarray  # (T, D) new chutes applied (the mapper's or the fallback's)
    fallback: np.ndarray  # (T,) bool
    recirculated: np.ndarray  # (T, D)
    released: np.ndarray  # (T, D) bool: the destination's chutes were released at the end of the step
    states: dict[int, dict[str, np.ndarray]] = field(default_factory=dict)  # step -> state table
    assignments: dict[int, np.ndarray] = field(default_factory=dict)  # step -> mapper's new chutes
    metrics: dict[str, Any] = field(default_factory=dict)
    shift: dict[int, dict[str, np.ndarray]] = field(default_factory=dict)  # step -> the mapper's mapper/shift table
    mapper_report: dict[str, Any] | None = None  # the mapper's mapper/day_report (None: not recorded)

    @property
    def guard_switches(self) -> int | None:
        """Times the mapper's guard took over that day (None: the bag has no mapper day report)."""
        return None if self.mapper_report is None else int(self.mapper_report.get("switches") or 0)


def read_days(bag: str | Path) -> list[RecordedDay]:
    """Every complete day in a bag; a bag without one raises BagError naming it."""
    bag = Path(bag)
    info = None
    induction: dict[int, dict[int, np.ndarray]] = defaultdict(dict)
    outcome: dict[int, dict[int, dict]] = defaultdict(dict)
    states: dict[int, dict[int, dict]] = defaultdict(dict)
    assign: dict[int, dict[int, np.ndarray]] = defaultdict(dict)
    metrics: dict[int, dict] = {}
    shift: dict[int, dict[int, dict]] = defaultdict(dict)
    reports: dict[int, dict] = {}
    try:
        wanted = [T.FLOOR_INFO, T.FLOOR_INDUCTION, T.FLOOR_OUTCOME, T.FLOOR_STATE, T.ASSIGNMENT, T.DAY_METRICS,
                  T.MAPPER_SHIFT, T.MAPPER_DAY_REPORT]
        for topic, _, _, msg in messages(bag, wanted):
            if topic == T.FLOOR_INFO:
                info = info or T.parse_floor_info(msg.data)
                continue
            if topic in T.DAY_TOPICS:
                m = T.parse_day_metrics(msg) if topic == T.DAY_METRICS else T.parse_mapper_day_report(msg)
                (metrics if topic == T.DAY_METRICS else reports)[int(m["day"])] = m
                continue
            table = T.parse_table(msg)
            step, day = T.step_day(table)
            if topic == T.FLOOR_INDUCTION:
                induction[day][step] = table["arrived"]
            elif topic == T.FLOOR_OUTCOME:
                outcome[day][step] = table
            elif topic == T.FLOOR_STATE:
                states[day][step] = table
            elif topic == T.MAPPER_SHIFT:
                shift[day][step] = table
            else:
                assign[day][step] = table["new_chutes"]
    except T.TopicError as exc:
        raise BagError(f"{bag}: a message breaks the topic contract ({exc})") from None
    if info is None:
        raise BagError(f"{bag}: no /floor/info message, so the floor it recorded is unknown")
    scenario = T.scenario_from_info(info)
    n_steps, D = scenario.floor.n_steps, scenario.floor.n_destinations
    days = []
    for day in sorted(metrics):
        ind, out = induction.get(day, {}), outcome.get(day, {})
        if len(ind) != n_steps or len(out) != n_steps:
            continue  # an incomplete day (the recording started or stopped inside it)
        arrivals = np.stack([ind[t] for t in range(n_steps)]).astype(np.int64)
        if arrivals.shape != (n_steps, D):
            raise BagError(f"{bag}: day {day} has arrivals shaped {arrivals.shape}, the floor is {(n_steps, D)}")
        m = metrics[day]
        days.append(RecordedDay(
            bag=bag, day=day, date=dt.date.fromisoformat(str(m["date"])),
            group=int(m["group"]) if "group" in m else None,
            scenario=scenario, arrivals=arrivals,
            applied=np.stack([out[t]["new_chutes"] for t in range(n_steps)]).astype(np.int64),
            fallback=np.array([bool(out[t]["fallback"][0]) for t in range(n_steps)]),
            recirculated=np.stack([out[t]["recirculated"] for t in range(n_steps)]).astype(np.int64),
            released=np.stack([out[t]["released"] for t in range(n_steps)]).astype(bool),
            states=dict(states.get(day, {})), assignments=dict(assign.get(day, {})), metrics=m,
            shift=dict(shift.get(day, {})), mapper_report=reports.get(day),
        ))
    if not days:
        raise BagError(f"{bag}: no complete recorded day (each needs all {n_steps} steps and its day metrics)")
    return days


def find_bags(path: str | Path) -> list[Path]:
    """A bag directory, or a directory whose subdirectories (any depth) are bags (MCAP or sqlite3)."""
    path = Path(path)
    if (path / "metadata.yaml").is_file() or any(path.glob("*.mcap")):
        return [path]
    if not path.is_dir():
        raise BagError(f"{path}: no such directory")
    bags = sorted({p.parent for p in path.rglob("*.mcap")} | {p.parent for p in path.rglob("metadata.yaml")})
    if not bags:
        raise BagError(f"{path}: no bags (directories with an .mcap file or a metadata.yaml) in it")
    return bags
