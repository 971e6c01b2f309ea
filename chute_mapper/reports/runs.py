"""The training runs the reports keep under --runs: the reports' one call into the trainer, the reuse of
finished runs (so an interrupted build continues), and what a finished run recorded."""

from __future__ import annotations

import csv
import datetime as dt
import time
from pathlib import Path

from chute_mapper.learning.model_io import read_manifest
from chute_mapper.learning.training.config import TrainConfig
from chute_mapper.learning.training.train import train
from sim_node.scenario import Scenario


def train_run(algo: str, scenario: Scenario, cfg: TrainConfig, seed: int, out: Path, *, command: str,
              summary_days: int, **kw) -> Path:
    """Every report trains through here, so the trainer's calling convention changes in this one place."""
    train(algo, scenario, cfg, seed, out, command=command, progress=False, summary_days=summary_days, **kw)
    return out


def is_complete(path: Path) -> bool:
    """A run is finished when its manifest reads back; anything unreadable is simply trained again."""
    try:
        read_manifest(path)
        return True
    except Exception:  # noqa: BLE001 - anything unreadable is simply trained again
        return False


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


def train_or_reuse(algo: str, scenario: Scenario, cfg: TrainConfig, seed: int, out: Path, retrain: bool,
                   log: BuildLog, **kw) -> Path:
    """Reuse ``out`` when it is finished (unless ``retrain``), else train it; log the training time behind it."""
    if is_complete(out) and not retrain:
        log(f"reuse {out}")
        log.reused += 1
    else:
        t0 = time.time()
        train_run(algo, scenario, cfg, seed, out, command=cli_command(algo, scenario, cfg, seed, out, **kw),
                  summary_days=0 if algo != "cb" else 1, **kw)
        log(f"trained {out} in {time.time() - t0:.0f} s")
    log.training_s.append(wall_s(out))
    return out


def wall_s(path: Path) -> float:
    """A run's training wall time, including the runs it trained first (DRMARL with Q_CB: MARL and Q_CB)."""
    t = read_manifest(path).training
    return t.wall_s + t.prerequisite_wall_s


def own_and_prerequisite_s(path: Path) -> tuple[float, float]:
    """A run's own training wall time and that of the runs it trained first, apart."""
    t = read_manifest(path).training
    return t.wall_s, t.prerequisite_wall_s


def simulated_steps(path: Path):
    """The single-group floor steps a run simulated ('' where its manifest has none)."""
    steps = read_manifest(path).training.simulated_steps
    return "" if steps is None else steps


def validation_curve(path: Path) -> tuple[list[float], list[float]]:
    """Worst-group recirculation (%) of the validation runs during training, against training wall time."""
    xs, ys = [], []
    with open(path / "curves.csv") as fh:
        for row in csv.DictReader(fh):
            if row["eval_worst_recirculation_rate"]:
                xs.append(float(row["wall_s"]))
                ys.append(100 * float(row["eval_worst_recirculation_rate"]))
    return xs, ys


def cb_training_curve(path: Path) -> tuple[list[int], list[float]]:
    """Q_CB's abs error of the chosen group (% of a step's packages) by training episode."""
    with open(path / "cb_curves.csv") as fh:
        rows = list(csv.DictReader(fh))
    return [int(r["episode"]) for r in rows], [float(r["abs_error_pct"]) for r in rows]
