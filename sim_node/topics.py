"""The topic contract between the simulator, the mapper and the recorder (documented in docs/topics.md).

Only common_interfaces types. Per-destination tables are ``std_msgs/Int32MultiArray`` with two dimensions,
``field`` x ``destination``; the field dimension's label lists the field names (``field:step,day,...``),
so a message says what each number is, and every table starts with the ``step`` and ``day`` it belongs to.
The assignment carries the (day, step) it answers, so the simulator can detect and ignore stale or
duplicated answers.

Parsing works on any object with the std_msgs attribute names (rclpy messages, or messages decoded by
rosbags from a bag), so replay and offline training do not need a ROS installation.
"""

from __future__ import annotations

import array
import datetime as dt
from typing import Any, Mapping, Sequence

import numpy as np
import yaml

from sim_node.config import FloorConfig, ScenarioConfig, from_mapping
from sim_node.errors import InputError
from sim_node.floor import DayMetrics, FloorObservation

# Topic names. The contract names its topics relative to the node's namespace (``relative``: ``floor/state``),
# so ``-r __ns:=/site1`` moves a node's topics with it (``/site1/floor/state``) and two floors can share a graph.
# The constants are the names resolved in the default namespace ``/``: what the nodes use there, what bags
# recorded there hold, and what the bag readers look up. ``/clock`` is absolute, as ROS has it: a node with
# ``use_sim_time`` reads only ``/clock`` (floors sharing a graph share it; see docs/topics.md, "Namespaces").
CLOCK = "/clock"
FLOOR_INFO = "/floor/info"
FLOOR_STATE = "/floor/state"
FLOOR_INDUCTION = "/floor/induction"
FLOOR_OUTCOME = "/floor/outcome"
DAY_METRICS = "/floor/day_metrics"
ASSIGNMENT = "/chute_assignment"
MAPPER_LATENCY = "/mapper/latency"
MAPPER_INFO = "/mapper/info"
MAPPER_SHIFT = "/mapper/shift"
MAPPER_DAY_REPORT = "/mapper/day_report"
START_DAY_SERVICE = "/sim/start_day"

TYPES = {
    CLOCK: "rosgraph_msgs/msg/Clock",
    FLOOR_INFO: "std_msgs/msg/String",
    FLOOR_STATE: "std_msgs/msg/Int32MultiArray",
    FLOOR_INDUCTION: "std_msgs/msg/Int32MultiArray",
    FLOOR_OUTCOME: "std_msgs/msg/Int32MultiArray",
    DAY_METRICS: "diagnostic_msgs/msg/DiagnosticArray",
    ASSIGNMENT: "std_msgs/msg/Int32MultiArray",
    MAPPER_LATENCY: "std_msgs/msg/Float64MultiArray",
    MAPPER_INFO: "std_msgs/msg/String",
    MAPPER_SHIFT: "std_msgs/msg/Float64MultiArray",
    MAPPER_DAY_REPORT: "diagnostic_msgs/msg/DiagnosticArray",
}
LATCHED = {FLOOR_INFO, MAPPER_INFO, DAY_METRICS, MAPPER_DAY_REPORT}  # transient local: late joiners get the last ones
DAY_TOPICS = frozenset({DAY_METRICS, MAPPER_DAY_REPORT})  # one message a day, latched 100 deep, stamped at its end
RECORDED = (
    CLOCK,
    FLOOR_INFO,
    FLOOR_STATE,
    FLOOR_INDUCTION,
    FLOOR_OUTCOME,
    DAY_METRICS,
    ASSIGNMENT,
    MAPPER_LATENCY,
    MAPPER_INFO,
    MAPPER_SHIFT,
    MAPPER_DAY_REPORT,
)

ABSOLUTE = frozenset({CLOCK})  # names that stay absolute in every namespace


def relative(topic: str) -> str:
    """The name a node gives a contract topic: relative (``floor/state``), resolved in its namespace by rcl;
    ``/clock`` stays absolute."""
    return topic if topic in ABSOLUTE else topic.lstrip("/")


