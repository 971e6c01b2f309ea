"""Copy a trained model into the package: what the mapper serves as ``default``.

    .venv/bin/python -m chute_mapper.reports.ship_models --runs runs/report          # the report's DRMARL (Q_CB)
    .venv/bin/python -m chute_mapper.reports.ship_models --scenario large_scale --choose runs/levers/*/seed*

``--choose`` applies the shipping rule (issue 10) to candidate model directories, on validation days only, and on
days that neither chose the candidates' checkpoints nor tuned the rules (``deployment.SELECTION_DAYS`` per group of
``sim_node.seeds.SELECTION_SEED``): every candidate is measured with ``deployment_check``; among those that beat
every tuned rule (reactive, and induction where the scenario has one: lower mean AND lower worst group) the one
with the lowest worst group is shipped; if none does, among those that beat tuned reactive; if none does either,
the one with the lowest worst group is shipped anyway, and its manifest (hence ``evaluate --model default`` and
``/mapper/info``) says which tuned rule it does not beat. The manifest records every candidate's figures and the rule.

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

from chute_mapper.learning.deployment import KEY, SELECTION_DAYS, beats_every_tuned_rule, deployment_check
from chute_mapper.learning.learned_policy import load_policy
from chute_mapper.learning.model_io import WEIGHTS, load_model, read_manifest, save_manifest
from chute_mapper.learning.training.train import summary
from sim_node.scenario import Scenario
from sim_node.seeds import SELECTION_SEED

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


RULE = (f"validation days only ({SELECTION_DAYS} per group of seed {SELECTION_SEED}, which neither checkpoint "
        "selection nor rule tuning used): among the candidates that beat every tuned rule (lower mean and lower worst "
        "group), else among those that beat tuned reactive, the lowest worst group; if none does, the lowest worst "
        "group, shipped with the warning")


def choose(scenario: str, candidates: list[Path], days: int = SELECTION_DAYS) -> tuple[Path, list[dict]]:
    """The candidate the shipping rule picks, and every candidate's validation figures."""
    sc = Scenario.load(scenario)
    rows = []
    for c in candidates:
        check = deployment_check(sc, c, days)
        rows.append({"path": str(c), "mean": check["model"]["mean"], "worst": check["model"]["worst"],
                     "beats_tuned_reactive": check["beats_tuned_reactive"],
                     "beats_every_tuned_rule": beats_every_tuned_rule(check)})
    pool = ([r for r in rows if r["beats_every_tuned_rule"]] or [r for r in rows if r["beats_tuned_reactive"]]
            or rows)
    best = min(pool, key=lambda r: (r["worst"], r["mean"]))
    return Path(best["path"]), rows


def ship_chosen(scenario: str, candidates: list[Path], reproduce: str, days: int = SELECTION_DAYS) -> Path:
    src, rows = choose(scenario, candidates, days)
    manifest = read_manifest(src)
    dst = PACKAGE_MODELS / scenario
    dst.mkdir(parents=True, exist_ok=True)
    shutil.copyfile(src / WEIGHTS, dst / WEIGHTS)
    sc = Scenario.load(scenario)
    if manifest.evaluation is None:
        observation = load_policy(src, sc.config.floor).observation
        manifest = replace(manifest, evaluation=summary(sc, load_model(src, sc.config.floor).net, 2, observation))
    shipped = {"copied_from": str(src), "reproduce": reproduce,
               "selection": {"rule": RULE, "days_per_group": days, "candidates": rows}}
    save_manifest(dst, replace(manifest, extra={**manifest.extra, "shipped": shipped}).to_dict())
    return recheck(scenario, days)


def recheck(scenario: str, days: int = SELECTION_DAYS) -> Path:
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
    p.add_argument("--choose", nargs="+", metavar="MODEL_DIR",
                   help="candidate model directories: ship the one the rule picks on validation days (one --scenario)")
    p.add_argument("--reproduce", default="", help="with --choose: the command that trains the candidates")
    args = p.parse_args(argv)
    if args.choose and len(args.scenario or ()) != 1:
        p.error("--choose needs exactly one --scenario")
    for sc in args.scenario or ("simplified", "large_scale"):
        if args.choose:
            path = ship_chosen(sc, [Path(c) for c in args.choose], args.reproduce)
        else:
            path = recheck(sc) if args.recheck else ship(Path(args.runs), sc)
        check = read_manifest(path).extra[KEY]
        done = "checked" if args.recheck else "shipped"
        for flag, rule in (("beats_tuned_reactive", "reactive"), ("beats_tuned_induction", "induction")):
            if flag in check:
                verdict = "beats" if check[flag] else "does NOT beat"
                print(f"{done} {path}: {verdict} the tuned {rule} rule on validation days")
    return 0


if __name__ == "__main__":
    sys.exit(main())
