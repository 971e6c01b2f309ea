"""Sweeps: the same plan serially and on a local Ray cluster (inside a private network namespace) gives the
same models byte for byte; a failing job is reported and the others finish; a rerun runs only what is missing;
Ray binds nothing but loopback."""

import json
import subprocess
import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).parent))

from chute_mapper.sweep.engine import SweepError, check, run_plan  # noqa: E402
from chute_mapper.sweep.jobs import EvalSpec, Plan  # noqa: E402
from sweep_plans import failing_plan, small_plan  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "launch_scripts"))
import private_netns  # noqa: E402

LOOPBACK = ("0100007F", "0000000000000000FFFF00000100007F", "00000000000000000000000001000000")


def test_a_failing_job_is_reported_with_its_log_and_the_others_finish(tmp_path):
    lines = []
    results = run_plan(failing_plan(tmp_path), "serial", say=lines.append)
    assert [r.status for r in results] == ["failed", "done"]
    bad = results[0]
    assert bad.error.startswith("ModelError: model directory") and "nowhere" in bad.error
    assert "Traceback" in Path(bad.log).read_text()  # the whole story is in the job's log
    assert any(line.startswith("sweep [1/2] failed cb_without_policy") and bad.log in line for line in lines)
    with pytest.raises(SweepError, match="1 of 2 job"):
        check(results)


def test_a_rerun_runs_only_what_is_missing(tmp_path):
    plan = small_plan(tmp_path)
    assert [r.status for r in run_plan(plan, "serial", say=lambda _: None)] == ["done"] * 3
    (tmp_path / "reactive.json").unlink()
    lines = []
    again = run_plan(small_plan(tmp_path), "serial", say=lines.append)
    assert [r.status for r in again] == ["reused", "reused", "done"]
    assert [line.split()[2] for line in lines] == ["reused", "reused", "queued", "running", "done"]


def test_job_names_in_a_plan_are_unique(tmp_path):
    job = EvalSpec("same", "reactive", "simplified", (0,), 1, (0,), tmp_path / "a.json")
    with pytest.raises(ValueError, match="repeated: \\['same'\\]"):
        Plan([job, job], tmp_path)


@pytest.mark.skipif(not private_netns.available(), reason="no private network namespace here (needs root)")
def test_the_private_netns_wrapper_leaves_only_loopback():
    out = subprocess.run([sys.executable, str(ROOT / "launch_scripts" / "private_netns.py"), "--", "cat",
                          "/proc/net/dev"], capture_output=True, text=True, timeout=60)
    assert out.returncode == 0, out.stderr
    interfaces = [line.split(":")[0].strip() for line in out.stdout.splitlines()[2:]]
    assert interfaces == ["lo"] and "loopback only" in out.stderr


@pytest.mark.slow
@pytest.mark.skipif(not private_netns.available(), reason="no private network namespace here (needs root)")
def test_ray_and_serial_train_the_same_models_and_ray_binds_only_loopback(tmp_path):
    driver = [sys.executable, str(ROOT / "launch_scripts" / "private_netns.py"), "--", sys.executable,
              str(ROOT / "test" / "sweep_driver.py"), str(tmp_path)]
    out = subprocess.run(driver, capture_output=True, text=True, timeout=240, cwd=ROOT)
    assert out.returncode == 0, out.stderr[-3000:]
    ray = json.loads((tmp_path / "ray_report.json").read_text())
    assert [r["status"] for r in ray["good"]] == ["done"] * 3
    assert [r["status"] for r in ray["again"]] == ["reused"] * 3
    assert [r["status"] for r in ray["bad"]] == ["failed", "done"] and "ModelError" in ray["bad"][0]["error"]
    assert any(" running marl (log: " in line for line in ray["lines"])

    serial = run_plan(small_plan(tmp_path / "serial"), "serial", say=lambda _: None)
    assert [r.status for r in serial] == ["done"] * 3
    for run in ("marl", "drmarl_random"):
        a = (tmp_path / "ray" / run / "weights.safetensors").read_bytes()
        b = (tmp_path / "serial" / run / "weights.safetensors").read_bytes()
        assert a == b, f"{run}: Ray and serial weights differ"
    assert json.loads((tmp_path / "ray" / "reactive.json").read_text()) == \
        json.loads((tmp_path / "serial" / "reactive.json").read_text())

    assert ray["sockets"], "no socket was seen while Ray ran"
    outside = [s for s in ray["sockets"] if s.split()[1].split(":")[0] not in LOOPBACK]
    assert not outside, f"sockets bound outside loopback: {outside}"


def test_pending_jobs_start_biggest_first(tmp_path):
    jobs = [EvalSpec(f"j{c}", "reactive", "simplified", (0,), 1, (c,), tmp_path / f"j{c}.json", cost=c)
            for c in (1.0, 5.0, 3.0)]
    lines = []
    run_plan(Plan(jobs, tmp_path / "logs"), "serial", say=lines.append)
    assert [line.split()[3] for line in lines if " running " in line] == ["j5.0", "j3.0", "j1.0"]