def contract_topic(name: str) -> str:
    """The contract topic (as the constants spell it) that ``name`` denotes: ``floor/state`` and ``/floor/state``
    are both FLOOR_STATE, ``clock`` is ``/clock``; TopicError naming the contract's topics if it is none."""
    full = "/" + name.lstrip("/")
    if full not in TYPES:
        names = ", ".join(relative(t) for t in TYPES)
        raise TopicError(f"{name!r} is not a topic of the contract ({names})")
    return full


def resolve(topic: str, namespace: str = "/") -> str:
    """The fully qualified name of a contract topic (or service) for a node in ``namespace``:
    ``resolve(FLOOR_STATE, "/site1")`` is ``/site1/floor/state``; ``/clock`` is ``/clock`` everywhere."""
    if not namespace.startswith("/"):
        raise TopicError(f"namespace {namespace!r} must be absolute (start with /)")
    if topic in ABSOLUTE:
        return topic
    return f"{namespace.rstrip('/')}/{relative(topic)}"


STATE_FIELDS = (
    "step", "day", "chutes_available", "chutes_assigned", "recirculated_total", "recirculated_last",
    "vehicle_load", "steps_to_departure", "closed",
)
ASSIGNMENT_FIELDS = ("step", "day", "new_chutes")
INDUCTION_FIELDS = ("step", "day", "arrived")
OUTCOME_FIELDS = ("step", "day", "new_chutes", "fallback", "inducted", "sorted", "recirculated", "released")
LATENCY_FIELDS = ("step", "day", "latency_ms", "qnet_ms", "solve_ms")
# mapper/shift: one column per top group (heaviest first), ``group_index`` into mapper/info's shift_monitor.groups
SHIFT_FIELDS = ("step", "day", "group_index", "weight", "deviance", "statistic", "threshold", "out_of_set",
                "flagged_since", "guarded")
SHIFT_COLUMN = "rank"
FIELD_PREFIX = "field:"
INFO_FORMAT = "chute_mapper.floor_info/1"
DAY_START_HOUR = 6  # the simulated floor opens at 06:00 (UTC) of the day's date


class TopicError(InputError):
    """A message does not follow the topic contract; the message says what is wrong."""


# ---------------------------------------------------------------------------------------------- QoS
STEP_DEPTH = 200  # per-step topics: a reader (the recorder) may fall this many messages behind without a loss
RECORDER_DEPTH = 2000


def qos(topic: str, depth: int | None = None, durable: bool = False):
    """rclpy QoS profile of a topic (reliable, keep last; transient local for the latched ones).

    ``depth`` overrides the history depth (the recorder keeps a deeper queue than the nodes). ``durable``: transient
    local for a per-step topic too. Every publisher offers it (it keeps its last ``depth`` messages), and a reader
    that asks for it (the recorder) is sent what was published before it matched the publisher: DDS matches each
    pair of endpoints on its own, so a restarted mapper may answer before the recorder has matched its new
    publisher. The other readers stay volatile (they want only what comes after they joined); a volatile
    publisher outside this contract cannot serve a durable reader (DDS calls them incompatible)."""
    from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

    if topic in LATCHED:
        d = depth or (100 if topic in DAY_TOPICS else 1)
        return QoSProfile(
            depth=d,
            history=HistoryPolicy.KEEP_LAST,
            reliability=ReliabilityPolicy.RELIABLE,
            durability=DurabilityPolicy.TRANSIENT_LOCAL,
        )
    return QoSProfile(
        depth=depth or STEP_DEPTH,
        history=HistoryPolicy.KEEP_LAST,
        reliability=ReliabilityPolicy.RELIABLE,
        durability=DurabilityPolicy.TRANSIENT_LOCAL if durable else DurabilityPolicy.VOLATILE,
    )


def message_class(type_name: str):
    """'std_msgs/msg/Int32MultiArray' -> the rclpy message class."""
    import importlib

    pkg, _, name = type_name.split("/")
    return getattr(importlib.import_module(f"{pkg}.msg"), name)


# ---------------------------------------------------------------------------------------------- time
def day_start_ns(date: dt.date) -> int:
    t = dt.datetime(date.year, date.month, date.day, DAY_START_HOUR, tzinfo=dt.timezone.utc)
    return int(t.timestamp()) * 1_000_000_000


def step_time_ns(date: dt.date, step: int, step_minutes: float) -> int:
    return day_start_ns(date) + int(round(step * step_minutes * 60 * 1e9))


