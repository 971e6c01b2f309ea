"""Names, parameters and domains of the nodes, decided without DDS (issue 12, "Names and parameters"): node name =
executable name, relative contract topic names, parameter checks and read-only parameters, the sim's wait for
declared subscribers, ROS_DOMAIN_ID, and the launcher's relay of node warnings."""

from __future__ import annotations

import io
import re
from pathlib import Path

import pytest

from chute_mapper.ros.params import MAPPER_PARAMS, RECORDER_PARAMS
from launch_scripts.processes import LogRelay, choose_domain, notable
from sim_node import topics as T
from sim_node.params import SIM_PARAMS, rejection
from sim_node.readiness import missing_subscribers, qualified_node

ROOT = Path(__file__).resolve().parents[1]
TABLES = {"sim_node": SIM_PARAMS, "mapper_node": MAPPER_PARAMS, "recorder": RECORDER_PARAMS}


# ------------------------------------------------------------------------------------------ node names
def _console_scripts() -> dict[str, str]:
    text = (ROOT / "setup.py").read_text()
    return dict(re.findall(r'"(\w+) = ([\w.]+):main"', text))


def test_every_node_is_named_after_its_executable():
    """A params file keyed by the executable's name (``mapper_node:``) applies only if the node has that name."""
    import importlib

    scripts = _console_scripts()
    assert set(TABLES) <= set(scripts)
    for exe in TABLES:
        module = importlib.import_module(scripts[exe])
        assert module.NODE_NAME == exe, f"{scripts[exe]} names its node {module.NODE_NAME!r}, its executable is {exe}"


# ------------------------------------------------------------------------------------------ topic names
def test_contract_topics_are_relative_but_clock_stays_absolute():
    assert T.relative(T.FLOOR_STATE) == "floor/state" and T.relative(T.ASSIGNMENT) == "chute_assignment"
    assert T.relative(T.START_DAY_SERVICE) == "sim/start_day"
    assert T.relative(T.CLOCK) == "/clock"
    assert all(not T.relative(t).startswith("/") for t in T.TYPES if t != T.CLOCK)


def test_the_default_namespace_gives_todays_absolute_names_so_bags_keep_their_topics():
    assert [T.resolve(t) for t in T.RECORDED] == list(T.RECORDED)
    assert T.resolve(T.FLOOR_STATE) == "/floor/state"


def test_a_namespace_moves_every_topic_but_clock():
    assert T.resolve(T.FLOOR_STATE, "/site1") == "/site1/floor/state"
    assert T.resolve(T.START_DAY_SERVICE, "/a/b/") == "/a/b/sim/start_day"
    assert T.resolve(T.CLOCK, "/site1") == "/clock"
    with pytest.raises(T.TopicError, match="'site1' must be absolute"):
        T.resolve(T.FLOOR_STATE, "site1")


def test_contract_topic_reads_either_spelling_and_names_the_contract_when_unknown():
    assert T.contract_topic("floor/state") == T.contract_topic("/floor/state") == T.FLOOR_STATE
    assert T.contract_topic("clock") == T.CLOCK
    with pytest.raises(T.TopicError, match=r"'floor/nope' is not a topic of the contract \(/clock, floor/info"):
        T.contract_topic("floor/nope")


# ------------------------------------------------------------------------------------------ parameters
def test_every_parameter_has_a_description_and_a_default_its_check_accepts():
    for node, table in TABLES.items():
        for name, spec in table.items():
            assert len(spec.description) > 10, f"{node}.{name}"
            assert rejection(table, name, spec.default) is None, f"{node}.{name} rejects its own default"


