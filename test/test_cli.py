import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from chute_mapper.cli import build_parser, main
from sim_node.config import DEFAULT_SCENARIO, SCENARIO_HELP

ROOT = Path(__file__).resolve().parents[1]


def test_simulate_prints_per_day_and_mean(capsys):
    args = [
        "simulate", "--scenario", "simplified", "--policy", "reactive",
        "--group", "2", "--days", "2", "--seed", "3",
    ]
    assert main(args) == 0
    out = capsys.readouterr().out
    assert "group 2 (mu=-3)" in out
    lines = out.splitlines()
    assert any(line.strip().startswith("0 ") for line in lines)
    assert any(line.strip().startswith("mean") for line in lines)


def test_simulate_json_matches_in_process_run(capsys, simplified):
    from chute_mapper.mapping.baselines import ReactivePolicy
    from chute_mapper.mapping.runner import simulate

    args = [
        "simulate", "--scenario", "simplified", "--policy", "reactive",
        "--group", "5", "--days", "2", "--seed", "9", "--json",
    ]
    assert main(args) == 0
    out = json.loads(capsys.readouterr().out)
    ref = simulate(simplified.floor(), ReactivePolicy(simplified.config.floor), 4, 2, 9)
    assert out["group"] == 5 and out["policy"] == "reactive"
    assert out["days"] == [d.to_dict() for d in ref.days]
    assert out["mean"]["recirculation_rate"] == pytest.approx(ref.mean()["recirculation_rate"])


def test_static_with_a_year_forecast(capsys):
    args = [
        "simulate", "--scenario", "large_scale", "--policy", "static",
        "--forecast", "year4", "--group", "1", "--json",
    ]
    assert main(args) == 0
    assert json.loads(capsys.readouterr().out)["forecast"] == "year4"


@pytest.mark.parametrize(
    "args, words",
    [
        (["--scenario", "simplified", "--group", "10"], ["group 10", "1..9"]),
        (["--scenario", "nowhere.yaml"], ["nowhere.yaml"]),
        (["--policy", "static", "--forecast", "year7"], ["year7"]),
    ],
)
def test_bad_input_is_one_line_not_a_traceback(capsys, args, words):
    assert main(["simulate", *args]) == 2
    err = capsys.readouterr().err
    assert "Traceback" not in err and err.startswith("chute-mapper: error:")
    for w in words:
        assert w in err


def test_console_script_is_installed():
    from launch_scripts.processes import find_executable

    exe = find_executable("chute-mapper")  # the venv's (make venv), or a colcon workspace's lib/chute_mapper
    env = dict(os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST")
    r = subprocess.run(
        [str(exe), "simulate", "--days", "1", "--json"], capture_output=True, text=True, env=env, timeout=120
    )
    assert r.returncode == 0, r.stderr
    assert json.loads(r.stdout)["scenario"] == DEFAULT_SCENARIO


def test_evaluate_table_shows_rate_throughput_and_amount_as_the_json_does(capsys):
    args = [
        "evaluate", "--model", "default", "--policy", "reactive", "--scenario", "simplified",
        "--groups", "1,2", "--days", "1", "--seeds", "0",
    ]
    assert main(args + ["--json"]) == 0
    ev = json.loads(capsys.readouterr().out)
    assert main(args) == 0
    rows = {
        line.split()[0]: line for line in capsys.readouterr().out.splitlines() if line.split()[:1] in (["1"], ["2"])
    }
    for policy in ev["policies"].values():
        for g in policy["groups"]:
            cell = f"{100 * g['recirculation_rate']:.2f} ({g['throughput']:>8.0f}, {g['recirculation_amount']:>7.0f})"
            assert cell in rows[str(g["group"])], (cell, rows)


def _subcommands(parser):
    """(name, parser) of every command and bag subcommand."""
    import argparse

    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            for name, sub in action.choices.items():
                yield name, sub
                yield from ((f"{name} {n}", p) for n, p in _subcommands(sub))


def test_top_help_is_a_plain_summary_and_one_line_per_command(monkeypatch):
    monkeypatch.setenv("COLUMNS", "80")
    text = build_parser().format_help()
    assert "``" not in text and ":mod:" not in text
    summary = text.split("\n\n")[1]
    assert summary.startswith("Chute mapping for a robotic sortation floor") and len(summary.split()) > 20
    rows = [x for x in text.split("\ncommands:\n", 1)[1].splitlines() if x.strip()]
    assert rows[0].strip() == "COMMAND"
    names = ["simulate", "train", "evaluate", "history", "tune-reactive", "shift-calibrate", "shift", "bag"]
    assert [r.split()[0] for r in rows[1:]] == names, rows  # no line of a help that wrapped
    assert all(len(r.split()) > 3 for r in rows[1:]), rows


def test_every_scenario_option_has_help_and_the_one_default():
    from launch_scripts.sim_and_mapper import parse_args

    seen = []
    for name, sub in _subcommands(build_parser()):
        for action in sub._actions:
            if "--scenario" in action.option_strings:
                assert action.default == DEFAULT_SCENARIO and action.help == SCENARIO_HELP, name
                seen.append(name)
    assert seen == ["simulate", "train", "evaluate", "history", "tune-reactive", "shift-calibrate"]
    assert parse_args([]).scenario == DEFAULT_SCENARIO
    launcher_help = subprocess.run(
        [sys.executable, str(ROOT / "launch_scripts" / "sim_and_mapper.py"), "--help"], capture_output=True, text=True,
        env=dict(os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST", COLUMNS="200"), timeout=60,
    ).stdout
    assert "--scenario SCENARIO" in launcher_help and SCENARIO_HELP in launcher_help
