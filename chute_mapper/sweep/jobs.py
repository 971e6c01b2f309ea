"""The jobs of a sweep: training runs and evaluations, described by value so any engine can run them.

A job names its scenario (a preset, loaded where it runs) and carries its typed training config, so it
pickles small and runs the same in this process, in a Ray worker on this machine, or on a cluster node. A
job is *done* when its output is complete (a training run's manifest reads back; an evaluation's JSON
exists); a plan run again runs only the jobs that are not done.
"""

from __future__ import annotations

import contextlib
import json
import time
import traceback
from dataclasses import dataclass, field
from pathlib import Path
from typing import Sequence

from chute_mapper.learning.learned_policy import load_policy, set_torch_threads
from chute_mapper.learning.model_io import ModelError, read_manifest
from chute_mapper.learning.training.config import TrainConfig
from chute_mapper.learning.training.train import TrainJob, run_job
from chute_mapper.mapping.baselines import BASELINES, make_baseline
from chute_mapper.mapping.evaluation import evaluate
from sim_node.scenario import Scenario


@dataclass(frozen=True)
class TrainSpec:
    """One training run (the arguments of ``chute-mapper train``), written to ``out``."""

    name: str  # unique in its plan, e.g. "simplified/seed_0/drmarl_cb"
    algo: str
    scenario: str
    seed: int
    cfg: TrainConfig
    out: Path
    groups: tuple[int, ...] | None = None  # 0-based; None: all
    group_selection: str | None = None
    marl_model: Path | None = None
    cb_model: Path | None = None
    summary_days: int = 0
    command: str = ""
    cost: float = 0.0  # a rough relative size: the engine starts the biggest pending jobs first

    def done(self) -> bool:
        try:
            read_manifest(self.out)
            return True
        except ModelError:
            return False

    def run(self) -> None:
        job = TrainJob(self.algo, Scenario.load(self.scenario), self.cfg, self.seed, Path(self.out),
                       groups=None if self.groups is None else list(self.groups),
                       group_selection=self.group_selection, marl_model=self.marl_model, cb_model=self.cb_model,
                       command=self.command, summary_days=self.summary_days, progress=False)
        run_job(job)


@dataclass(frozen=True)
class EvalSpec:
    """One policy (a model directory or a baseline's name) on groups of a scenario, written as JSON to ``out``."""

    name: str
    policy: str
    scenario: str
    groups: tuple[int, ...]  # 0-based
    days: int
    seeds: tuple[int, ...]
    out: Path
    cost: float = 0.0

    def done(self) -> bool:
        return Path(self.out).is_file()

    def run(self) -> None:
        sc = Scenario.load(self.scenario)
        cfg = sc.config.floor
        pol = (make_baseline(self.policy, cfg, scenario=self.scenario) if self.policy in BASELINES
               else load_policy(self.policy, cfg))
        res = evaluate(sc.floor(), pol, list(self.groups), self.days, list(self.seeds), sc.groups.labels)
        out = Path(self.out)
        out.parent.mkdir(parents=True, exist_ok=True)
        tmp = out.with_name(f".{out.name}.tmp")
        tmp.write_text(json.dumps({"policy": self.policy, "results": [r.to_dict() for r in res]}, indent=1) + "\n")
        tmp.replace(out)  # complete or absent: a killed job leaves no half file that looks done


Job = TrainSpec | EvalSpec


@dataclass(frozen=True)
class JobResult:
    name: str
    status: str  # done | reused | failed
    wall_s: float = 0.0
    error: str = ""  # failed: the exception in one line
    log: str = ""  # where the job's output and traceback are


@dataclass
class Plan:
    """An ordered list of jobs with unique names, and where their logs go."""

    jobs: Sequence[Job]
    log_dir: Path
    reuse: bool = True  # False: run every job again even when its output is complete
    names: list[str] = field(init=False)

    def __post_init__(self):
        self.names = [j.name for j in self.jobs]
        dup = sorted({n for n in self.names if self.names.count(n) > 1})
        if dup:
            raise ValueError(f"a plan's job names must be unique; repeated: {dup}")

    def log_path(self, job: Job) -> Path:
        return Path(self.log_dir) / (job.name.replace("/", "__") + ".log")


def execute(job: Job, log_path: Path, torch_threads: int = 1) -> JobResult:
    """Run one job with its output in ``log_path``: what the serial engine calls here and a Ray task calls there."""
    log_path = Path(log_path)
    log_path.parent.mkdir(parents=True, exist_ok=True)
    set_torch_threads(torch_threads)
    t0 = time.perf_counter()
    with open(log_path, "w") as fh, contextlib.redirect_stdout(fh), contextlib.redirect_stderr(fh):
        try:
            job.run()
        except Exception as exc:  # noqa: BLE001 - a failed job is reported, the others go on
            traceback.print_exc(file=fh)
            first = (str(exc).splitlines() or [""])[0]
            return JobResult(job.name, "failed", time.perf_counter() - t0, f"{type(exc).__name__}: {first}",
                             str(log_path))
    return JobResult(job.name, "done", time.perf_counter() - t0, log=str(log_path))