@pytest.mark.parametrize("table, name, value, why", [
    (MAPPER_PARAMS, "solver", "simplex", "parameter solver = 'simplex': must be one of dp, ortools"),
    (MAPPER_PARAMS, "model", "/nonexistent", "parameter model = '/nonexistent': must be default"),
    (MAPPER_PARAMS, "torch_threads", 0, "parameter torch_threads = 0: must be >= 1"),
    (SIM_PARAMS, "assignment_timeout_s", -1.0, "parameter assignment_timeout_s = -1.0: must be > 0"),
    (SIM_PARAMS, "step_period_s", 0.0, "parameter step_period_s = 0.0: must be > 0"),
    (SIM_PARAMS, "wait_for_mapper_s", -0.5, "parameter wait_for_mapper_s = -0.5: must be >= 0"),
    (SIM_PARAMS, "mode", "fast", "parameter mode = 'fast': must be one of lockstep, realtime"),
    (SIM_PARAMS, "source", "bag", "parameter source = 'bag': must be one of group, history"),
    (SIM_PARAMS, "fallback", "static", "parameter fallback = 'static': must be one of reactive, none"),
    (SIM_PARAMS, "scenario", "nowhere.yaml", "parameter scenario = 'nowhere.yaml': must be a preset"),
    (SIM_PARAMS, "group", 0, "parameter group = 0: must be >= 1"),
    (SIM_PARAMS, "days", -1, "parameter days = -1: must be >= 0"),
    (SIM_PARAMS, "start_date", "06/01/2025", "parameter start_date = '06/01/2025': must be an ISO date"),
    (SIM_PARAMS, "history_dates", ["2021-01-04", "monday"], "'monday' is not one"),
    (SIM_PARAMS, "wait_for_subscribers", ["rec order"], "'rec order' is not one"),
    (RECORDER_PARAMS, "flush_period_s", -1.0, "parameter flush_period_s = -1.0: must be >= 0.1"),
    (RECORDER_PARAMS, "flush_period_s", 0.0, "parameter flush_period_s = 0.0: must be >= 0.1"),  # would burn a core
    (RECORDER_PARAMS, "output", "/etc/passwd", "parameter output = '/etc/passwd': /etc/passwd exists and is not a"),
    (RECORDER_PARAMS, "topics", ["floor/nope"], "'floor/nope' is not a topic of the contract"),
    (RECORDER_PARAMS, "topics", [], "must name at least one topic"),
])
def test_a_bad_value_is_refused_with_a_reason_naming_the_parameter_and_the_value(table, name, value, why):
    reason = rejection(table, name, value)
    assert reason is not None and why in reason and "\n" not in reason


@pytest.mark.parametrize("table, name, value", [
    (MAPPER_PARAMS, "solver", "ortools"), (MAPPER_PARAMS, "model", str(ROOT / "chute_mapper/models/simplified")),
    (SIM_PARAMS, "scenario", "simplified"), (SIM_PARAMS, "scenario", str(ROOT / "sim_node/scenarios/simplified.yaml")),
    (SIM_PARAMS, "history_dates", ["2021-01-04", ""]), (SIM_PARAMS, "wait_for_subscribers", ["recorder", "/site1/rec"]),
    (SIM_PARAMS, "wait_for_mapper_s", 0.0), (RECORDER_PARAMS, "topics", ["floor/state", "/clock", "/floor/info"]),
])
def test_a_good_value_is_accepted(table, name, value):
    assert rejection(table, name, value) is None


def test_only_the_start_up_value_of_a_read_only_parameter_counts():
    assert rejection(MAPPER_PARAMS, "solver", "ortools", at_startup=True) is None
    why = rejection(MAPPER_PARAMS, "solver", "ortools", at_startup=False)
    assert why.startswith("parameter solver is read-only: only its start-up value counts")
    assert rejection(MAPPER_PARAMS, "torch_threads", 4, at_startup=False) is None  # writable: takes effect at once
    assert rejection(MAPPER_PARAMS, "torch_threads", 0, at_startup=False) == "parameter torch_threads = 0: must be >= 1"


def test_read_only_where_only_start_up_counts():
    assert {n for n, s in MAPPER_PARAMS.items() if not s.read_only} == {"torch_threads"}
    assert {n for n, s in SIM_PARAMS.items() if not s.read_only} == {
        "wait_for_mapper_s", "wait_for_subscribers", "wait_for_subscribers_s", "exit_when_done"}
    assert all(s.read_only for s in RECORDER_PARAMS.values())


def test_a_wrong_type_is_refused_not_raised():
    assert "must be of the type of its default (float)" in rejection(SIM_PARAMS, "assignment_timeout_s", "soon")


def test_parameters_not_in_the_table_are_not_its_to_judge():
    assert rejection(MAPPER_PARAMS, "use_sim_time", True, at_startup=False) is None


