"""Copy the report's DRMARL (Q_CB) models into the package: what the mapper serves as ``default``.

    .venv/bin/python -m chute_mapper.reports.ship_models --runs runs/report

The shipped manifest keeps the training manifest (command, config, seed, code version, evaluation) and
adds where it was copied from, the one command that trains it again from nothing, and its validation figures
next to the plain and the tuned reactive rule (``deployment_check``; ``--recheck`` measures them again).
"""

from __future__ import annotations

import argparse
import shutil
import sys
from dataclasses import replace
from pathlib import Path

from chute_mapper.learning.deployment import KEY, deployment_check
from chute_mapper.learning.model_io import WEIGHTS, load_model, read_manifest, save_manifest
from chute_mapper.learning.training.train import summary
from sim_node.scenario import Scenario

PACKAGE_MODELS = Path(__file__).resolve().parents[1] / "models"


def ship(runs: Path, scenario: str, seed: int = 0) -> Path:
    src = runs / scenario / f"seed_{seed}" / "drmarl_cb"
    manifest = read_manifest(src)
    dst = PACKAGE_MODELS / scenario
    dst.mkdir(parents=True, exist_ok=True)
    shutil.copyfile(src / WEIGHTS, dst / WEIGHTS)
    if manifest.evaluation is None:  # the report trains without one; the shipped model carries it
        sc = Scenario.load(scenario)
        manifest = replace(manifest, evaluation=summary(sc, load_model(src, sc.config.floor).net, days=2))
    shipped = {
        "copied_from": str(src),
        "reproduce": f"chute-mapper train --algo drmarl --group-selection cb --scenario {scenario} --seed {seed} "
                     f"--episodes {manifest.training.config['episodes']} --out DIR",
        "note": "the command trains the MARL exploration policy and Q_CB first (Algorithms 1 and 2), as the report did",
    }
    save_manifest(dst, replace(manifest, extra={**manifest.extra, "shipped": shipped}).to_dict())
    return recheck(scenario)


def recheck(scenario: str, days: int = 2) -> Path:
    """Measure the shipped model against the plain and the tuned reactive rule on validation days and record
    it in its manifest (the warning users see comes from there)."""
    dst = PACKAGE_MODELS / scenario
    check = deployment_check(Scenario.load(scenario), dst, days)
    check["command"] = f".venv/bin/python -m chute_mapper.reports.ship_models --recheck --scenario {scenario}"
    manifest = read_manifest(dst)
    save_manifest(dst, replace(manifest, extra={**manifest.extra, KEY: check}).to_dict())
    return dst


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--runs", default="runs/report")
    p.add_argument("--scenario", action="append", choices=("simplified", "large_scale"))
    p.add_argument("--recheck", action="store_true",
                   help="only measure the shipped models against the reactive rules again (no copy)")
    args = p.parse_args(argv)
    for sc in args.scenario or ("simplified", "large_scale"):
        path = recheck(sc) if args.recheck else ship(Path(args.runs), sc)
        check = read_manifest(path).extra[KEY]
        verdict = "beats" if check["beats_tuned_reactive"] else "does NOT beat"
        done = "checked" if args.recheck else "shipped"
        print(f"{done} {path}: {verdict} the tuned reactive rule on validation days")
    return 0


if __name__ == "__main__":
    sys.exit(main())