def day_date(sim: Mapping[str, Any], day: int) -> dt.date | None:
    """The date of day ``day`` of a run, from the ``sim`` settings in ``floor/info``: ``start_date`` plus the day
    (source group), or the day's entry of ``history_dates`` (source history); None when the info does not say."""
    try:
        if sim.get("source", "group") == "history":
            dates = [d for d in sim.get("history_dates") or () if d]
            return dt.date.fromisoformat(dates[day]) if 0 <= day < len(dates) else None
        return dt.date.fromisoformat(sim["start_date"]) + dt.timedelta(days=day) if day >= 0 else None
    except (KeyError, TypeError, ValueError, AttributeError):
        return None


def clock_msg(t_ns: int):
    from rosgraph_msgs.msg import Clock

    m = Clock()
    m.clock.sec, m.clock.nanosec = divmod(int(t_ns), 1_000_000_000)
    return m


def clock_ns(msg) -> int:
    return int(msg.clock.sec) * 1_000_000_000 + int(msg.clock.nanosec)


# ---------------------------------------------------------------------------------------------- tables
def table_msg(fields: Sequence[str], columns: Mapping[str, Any], n: int, float64: bool = False,
              column: str = "destination"):
    """A field x destination MultiArray; scalars in ``columns`` fill their whole row. ``column`` labels the second
    dimension (``rank`` for mapper/shift's top groups)."""
    from std_msgs.msg import Float64MultiArray, Int32MultiArray, MultiArrayDimension

    msg = Float64MultiArray() if float64 else Int32MultiArray()
    F = len(fields)
    rows = np.empty((F, n), dtype=np.float64 if float64 else np.int32)
    for i, name in enumerate(fields):
        rows[i] = columns[name]
    msg.layout.dim = [
        MultiArrayDimension(label=FIELD_PREFIX + ",".join(fields), size=F, stride=F * n),
        MultiArrayDimension(label=column, size=n, stride=n),
    ]
    msg.layout.data_offset = 0
    msg.data = array.array("d" if float64 else "i", rows.tobytes())
    return msg


def parse_table(msg, expected: Sequence[str] | None = None) -> dict[str, np.ndarray]:
    """field name -> (n,) array. Checks the layout; with ``expected``, that those fields are present."""
    dims = list(msg.layout.dim)
    if len(dims) != 2 or not dims[0].label.startswith(FIELD_PREFIX):
        raise TopicError(f"not a field x destination table: layout dims {[d.label for d in dims]}")
    names = dims[0].label[len(FIELD_PREFIX):].split(",")
    F, n = int(dims[0].size), int(dims[1].size)
    if len(names) != F:
        raise TopicError(f"the field label names {len(names)} fields but the dimension has size {F}")
    data = np.asarray(msg.data)
    if data.size != F * n + int(msg.layout.data_offset):
        raise TopicError(f"table holds {data.size} numbers, its layout says {F} x {n}")
    rows = data[int(msg.layout.data_offset):].reshape(F, n)
    out = {name: rows[i] for i, name in enumerate(names)}
    if expected is not None:
        missing = [f for f in expected if f not in out]
        if missing:
            raise TopicError(f"table lacks field(s) {missing}; it has {names}")
    return out


def step_day(table: Mapping[str, np.ndarray]) -> tuple[int, int]:
    return int(table["step"][0]), int(table["day"][0])


# ---------------------------------------------------------------------------------------------- floor state
def state_msg(obs: FloorObservation, day: int):
    cols = {
        "step": obs.step, "day": day, "chutes_available": obs.budget, "chutes_assigned": obs.chutes_assigned,
        "recirculated_total": obs.recirculated_total, "recirculated_last": obs.recirculated_last,
        "vehicle_load": obs.vehicle_load, "steps_to_departure": obs.steps_to_departure,
        "closed": obs.closed.astype(np.int32),
    }
    return table_msg(STATE_FIELDS, cols, obs.cfg.n_destinations)


FLOOR_WIDE_FIELDS = ("step", "day", "chutes_available")  # one value for the whole floor, repeated across the row
COUNT_FIELDS = ("chutes_assigned", "recirculated_total", "recirculated_last", "vehicle_load", "steps_to_departure")