def test_docs_list_every_parameter_of_every_node():
    text = (ROOT / "docs" / "topics.md").read_text()
    params = text[text.index("## Parameters"):]
    for node, table in TABLES.items():
        for name in table:
            assert f"`{name}`" in params, f"docs/topics.md does not list {node}'s parameter {name}"


# ------------------------------------------------------------------------------------------ declared subscribers
STATE = "/floor/state"


def test_a_declared_subscriber_must_be_on_floor_state_and_every_subscription_matched():
    graph = {STATE: ["/mapper_node"], "/floor/outcome": []}
    assert missing_subscribers([""], "/", STATE, graph, {STATE: 1}) == []  # nothing declared: the mapper only
    assert missing_subscribers(["recorder"], "/", STATE, graph, {STATE: 1}) == [
        "/recorder is not subscribed to /floor/state"]
    graph = {STATE: ["/mapper_node", "/recorder"], "/floor/outcome": ["/recorder"]}
    assert missing_subscribers(["recorder"], "/", STATE, graph, {STATE: 2, "/floor/outcome": 0}) == [
        "/floor/outcome: 0 of 1 subscriptions matched"]
    assert missing_subscribers(["recorder"], "/", STATE, graph, {STATE: 2, "/floor/outcome": 1}) == []


def test_declared_subscribers_are_read_in_the_sims_namespace_unless_fully_qualified():
    state = "/site1/floor/state"
    graph = {state: ["/site1/recorder", "/recorder"]}
    assert missing_subscribers(["recorder"], "/site1", state, graph, {state: 2}) == []
    assert missing_subscribers(["/site2/recorder"], "/site1", state, graph, {state: 2}) == [
        "/site2/recorder is not subscribed to /site1/floor/state"]
    assert qualified_node("recorder", "/") == "/recorder" and qualified_node("/x/rec", "/site1") == "/x/rec"


# ------------------------------------------------------------------------------------------ domains
def test_the_domain_is_the_given_one_else_ros_domain_id_else_random():
    assert choose_domain(7, {"ROS_DOMAIN_ID": "9"}) == 7
    assert choose_domain(None, {"ROS_DOMAIN_ID": " 9 "}) == 9
    assert choose_domain(None, {"ROS_DOMAIN_ID": "0"}) == 0
    assert all(1 <= choose_domain(None, env) <= 101 for env in ({}, {"ROS_DOMAIN_ID": ""}))


@pytest.mark.parametrize("given, env, why", [
    (None, {"ROS_DOMAIN_ID": "abc"}, "ROS_DOMAIN_ID='abc' is not a domain id"),
    (None, {"ROS_DOMAIN_ID": "233"}, "ROS_DOMAIN_ID=233 is out of range: ROS domain ids are 0-232"),
    (-1, {}, "domain -1 is out of range"),
])
def test_a_bad_domain_is_one_clear_error(given, env, why):
    with pytest.raises(ValueError, match=re.escape(why)):
        choose_domain(given, env)


def test_the_launcher_honours_ros_domain_id(monkeypatch, tmp_path):
    from launch_scripts.sim_and_mapper import make_plan, parse_args, run

    monkeypatch.setenv("ROS_DOMAIN_ID", "42")
    plan = make_plan(parse_args(["--run-dir", str(tmp_path)]))
    assert plan.domain == 42 and plan.env["ROS_DOMAIN_ID"] == "42"
    assert make_plan(parse_args(["--run-dir", str(tmp_path), "--domain", "5"])).domain == 5
    monkeypatch.setenv("ROS_DOMAIN_ID", "300")
    assert run(parse_args(["--run-dir", str(tmp_path)])) == 2  # one error line, before any process starts


# ------------------------------------------------------------------------------------------ the launcher's console
def test_warnings_and_errors_are_the_notable_lines():
    assert notable("[WARN] [1797229528.47] [sim_node]: day 0 step 3: no assignment within 2.000 s")
    assert notable("[ERROR] [1797229528.47] [mapper_node]: refusing a floor state")
    assert notable("mapper_node: error: parameter solver = 'simplex': must be one of dp, ortools")
    assert not notable("[INFO] [1797229528.47] [sim_node]: day 0 done")
    assert not notable("READY sim_node")


class _Proc:
    def __init__(self, name, log_path):
        self.name, self.log_path, self.log_start = name, log_path, 0


