"""The same small plan run serially and on a local Ray cluster, side by side on this machine; and what one Ray
task costs on top of its work.

    .venv/bin/python bench/sweep.py [--scenario large_scale] [--episodes 10] [--jobs 4]

It restarts itself inside a private network namespace (loopback only) where the machine allows one, as
``make report`` does (launch_scripts/private_netns.py). Prints wall times; no figure here is asserted anywhere.
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "launch_scripts"))

import private_netns  # noqa: E402

from chute_mapper.learning.training.config import default_train_config  # noqa: E402
from chute_mapper.sweep.engine import run_plan  # noqa: E402
from chute_mapper.sweep.jobs import EvalSpec, Plan, TrainSpec  # noqa: E402


def training_plan(root: Path, scenario: str, jobs: int, episodes: int) -> Plan:
    cfg = default_train_config(scenario).with_overrides(episodes=episodes)
    specs = [TrainSpec(f"marl_seed{s}", "marl", scenario, s, cfg, root / f"marl_seed{s}") for s in range(jobs)]
    return Plan(specs, root / "logs")


def tiny_plan(root: Path, jobs: int) -> Plan:
    """Jobs that do almost nothing (the reactive rule on one day of one group): what is left is overhead."""
    specs = [EvalSpec(f"tiny{i}", "reactive", "simplified", (0,), 1, (i,), root / f"tiny{i}.json") for i in range(jobs)]
    return Plan(specs, root / "logs")


def collection_share(scenario: str, episodes: int) -> tuple[float, float]:
    """CPU seconds of one training run with its gradient updates, and of the same run collecting experience
    only (no update ever starts): whether rollout actors could help depends on the second's share of the first.
    CPU time of this process (torch on one thread), so the share holds even on a busy machine."""
    from chute_mapper.learning.training.groups import EpisodeGroups
    from chute_mapper.learning.training.loop import train_vdn
    from sim_node.scenario import Scenario

    sc = Scenario.load(scenario)
    cfg = default_train_config(scenario).with_overrides(episodes=episodes, eval_every=0)
    groups = EpisodeGroups(list(range(len(sc.groups))))
    t0 = time.process_time()
    train_vdn(sc, cfg, groups, 0, progress=False)
    full = time.process_time() - t0
    never = episodes * sc.config.floor.n_steps + 1
    t0 = time.process_time()
    train_vdn(sc, cfg.with_overrides(learning_starts=never), groups, 0, progress=False)
    return full, time.process_time() - t0


def timed(plan: Plan, engine: str) -> tuple[float, float]:
    """Wall time of the whole plan, and of starting the Ray cluster within it (0 serially)."""
    lines: list[str] = []
    t0 = time.perf_counter()
    results = run_plan(plan, engine, say=lines.append)
    wall = time.perf_counter() - t0
    assert all(r.status == "done" for r in results), [r for r in results if r.status != "done"]
    start = [float(x.split("started in ")[1].split(" s")[0]) for x in lines if "started in" in x]
    return wall, (start[0] if start else 0.0)


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--scenario", default="large_scale")
    p.add_argument("--episodes", type=int, default=10)
    p.add_argument("--jobs", type=int, default=4)
    p.add_argument("--tiny", type=int, default=16)
    args = p.parse_args()
    if private_netns.available() and os.environ.get(private_netns.MARK) != "1":
        cmd = [sys.executable, str(ROOT / "launch_scripts" / "private_netns.py"), "--", sys.executable, *sys.argv]
        return subprocess.run(cmd).returncode
    with tempfile.TemporaryDirectory() as tmp:
        root = Path(tmp)
        serial, _ = timed(training_plan(root / "serial", args.scenario, args.jobs, args.episodes), "serial")
        ray, ray_start = timed(training_plan(root / "ray", args.scenario, args.jobs, args.episodes), "ray")
        tiny_serial, _ = timed(tiny_plan(root / "tiny_serial", args.tiny), "serial")
        tiny_ray, tiny_start = timed(tiny_plan(root / "tiny_ray", args.tiny), "ray")
    print(f"machine: {os.cpu_count()} CPUs; plan: {args.jobs} MARL runs of {args.episodes} {args.scenario} episodes")
    print(f"  serial                  {serial:7.1f} s")
    print(f"  ray (local cluster)     {ray:7.1f} s   (of which {ray_start:.1f} s starting the cluster)")
    print(f"  speed-up serial / ray   {serial / ray:7.2f} x   ({serial / (ray - ray_start):.2f} x without the start)")
    per_task = (tiny_ray - tiny_start - tiny_serial) / args.tiny
    print(f"{args.tiny} near-empty jobs: serial {tiny_serial:.2f} s, ray {tiny_ray:.2f} s "
          f"(cluster start {tiny_start:.1f} s)")
    print(f"  Ray's cost per task beyond the cluster start: {1e3 * per_task:.0f} ms")
    full, collect = collection_share(args.scenario, args.episodes)
    print(f"one {args.scenario} run of {args.episodes} episodes: {full:.1f} CPU s; collecting its experience alone "
          f"(no updates): {collect:.1f} CPU s = {100 * collect / full:.0f} % of it")
    return 0


if __name__ == "__main__":
    sys.exit(main())