def _check_range(table: Mapping[str, np.ndarray], name: str, low: int, high: int | None, why: str = "") -> None:
    row = table[name]
    bad = (row < low) if high is None else (row < low) | (row > high)
    if bad.any():
        i = int(np.flatnonzero(bad)[0])
        allowed = f">= {low}" if high is None else f"in {low}..{high}"
        raise TopicError(f"floor state field {name} is {int(row[i])} at destination {i}; it must be {allowed}{why}")


def validate_state(table: Mapping[str, np.ndarray], cfg: FloorConfig) -> None:
    """Raise TopicError, naming the field and the bad value, when a state table breaks the contract or the floor."""
    n = len(table["step"])
    if n != cfg.n_destinations:
        raise TopicError(f"floor state has {n} destinations, the floor info says {cfg.n_destinations}")
    for name in FLOOR_WIDE_FIELDS:
        row = table[name]
        differs = np.flatnonzero(row != row[0])
        if differs.size:
            i = int(differs[0])
            raise TopicError(f"floor state field {name} must be the same for every destination: "
                             f"{int(row[0])} at destination 0, {int(row[i])} at destination {i}")
    _check_range(table, "step", 0, cfg.n_steps - 1, f" (the day has {cfg.n_steps} steps)")
    _check_range(table, "day", 0, None)
    _check_range(table, "chutes_available", 0, cfg.n_chutes, f" (the floor has {cfg.n_chutes} chutes)")
    for name in COUNT_FIELDS:
        _check_range(table, name, 0, None)
    _check_range(table, "closed", 0, 1)
    assigned, available = int(table["chutes_assigned"].astype(np.int64).sum()), int(table["chutes_available"][0])
    if assigned + available != cfg.n_chutes:
        raise TopicError(f"floor state field chutes_available is {available} and chutes_assigned sum to {assigned}: "
                         f"together they must be the floor's {cfg.n_chutes} chutes")


def observation_from_table(table: Mapping[str, np.ndarray], cfg: FloorConfig) -> FloorObservation:
    """The observation in a state table, after ``validate_state`` (TopicError if the table breaks it)."""
    validate_state(table, cfg)
    return FloorObservation(
        cfg=cfg,
        step=int(table["step"][0]),
        budget=int(table["chutes_available"][0]),
        chutes_assigned=table["chutes_assigned"].astype(np.int64),
        recirculated_total=table["recirculated_total"].astype(np.int64),
        recirculated_last=table["recirculated_last"].astype(np.int64),
        vehicle_load=table["vehicle_load"].astype(np.int64),
        steps_to_departure=table["steps_to_departure"].astype(np.int64),
        closed=table["closed"].astype(bool),
    )


# ---------------------------------------------------------------------------------------------- floor info
def floor_info_text(
    scenario: ScenarioConfig,
    features: Sequence[str],
    groups: Sequence[str],
    sim: Mapping[str, Any],
) -> str:
    return yaml.safe_dump(
        {
            "format": INFO_FORMAT,
            "scenario": {"name": scenario.name, "digest": scenario.digest(), "config": scenario.to_dict()},
            "observation": list(features),
            "groups": list(groups),
            "sim": dict(sim),
        },
        sort_keys=False,
    )


def parse_floor_info(text: str) -> dict[str, Any]:
    try:
        data = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        raise TopicError(f"floor info is not YAML ({exc})") from None
    if not isinstance(data, dict) or data.get("format") != INFO_FORMAT:
        found = data.get("format") if isinstance(data, dict) else None
        raise TopicError(f"floor info format is {found!r}, expected {INFO_FORMAT!r}")
    return data


def scenario_from_info(info: Mapping[str, Any]) -> ScenarioConfig:
    """The scenario in a parsed floor info; TopicError names a missing key (ConfigError: a bad config)."""
    scenario = info.get("scenario")
    if not isinstance(scenario, dict):
        what = "has no 'scenario' key" if scenario is None else f"has 'scenario' = {scenario!r}, not a mapping"
        raise TopicError(f"floor info {what}; it must carry scenario.name, scenario.digest and scenario.config")
    config = scenario.get("config")
    if not isinstance(config, dict):
        what = "has no 'config' key" if config is None else f"has 'config' = {config!r}, not a mapping"
        raise TopicError(f"floor info's scenario {what}; it must carry the scenario's full config")
    return from_mapping(ScenarioConfig, {**config, "source": "/floor/info"}, "/floor/info")