def test_the_relay_shows_each_nodes_warnings_once_with_its_name_and_caps_them(tmp_path):
    log = tmp_path / "sim_node.log"
    log.write_text("READY sim_node\n[INFO] [1.0] [sim_node]: day 0 starts\n[WARN] [1.1] [sim_node]: first\n[WARN] [1.")
    out = io.StringIO()
    relay = LogRelay([_Proc("sim_node", log)], out, limit=2)
    relay.poll()
    assert out.getvalue() == "[sim_node] [WARN] [1.1] [sim_node]: first\n"  # the half-written line waits
    with open(log, "a") as f:
        f.write("2] [sim_node]: second\n[ERROR] [1.3] [sim_node]: third\n[WARN] [1.4] [sim_node]: fourth\n")
    relay.poll()
    relay.poll()
    lines = out.getvalue().splitlines()
    assert lines[1] == "[sim_node] [WARN] [1.2] [sim_node]: second"
    assert lines[2] == f"[sim_node] ... further warnings and errors are in {log}" and len(lines) == 3


# ------------------------------------------------------------------------------------------ command lines (issue 13)
def test_a_flag_follows_the_rule_of_the_parameter_it_feeds():
    import argparse

    from sim_node.arguments import argument, int_list
    from sim_node.params import at_least, positive

    seed = argument(int, at_least(0))
    assert seed("3") == 3
    for text, why in (("-1", "must be >= 0, got -1"), ("x", "'x' is not an integer")):
        with pytest.raises(argparse.ArgumentTypeError, match=re.escape(why)):
            seed(text)
    period = argument(float, positive)
    for text, why in (("0", "must be > 0, got 0"), ("nan", "must be a finite number"), ("inf", "finite")):
        with pytest.raises(argparse.ArgumentTypeError, match=why):
            period(text)
    assert int_list(at_least(0))("0,1, 2") == "0,1, 2"
    with pytest.raises(argparse.ArgumentTypeError, match="must be >= 0, got -1"):
        int_list(at_least(0))("0,-1")


def test_an_argparse_error_is_one_line(capsys):
    from sim_node.arguments import OneLineParser, argument
    from sim_node.params import at_least

    p = OneLineParser(prog="tool")
    p.add_argument("--days", type=argument(int, at_least(1)))
    with pytest.raises(SystemExit) as exc:
        p.parse_args(["--days", "0"])
    assert exc.value.code == 2
    assert capsys.readouterr().err == "tool: error: argument --days: must be >= 1, got 0 (see tool --help)\n"


def test_a_directory_to_write_must_not_be_or_lie_under_a_file(tmp_path):
    from sim_node.params import directory_path

    (tmp_path / "f").write_text("x")
    assert directory_path("") is None and directory_path(str(tmp_path / "new" / "deeper")) is None
    assert directory_path(str(tmp_path)) is None  # an existing folder: its program decides (a bag: empty only)
    assert directory_path(str(tmp_path / "f")) == f"{tmp_path / 'f'} exists and is not a directory"
    assert directory_path(str(tmp_path / "f" / "sub")) == f"{tmp_path / 'f'} is a file, not a folder"


def test_the_node_arguments_outside_ros_args_are_the_users():
    from sim_node.node_runtime import split_args

    argv = ["sim_node", "--help", "--ros-args", "-p", "seed:=1", "--params-file", "f.yaml", "--", "extra"]
    assert split_args(argv) == (["--help", "extra"], ["-p", "seed:=1", "--params-file", "f.yaml"])
    assert split_args(["sim_node", "--ros-args", "-p", "a:=1", "--ros-args", "-p", "b:=2"]) == (
        [], ["-p", "a:=1", "-p", "b:=2"])


@pytest.mark.parametrize("node", sorted(TABLES))
def test_help_names_every_parameter_with_its_default_and_description(node):
    from sim_node.node_runtime import help_text

    text = help_text(node, TABLES[node], "``x``: what it does.\n\nMore.")
    assert text.startswith(f"usage: {node} ") and "x: what it does." in text and "More." not in text
    flat = " ".join(text.split())
    for name, spec in TABLES[node].items():
        assert f"{name} (" in flat and f"default {spec.default!r}" in flat
        assert " ".join(spec.description.split()) in flat
