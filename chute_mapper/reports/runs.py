"""The training runs the reports keep under --runs: listed as one sweep (so they run in parallel, and an
interrupted build continues where it stopped), and what a finished run recorded."""

from __future__ import annotations

import csv
import datetime as dt
from pathlib import Path

from chute_mapper.learning.model_io import read_manifest
from chute_mapper.learning.training.config import TrainConfig, default_train_config
from chute_mapper.sweep.engine import check, run_plan
from chute_mapper.sweep.jobs import Plan, TrainSpec
from sim_node.scenario import Scenario


class BuildLog:
    """Progress lines to stdout and <runs>/report.log, and the training time behind every run the build used."""

    def __init__(self, path: Path):
        self.path = path
        self.training_s: list[float] = []
        self.reused = 0

    def __call__(self, msg: str) -> None:
        line = f"{dt.datetime.now().isoformat(timespec='seconds')} {msg}"
        print(line, flush=True)
        with open(self.path, "a") as fh:
            fh.write(line + "\n")


def cli_command(algo: str, scenario: Scenario, cfg: TrainConfig, seed: int, out: Path, **kw) -> str:
    """The `chute-mapper train` command line that makes the same run: its manifest records it."""
    flags = {"group_selection": kw.get("group_selection"), "marl_model": kw.get("marl_model"),
             "cb_model": kw.get("cb_model")}
    if "groups" in kw:
        flags["groups"] = ",".join(str(g + 1) for g in kw["groups"])
    cmd = (f"chute-mapper train --algo {algo} --scenario {scenario.name} --seed {seed} --episodes {cfg.episodes} "
           f"--out {out} ") + " ".join(f"--{k.replace('_', '-')} {v}" for k, v in flags.items() if v)
    return cmd.strip()


def _cost(algo: str, scenario: Scenario, cfg: TrainConfig, groups, kw: dict) -> float:
    """Roughly how long a run takes, relative to others (to start the biggest first): agent-steps, times the
    members of a group-specific run, plus the MARL and Q_CB runs DRMARL with Q_CB trains first."""
    f = scenario.config.floor
    steps = cfg.episodes * f.n_steps * f.n_destinations
    if algo == "group-marl":
        return steps * len(groups if groups is not None else scenario.groups)
    if algo == "drmarl" and kw.get("group_selection") in ("cb", "cb_online"):
        return steps * 2 + cfg.cb.episodes * f.n_steps * f.n_destinations
    return float(steps)


class RunSet:
    """The training runs a report needs, run as one sweep.

    The report's code asks for each run by calling the set (``runs("drmarl", sc, cfg, seed, out, ...)``). While
    ``collecting``, a call only lists the run as a sweep job and returns its path; ``sweep()`` then runs the
    jobs that are not finished (in parallel on Ray, or serially) and switches the set to reading: a call then
    returns the finished run and logs the training time behind it.
    """

    def __init__(self, root: Path, log: "BuildLog | None" = None):
        self.root, self.log = Path(root), log
        self.specs: list[TrainSpec] = []
        self.collecting = True

    def __call__(self, algo: str, scenario: Scenario, cfg: TrainConfig, seed: int, out: Path, *,
                 command: str | None = None, **kw) -> Path:
        if self.collecting:
            groups = kw.get("groups")
            self.specs.append(TrainSpec(
                name=Path(out).relative_to(self.root).as_posix(), algo=algo, scenario=scenario.name, seed=seed,
                cfg=cfg, out=Path(out), groups=None if groups is None else tuple(groups),
                group_selection=kw.get("group_selection"),
                command=command or cli_command(algo, scenario, cfg, seed, out, **kw),
                summary_days=0 if algo != "cb" else 1, cost=_cost(algo, scenario, cfg, groups, kw)))
        elif self.log is not None:
            self.log.training_s.append(wall_s(out))
        return out

    def sweep(self, engine: str, address: str | None, retrain: bool, num_cpus: int | None = None) -> None:
        """Run the collected jobs (SweepError if any failed) and switch to reading the finished runs."""
        say = self.log if self.log is not None else print
        plan = Plan(self.specs, self.root / "logs", reuse=not retrain)
        results = run_plan(plan, engine, address, num_cpus, say=say)
        for r in results:
            if r.status == "done":
                say(f"trained {plan.jobs[plan.names.index(r.name)].out} in {r.wall_s:.0f} s")
        if self.log is not None:
            self.log.reused += sum(r.status == "reused" for r in results)
        check(results)
        self.collecting = False


def wall_s(path: Path) -> float:
    """A run's training wall time, including the runs it trained first (DRMARL with Q_CB: MARL and Q_CB)."""
    t = read_manifest(path).training
    return t.wall_s + t.prerequisite_wall_s


def judging_config(scenario: str, run: Path, observation: str) -> TrainConfig:
    """What judges a run's Q_CB: the floor's defaults with the policy's observation and the run's own target
    (gamma, worst case), as it was trained."""
    trained = read_manifest(run).training.config
    return default_train_config(scenario).with_overrides(observation=observation, gamma=trained["gamma"],
                                                         worst_case=trained["worst_case"])


def own_and_prerequisite_s(path: Path) -> tuple[float, float]:
    """A run's own training wall time and that of the runs it trained first, apart."""
    t = read_manifest(path).training
    return t.wall_s, t.prerequisite_wall_s


def simulated_steps(path: Path):
    """The single-group floor steps a run simulated ('' where its manifest has none)."""
    steps = read_manifest(path).training.simulated_steps
    return "" if steps is None else steps


def validation_curve(path: Path, statistic: str = "worst") -> tuple[list[float], list[float]]:
    """Worst-group (or, ``statistic="mean"``, mean) recirculation (%) of the validation runs during training,
    against training wall time."""
    column = f"eval_{statistic}_recirculation_rate"
    xs, ys = [], []
    with open(path / "curves.csv") as fh:
        for row in csv.DictReader(fh):
            if row[column]:
                xs.append(float(row["wall_s"]))
                ys.append(100 * float(row[column]))
    return xs, ys


def good_checkpoints(curves: list[list[float]], margin: float) -> tuple[float, list[int]]:
    """The best validation worst group over ``curves`` (one list of checkpoints per run) and, per run, how many of
    its checkpoints are at most ``margin`` above it: how often that run's training sat at a good policy."""
    best = min(min(c) for c in curves if c)
    return best, [sum(v <= best + margin for v in c) for c in curves]


def member_validation_means(run: Path) -> list[float]:
    """A group-specific run's members: each one's best validation mean recirculation (%), the checkpoint MARL keeps."""
    return [min(validation_curve(member, "mean")[1]) for member in sorted(Path(run).glob("group_*"))]


SETTLED_TAIL = 10  # a run has settled at a good policy when its last this many validation checkpoints are good


def settled(curve: list[float], threshold: float, tail: int = SETTLED_TAIL) -> bool:
    """Whether a run's last ``tail`` validation checkpoints are all at most ``threshold``: training stays at a good
    policy, so its result does not rest on checkpoint selection."""
    return len(curve) >= tail and max(curve[-tail:]) <= threshold


def cb_training_curve(path: Path) -> tuple[list[int], list[float]]:
    """Q_CB's abs error of the chosen group (% of a step's packages) by training episode."""
    with open(path / "cb_curves.csv") as fh:
        rows = list(csv.DictReader(fh))
    return [int(r["episode"]) for r in rows], [float(r["abs_error_pct"]) for r in rows]
