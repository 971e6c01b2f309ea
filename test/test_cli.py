import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from chute_mapper.cli import main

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
        (["--group", "10"], ["group 10", "1..9"]),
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
    exe = Path(sys.executable).parent / "chute-mapper"
    assert exe.exists(), "run `make venv` (pip install -e .) first"
    env = dict(os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST")
    r = subprocess.run(
        [str(exe), "simulate", "--days", "1", "--json"], capture_output=True, text=True, env=env, timeout=120
    )
    assert r.returncode == 0, r.stderr
    assert json.loads(r.stdout)["scenario"] == "simplified"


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
