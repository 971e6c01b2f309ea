"""Which rule should guard a flagged day? Every guard rule on the large floor's distributions outside its training set.

    .venv/bin/python -m chute_mapper.reports.guard_rules [--days 2] [--seed 901] [--json]

A guard maps the rest of a day the shift monitor flags as outside the model's training set (mapping/guard.py), so
what matters is how each rule does on such days: the out-of-set distributions of the history (Year 5,
``History.out_of_set_distributions``), ``--days`` days each of test seed ``--seed``. Recirculation rate %, mean over
the days and the worst distribution. docs/topics.md quotes it for the mapper's ``guard`` default.
"""

from __future__ import annotations

import argparse
import json
import sys

from chute_mapper.mapping.baselines import make_baseline
from chute_mapper.mapping.evaluation import evaluate, summarise
from chute_mapper.mapping.guard import GUARDS
from sim_node.induction import GroupSet
from sim_node.scenario import Scenario


def measure(scenario_name: str = "large_scale", days: int = 2, seed: int = 901) -> dict:
    sc = Scenario.load(scenario_name)
    outside = sc.history.out_of_set_distributions()
    osc = Scenario(sc.config, groups=GroupSet(outside))
    out = {"scenario": scenario_name, "days": days, "seed": seed, "distributions": [d.name for d in outside],
           "rules": {}}
    for name in GUARDS:
        if name == "off":
            continue
        policy = make_baseline(name, sc.config.floor, scenario=scenario_name)
        s = summarise(evaluate(osc.floor(), policy, list(range(len(outside))), days, [seed], osc.groups.labels))
        out["rules"][name] = {"mean": s["mean"], "worst": s["worst"], "worst_distribution": outside[
            int(s["worst_group"]) - 1].name}
    return out


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--days", type=int, default=2)
    p.add_argument("--seed", type=int, default=901)
    p.add_argument("--json", action="store_true")
    args = p.parse_args(argv)
    m = measure(days=args.days, seed=args.seed)
    if args.json:
        print(json.dumps(m, indent=1))
        return 0
    print(f"guard rules on {len(m['distributions'])} out-of-set distributions, {m['days']} day(s) each, seed "
          f"{m['seed']} (recirculation rate %)")
    for name, r in m["rules"].items():
        print(f"  {name:16s} mean {100 * r['mean']:6.2f}   worst {100 * r['worst']:6.2f} ({r['worst_distribution']})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
