"""Run a plan of jobs: one after the other (``serial``), or as Ray tasks (``ray``, the default).

Ray: a local cluster started here with as many CPUs as the machine has, or an existing one joined with
``--ray-address HOST:PORT`` (or ``RAY_ADDRESS``). Each job is a task with ``num_cpus=1`` and torch on one
thread; at most as many run at once as the cluster has CPUs, so a job printed as running is running. A
failed job is reported with its error and log and the others go on; a finished job (complete output) is
reused unless the plan says otherwise. Pending jobs start biggest first (their ``cost``), so a long job does
not start last and leave the other CPUs idle. Usage stats are always off (``RAY_USAGE_STATS_ENABLED=0``).

On machines that forbid traffic to their own non-loopback address, start the local cluster inside a private
network namespace: ``launch_scripts/private_netns.py`` (docs/sweeps.md, ../shared/notes/ray.md).
"""

from __future__ import annotations

import argparse
import os
import shutil
import tempfile
import time
from typing import Callable

from chute_mapper.sweep.jobs import Job, JobResult, Plan, execute

ENGINES = ("ray", "serial")


class SweepError(RuntimeError):
    """Jobs of a plan failed; the message lists them with their errors and logs."""


def add_engine_arguments(p: argparse.ArgumentParser) -> None:
    g = p.add_argument_group("where the training runs (docs/sweeps.md)")
    g.add_argument("--serial", action="store_true", help="run the jobs one after the other in this process")
    g.add_argument("--ray-address", default=os.environ.get("RAY_ADDRESS"), metavar="HOST:PORT",
                   help="join this Ray cluster (default: $RAY_ADDRESS, else a local one with every CPU)")
    g.add_argument("--ray-cpus", type=int, default=None, help="CPUs of the local Ray cluster (default: all)")


def run_plan(plan: Plan, engine: str = "ray", address: str | None = None, num_cpus: int | None = None,
             say: Callable[[str], None] = print) -> list[JobResult]:
    """Run every job of ``plan`` that is not done; one progress line per job and state. Results in plan order."""
    if engine not in ENGINES:
        raise ValueError(f"engine must be one of {ENGINES}, got {engine!r}")
    n = len(plan.jobs)
    results: dict[str, JobResult] = {}
    pending = []
    for i, job in enumerate(plan.jobs):
        if plan.reuse and job.done():
            results[job.name] = JobResult(job.name, "reused", log=str(plan.log_path(job)))
            say(f"sweep [{i + 1}/{n}] reused {job.name}")
        else:
            pending.append(job)
    pending.sort(key=lambda j: -j.cost)  # biggest first: the last job to start is a short one (stable for ties)
    for job in pending:
        say(f"sweep [{plan.names.index(job.name) + 1}/{n}] queued {job.name}")
    runner = _run_serial if engine == "serial" else _run_ray
    for res in runner(plan, pending, address, num_cpus, say):
        results[res.name] = res
    return [results[name] for name in plan.names]


def check(results: list[JobResult]) -> None:
    failed = [r for r in results if r.status == "failed"]
    if failed:
        raise SweepError(f"{len(failed)} of {len(results)} job(s) failed: "
                         + "; ".join(f"{r.name}: {r.error} (log: {r.log})" for r in failed))


def _line(plan: Plan, job: Job, state: str, res: JobResult | None = None) -> str:
    head = f"sweep [{plan.names.index(job.name) + 1}/{len(plan.jobs)}] {state} {job.name}"
    if res is None:
        return f"{head} (log: {plan.log_path(job)})"
    if res.status == "failed":
        return f"{head} after {res.wall_s:.1f} s: {res.error} (log: {res.log})"
    return f"{head} in {res.wall_s:.1f} s"


def _run_serial(plan: Plan, jobs: list[Job], address, num_cpus, say):
    for job in jobs:
        say(_line(plan, job, "running"))
        res = execute(job, plan.log_path(job))
        say(_line(plan, job, res.status, res))
        yield res


def _ray_init(address: str | None, num_cpus: int | None):
    os.environ["RAY_USAGE_STATS_ENABLED"] = "0"
    import ray

    common = {"include_dashboard": False, "log_to_driver": False, "logging_level": "ERROR"}
    if address:
        ray.init(address=address, **common)
        return ray, None
    temp = tempfile.mkdtemp(prefix="cm_ray_")  # short: Ray's socket paths must fit 107 characters
    ray.init(num_cpus=num_cpus or os.cpu_count(), _temp_dir=temp, **common)
    return ray, temp


def _run_ray(plan: Plan, jobs: list[Job], address, num_cpus, say):
    if not jobs:
        return
    t0 = time.perf_counter()
    ray, temp = _ray_init(address, num_cpus)
    try:
        capacity = max(1, int(ray.cluster_resources().get("CPU", 1)))
        where = f"Ray cluster at {address}" if address else "a local Ray cluster"
        started = time.perf_counter() - t0
        say(f"sweep: {len(jobs)} job(s) on {where} with {capacity} CPU(s) (started in {started:.1f} s)")
        task = ray.remote(num_cpus=1, max_retries=0)(execute)
        queue, running = list(jobs), {}
        while queue or running:
            while queue and len(running) < capacity:
                job = queue.pop(0)
                running[task.remote(job, plan.log_path(job))] = job
                say(_line(plan, job, "running"))
            ready, _ = ray.wait(list(running), num_returns=1)
            for ref in ready:
                job = running.pop(ref)
                try:
                    res = ray.get(ref)
                except ray.exceptions.RayError as exc:  # the worker died (killed, out of memory)
                    first = (str(exc).splitlines() or [""])[0]
                    res = JobResult(job.name, "failed", error=f"{type(exc).__name__}: {first}",
                                    log=str(plan.log_path(job)))
                say(_line(plan, job, res.status, res))
                yield res
    finally:
        ray.shutdown()
        if temp:
            shutil.rmtree(temp, ignore_errors=True)