# ---------------------------------------------------------------------------------------------- metrics
def _key_values_msg(name: str, hardware_id: str, message: str, values: Mapping[str, Any], stamp_ns: int,
                    none: str = "None"):
    from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue

    arr = DiagnosticArray()
    arr.header.stamp.sec, arr.header.stamp.nanosec = divmod(int(stamp_ns), 1_000_000_000)
    st = DiagnosticStatus()
    st.level = DiagnosticStatus.OK
    st.name = name
    st.hardware_id = hardware_id
    st.message = message
    st.values = [KeyValue(key=str(k), value=none if v is None else str(v)) for k, v in values.items()]
    arr.status = [st]
    return arr


def day_metrics_msg(metrics: DayMetrics, extra: Mapping[str, Any], stamp_ns: int, scenario_name: str):
    values = {**{k: v for k, v in extra.items()}, **metrics.to_dict()}
    message = f"day {extra.get('day')} ({extra.get('date')}) finished"
    return _key_values_msg("chute_mapper/day_metrics", scenario_name, message, values, stamp_ns)


MAPPER_REPORT_NAME = "chute_mapper/mapper_day_report"
MAPPER_REPORT_TYPES: dict[str, Any] = {
    **dict.fromkeys(("day", "steps_observed", "decisions", "guard_decisions", "switches", "flagged_at",
                     "guard_from", "induction_missing"), int),
    **dict.fromkeys(("statistic_max", "threshold"), float),
    "complete": lambda text: _flag(text),
}


def mapper_day_report_msg(values: Mapping[str, Any], stamp_ns: int, scenario_name: str):
    """``mapper/day_report``: the mapper's record of a day (its shift monitor and guard: docs/topics.md) as key/value
    pairs, stamped like the day's metrics; a None value is sent as an empty string."""
    message = f"day {values.get('day')}: {values.get('switches', 0)} guard switch(es)"
    return _key_values_msg(MAPPER_REPORT_NAME, scenario_name, message, values, stamp_ns, none="")


def parse_mapper_day_report(msg) -> dict[str, Any]:
    """The values of a ``mapper/day_report`` message, typed (MAPPER_REPORT_TYPES; an empty value is None)."""
    return _parse_key_values(msg, MAPPER_REPORT_TYPES, "mapper day report", empty_is_none=True)


def _parse_key_values(msg, types: Mapping[str, Any], what: str, empty_is_none: bool = False) -> dict[str, Any]:
    """The first status's key/value pairs, each converted by ``types`` (str when absent); a value that does not
    convert is kept as its text; integers may be written as floats ("3.0")."""
    if not msg.status:
        raise TopicError(f"{what} message has no status")
    out: dict[str, Any] = {}
    for kv in msg.status[0].values:
        conv = types.get(kv.key, str)
        if empty_is_none and kv.value == "":
            out[kv.key] = None
            continue
        try:
            out[kv.key] = conv(kv.value) if conv is not int else int(float(kv.value))
        except ValueError:
            out[kv.key] = kv.value
    return out


METRIC_TYPES = {
    f: int
    for f in (
        "arrived",
        "throughput",
        "recirculation_amount",
        "missed_departure",
        "unsorted_end",
        "chutes_assigned",
        "chute_releases",
        "fallback_steps",
        "day",
        "group",
        "seed",
        "stale_assignments",
        "duplicate_assignments",
        "malformed_assignments",
        "infeasible_assignments",
        "missing_assignments",
        "steps_run",
    )
}
METRIC_TYPES.update(
    {f: float for f in ("recirculation_rate", "total_reward", "round_trip_p50_ms", "round_trip_p99_ms", "day_wall_s")}
)


def _flag(text: str) -> bool:
    return text.strip().lower() in ("true", "1")


METRIC_TYPES["aborted"] = _flag  # the day was stopped before its last step (older bags lack the key)


def parse_day_metrics(msg) -> dict[str, Any]:
    return _parse_key_values(msg, METRIC_TYPES, "day metrics")


def metrics_from_dict(d: Mapping[str, Any]) -> DayMetrics:
    from dataclasses import fields

    return DayMetrics(**{f.name: d[f.name] for f in fields(DayMetrics)})
