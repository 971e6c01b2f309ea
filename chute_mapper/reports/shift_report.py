"""Issue 11's evaluation: the shift monitor's false alarms and detections, and the guarded mapper's recirculation.

Rebuild (about 3-5 minutes on 2 busy cores):
    .venv/bin/python -m chute_mapper.reports.shift_report --out docs

On the large floor with the shipped default model and the monitor it carries (its 21 training groups and its
cached calibration, ``chute-mapper shift-calibrate``):

* false alarms on in-set days: days of every group and random mixtures of all groups, drawn as the simulator
  draws a group's day, on seeds used for nothing else;
* detection on days outside the set: the history's Year 5 and the designed shifts (mapping/shift_cases.py):
  the share of days flagged, the share flagged within 2 hours, the median time of the flag;
* recirculation of the unguarded model, the model guarded by each rule of ``mapping.guard.GUARDS`` (reactive,
  tuned reactive, tuned induction), and each of those rules alone, on the same in-set and out-of-set days;
* the recorded history (bags/history, read only) and synthetic-history days with weekends: the known limitation,
  and the same measurements with a calibration on noisy in-set days (``InSetDays.day_noise`` = the history's
  day-to-day noise).

The numbers go to ``docs/shift.json`` and a section of ``docs/results.md`` between the ``shift`` markers, which
this command rewrites.
"""

from __future__ import annotations

import argparse
import datetime as dt
import json
import sys
import time
from pathlib import Path

import numpy as np

from chute_mapper.bag.recorded import read_days
from chute_mapper.learning.learned_policy import load_policy
from chute_mapper.learning.model_io import resolve_model
from chute_mapper.learning.monitor_io import load_monitor
from chute_mapper.mapping.baselines import make_baseline
from chute_mapper.mapping.evaluation import GroupResult, evaluate, evaluate_distributions
from chute_mapper.mapping.guard import GUARDS, guarded
from chute_mapper.mapping.shift import InSetDays, ShiftMonitor, calibrate, in_set_day
from chute_mapper.mapping.shift_cases import DESCRIPTIONS, out_of_set_cases
from chute_mapper.reports.sections import write_section
from chute_mapper.ros.params import MAPPER_PARAMS
from sim_node.scenario import Scenario

COMMAND = ".venv/bin/python -m chute_mapper.reports.shift_report --out docs"
START, END = "<!-- shift:start -->", "<!-- shift:end -->"
SEED = 920001  # the report's days: never a training, validation, test-table or calibration day
GOAL_HOURS = 2.0
ROOT = Path(__file__).resolve().parents[2]
GUARD_RULES = tuple(g for g in GUARDS if g != "off")  # every guard, and the rule it hands a flagged day to


def rule_key(guard: str) -> str:
    """The report's name of a guard's rule alone: ``tuned_induction`` -> ``tuned induction``."""
    return guard.replace("_", " ")


def guarded_key(guard: str) -> str:
    return f"guarded ({guard})"


def policy_names() -> list[str]:
    """The policies the report measures, in its table's order: unguarded, guarded by each guard, each rule alone."""
    return ["unguarded", *map(guarded_key, GUARD_RULES), *map(rule_key, GUARD_RULES)]


def _log(msg: str) -> None:
    print(msg, file=sys.stderr, flush=True)


def _flag_steps(monitor: ShiftMonitor, days) -> list[int | None]:
    return [monitor.run_day(x)[-1].flagged_since for x in days]


def _rate(flags: list[int | None]) -> dict:
    """Days flagged, their share and its binomial standard error."""
    n, k = len(flags), sum(f is not None for f in flags)
    p = k / n if n else float("nan")
    return {"days": n, "flagged": k, "rate": p, "se": float(np.sqrt(p * (1 - p) / n)) if n else float("nan")}


def false_alarms(monitor: ShiftMonitor, per_group: int, mixtures: int) -> dict:
    """In-set days: ``per_group`` days of every group, and ``mixtures`` Dirichlet(0.5) mixtures of all groups."""
    sg = monitor.groups
    G = sg.shape[0]
    by_group = []
    for g in range(G):
        dist = sg.distribution(np.eye(G)[g])
        by_group.append(_flag_steps(monitor, [dist.sample_day(np.random.default_rng([SEED, 1, g, d]))
                                              for d in range(per_group)]))
    plan = InSetDays(pure_share=0.0)
    mix = _flag_steps(monitor, (in_set_day(sg, SEED + 2, d, plan)[1] for d in range(mixtures)))
    groups = [f for flags in by_group for f in flags]
    return {"groups": _rate(groups), "by_group": [_rate(f)["flagged"] for f in by_group], "mixtures": _rate(mix),
            "all": _rate(groups + mix)}


def _timing(flags: list[int | None], step_minutes: float) -> dict:
    hours = [(f + 1) * step_minutes / 60 for f in flags if f is not None]
    out = _rate(flags)
    out["within_goal"] = sum(h <= GOAL_HOURS for h in hours) / len(flags)
    out["median_hours"] = float(np.median(hours)) if hours else None
    return out


def detection(monitor: ShiftMonitor, cases, days: int, step_minutes: float) -> dict:
    """Per out-of-set case: share flagged, share flagged within GOAL_HOURS, median time of the flag."""
    out, every = {}, []
    for k, dist in enumerate(cases):
        flags = _flag_steps(monitor, (dist.sample_day(np.random.default_rng([SEED, 3, k, d])) for d in range(days)))
        out[dist.name] = _timing(flags, step_minutes)
        every += flags
    out["all"] = _timing(every, step_minutes)
    return out


def _history_days(scenario: Scenario) -> tuple[list[np.ndarray], list[bool]]:
    """Two synthetic-history days per group: its middle Wednesday and the Saturday after (weekend: True)."""
    hist = scenario.history
    days, weekend = [], []
    for g in range(hist.n_groups):
        members = hist.days_in_group(g)
        wed = next(d for d in members[len(members) // 2:] if d.weekday == 2)
        sat = next(d for d in members if d.index == wed.index + 3)
        for d in (wed, sat):
            days.append(hist.day_counts(d))
            weekend.append(d.weekday >= 5)
    return days, weekend


def recorded(monitor: ShiftMonitor, scenario: Scenario, step_minutes: float) -> dict:
    """The history bag's days, and synthetic-history weekdays and weekends (all read only)."""
    bag = [d.arrivals for d in read_days(ROOT / "bags" / "history")]
    days, weekend = _history_days(scenario)
    flags = _flag_steps(monitor, days)
    return {"bag": _timing(_flag_steps(monitor, bag), step_minutes),
            "weekdays": _timing([f for f, w in zip(flags, weekend) if not w], step_minutes),
            "weekends": _timing([f for f, w in zip(flags, weekend) if w], step_minutes)}


def _policies(scenario: Scenario, model: Path, monitor: ShiftMonitor) -> dict:
    cfg = scenario.config.floor
    inner = load_policy(model, cfg)
    out = {"unguarded": inner}
    for guard in GUARD_RULES:
        out[guarded_key(guard)] = guarded(load_policy(model, cfg), monitor, guard, cfg, scenario.name)
    for guard in GUARD_RULES:
        out[rule_key(guard)] = make_baseline(guard, cfg, scenario=scenario.name)
    assert list(out) == policy_names()
    return out


def _rows(results: list[GroupResult]) -> dict:
    return {r.label: {"rate": r.mean("recirculation_rate"), "days": len(r.days),
                      "switched": sum(rep.get("switches", 0) for rep in r.reports),
                      "guard_from": [rep["guard_from"] for rep in r.reports if rep.get("guard_from") is not None]}
            for r in results}


def recirculation(scenario: Scenario, model: Path, monitor: ShiftMonitor, cases, in_days: int, out_days: int) -> dict:
    """Mean recirculation rate per group (in set) and per out-of-set case, for every policy on the same days."""
    out = {}
    for name, pol in _policies(scenario, model, monitor).items():
        t0 = time.time()
        inside = evaluate(scenario.floor(), pol, list(range(len(scenario.groups))), in_days, [SEED],
                          scenario.groups.labels)
        outside = evaluate_distributions(scenario.config.floor, pol, cases, out_days, [SEED])
        out[name] = {"in_set": _rows(inside), "out_of_set": _rows(outside)}
        _log(f"  {name}: {time.time() - t0:.0f} s")
    return out


def noisy_variant(scenario: Scenario, monitor: ShiftMonitor, cases, days: int, cal_days: int) -> dict:
    """The same groups calibrated on in-set days with the history's day-to-day noise."""
    sigma = scenario.config.induction.history.day_noise_sigma
    cal = calibrate(monitor.groups, alpha=monitor.calibration.alpha, days=cal_days, plan=InSetDays(day_noise=sigma))
    noisy = ShiftMonitor(monitor.groups, cal)
    sm = scenario.config.floor.step_minutes
    return {"day_noise": sigma, "calibration_days": cal_days, "threshold": cal.threshold, "seconds": cal.seconds,
            "false_alarms": false_alarms(noisy, 5, 200)["all"], "detection": detection(noisy, cases, days, sm),
            "recorded": recorded(noisy, scenario, sm)}


def measure(args) -> dict:
    sc = Scenario.load("large_scale")
    model = resolve_model("default", sc.name)
    monitor = load_monitor(model, sc.config.floor)
    sm, cases = sc.config.floor.step_minutes, out_of_set_cases(sc)
    cal = monitor.calibration
    out = {"scenario": sc.name, "model": str(model.relative_to(ROOT)), "seed": SEED,
           "calibration": {"alpha": cal.alpha, "days": cal.days, "threshold": cal.threshold,
                           "block_steps": cal.config.block_steps},
           "cases": {c.name: DESCRIPTIONS.get(c.name, "the history one year further on (Year 5)") for c in cases}}
    stages = (("false_alarms", lambda: false_alarms(monitor, args.per_group, args.mixtures)),
              ("detection", lambda: detection(monitor, cases, args.detect_days, sm)),
              ("recorded", lambda: recorded(monitor, sc, sm)),
              ("noisy", lambda: noisy_variant(sc, monitor, cases, args.detect_days, args.noisy_days)),
              ("recirculation", lambda: recirculation(sc, model, monitor, cases, args.in_days, args.out_days)))
    for key, run in stages:
        t0 = time.time()
        _log(f"{key} ...")
        out[key] = run()
        _log(f"{key}: {time.time() - t0:.0f} s")
    return out


# ---------------------------------------------------------------------------------------------- the section
def _pct(r: dict) -> str:
    return f"{100 * r['rate']:.1f} % ± {100 * r['se']:.1f}"


def _when(r: dict) -> str:
    h = r["median_hours"]
    return "never" if h is None else f"{int(h)}:{int(round(60 * (h - int(h)))):02d} h"


def _met(ok: bool) -> str:
    return "met" if ok else "**not met**"


def _within(r: dict, alpha: float) -> tuple[bool, float]:
    se = float(np.sqrt(alpha * (1 - alpha) / r["days"]))
    return abs(r["rate"] - alpha) <= 2 * se, se


def _false_alarm_lines(m: dict) -> list[str]:
    fa, alpha = m["false_alarms"], m["calibration"]["alpha"]
    per = m["settings"]["per_group"]
    verdicts = []
    for key, label in (("all", "all of them"), ("groups", "single-group days alone"), ("mixtures", "mixtures alone")):
        ok, se = _within(fa[key], alpha)
        verdicts.append(f"{label} {100 * fa[key]['rate']:.1f} % ({_met(ok)}: 2 SE = {200 * se:.1f} points)")
    return ["### False alarms on in-set days", "",
            "| in-set days | days | flagged | rate ± SE |", "|---|---|---|---|",
            f"| single groups ({per} per group) | {fa['groups']['days']} | {fa['groups']['flagged']} | "
            f"{_pct(fa['groups'])} |",
            f"| random mixtures of all groups (Dirichlet 0.5) | {fa['mixtures']['days']} | {fa['mixtures']['flagged']} "
            f"| {_pct(fa['mixtures'])} |",
            f"| all | {fa['all']['days']} | {fa['all']['flagged']} | {_pct(fa['all'])} |", "",
            f"Goal: the chosen rate α = {100 * alpha:g} % per in-set day, within 2 binomial standard errors: "
            + "; ".join(verdicts) + ". The calibration's days are half single groups and half Dirichlet(0.5) "
            "mixtures (`InSetDays`), and α holds over that mix: single-group days, the corners of the set where the "
            f"training days are, are flagged more often than α, mixtures less. Flagged days per group (of {per}): "
            f"{', '.join(str(k) for k in fa['by_group'])}.", ""]


def _detection_rows(det: dict, cases: dict) -> list[str]:
    rows = ["| case | what it stands for | days | flagged | flagged within 2 h | median time of the flag |",
            "|---|---|---|---|---|---|"]
    for name, what in cases.items():
        r = det[name]
        rows.append(f"| {name} | {what} | {r['days']} | {100 * r['rate']:.0f} % | {100 * r['within_goal']:.0f} % | "
                    f"{_when(r)} |")
    a = det["all"]
    rows.append(f"| all | | {a['days']} | {100 * a['rate']:.0f} % | {100 * a['within_goal']:.0f} % | {_when(a)} |")
    return rows


def _detection_lines(m: dict) -> list[str]:
    det = m["detection"]
    a = det["all"]
    missed = [n for n in m["cases"] if det[n]["within_goal"] < 0.9]
    return ["### Detection outside the set", "",
            *_detection_rows(det, m["cases"]), "",
            "Goal: flagged within the first 2 hours on at least 90 % of out-of-set days: "
            f"{_met(a['within_goal'] >= 0.9)} ({100 * a['within_goal']:.0f} % of {a['days']} days"
            + (f"; below 90 % on {', '.join(missed)}" if missed else "") + ").", ""]


def _policy_names(m: dict) -> list[str]:
    return list(m["recirculation"])


def _mean(rows: dict) -> float:
    return float(np.mean([r["rate"] for r in rows.values()]))


def _recirculation_rows(m: dict) -> list[str]:
    rec, names = m["recirculation"], _policy_names(m)
    guards = [n for n in names if n.startswith("guarded")]
    head = ("| days | " + " | ".join(names) + " | guard took over (" + " / ".join(g[9:-1] for g in guards)
            + ") |")
    rows = [head, "|" + "---|" * (len(names) + 2)]

    def row(label: str, values: list[float], switched: str) -> None:
        rows.append(f"| {label} | " + " | ".join(f"{100 * v:.2f}" for v in values) + f" | {switched} |")

    inside = {n: rec[n]["in_set"] for n in names}
    days_in = sum(r["days"] for r in next(iter(inside.values())).values())
    sw = " / ".join(f"{sum(r['switched'] for r in inside[g].values())} of {days_in}" for g in guards)
    row(f"in set: mean of the {len(next(iter(inside.values())))} groups", [_mean(inside[n]) for n in names], sw)
    row("in set: worst group", [max(r["rate"] for r in inside[n].values()) for n in names], "")
    for case in m["cases"]:
        cells = [rec[n]["out_of_set"][case] for n in names]
        row(case, [c["rate"] for c in cells],
            " / ".join(f"{rec[g]['out_of_set'][case]['switched']} of {cells[0]['days']}" for g in guards))
    row("out of set: mean", [_mean(rec[n]["out_of_set"]) for n in names], "")
    return rows


def _out_in(rec: dict, name: str) -> tuple[float, float]:
    return _mean(rec[name]["out_of_set"]), _mean(rec[name]["in_set"])


def goals(m: dict) -> list[tuple[str, str, bool]]:
    """(goal, measured, met) for each of the issue's goals."""
    rec, fa, det = m["recirculation"], m["false_alarms"]["all"], m["detection"]["all"]
    alpha = m["calibration"]["alpha"]
    se = float(np.sqrt(alpha * (1 - alpha) / fa["days"]))
    out = [(f"false alarms on in-set days at the chosen α = {100 * alpha:g} % (within 2 binomial SE)",
            f"{100 * fa['rate']:.1f} % of {fa['days']} days (SE {100 * se:.1f})", abs(fa["rate"] - alpha) <= 2 * se),
           ("out-of-set days flagged within the first 2 hours: at least 90 %",
            f"{100 * det['within_goal']:.0f} % of {det['days']} days", det["within_goal"] >= 0.9)]
    un_out, un_in = _out_in(rec, "unguarded")
    better = min(un_out, _out_in(rec, "reactive")[0])
    for g in (n for n in rec if n.startswith("guarded")):
        g_out, g_in = _out_in(rec, g)
        out.append((f"{g}, out of set: within 0.3 points of the better of reactive and unguarded ({100 * better:.2f})",
                    f"{100 * g_out:.2f} ({100 * (g_out - better):+.2f})", g_out - better <= 0.003))
        out.append((f"{g}, in set: at most 0.2 points above unguarded ({100 * un_in:.2f})",
                    f"{100 * g_in:.2f} ({100 * (g_in - un_in):+.2f})", g_in - un_in <= 0.002))
    return out


def _summary_lines(m: dict) -> list[str]:
    rows = ["| goal (issue 11) | measured | met |", "|---|---|---|"]
    rows += [f"| {goal} | {measured} | {_met(ok)} |" for goal, measured, ok in goals(m)]
    return [*rows, ""]


def _guards(rec: dict) -> list[str]:
    return [n for n in rec if n.startswith("guarded (")]


def _rule_of(guarded_name: str) -> str:
    """``guarded (tuned_reactive)`` -> ``tuned reactive``: the key of that guard's rule alone."""
    return rule_key(guarded_name[len("guarded ("):-1])


def _called(name: str) -> str:
    """A policy's name in a sentence."""
    if name == "unguarded":
        return "the unguarded model"
    return name if name.startswith("guarded (") else f"the {name} rule alone"


def _and(names: list[str]) -> str:
    return names[0] if len(names) == 1 else ", ".join(names[:-1]) + " and " + names[-1]


def _best(rec: dict, names: list[str], side: str) -> tuple[list[str], float]:
    """The policies of ``names`` with the lowest mean rate on ``side`` (ties at the table's 2 decimals), and it."""
    pct = {n: round(100 * _mean(rec[n][side]), 2) for n in names}
    low = min(pct.values())
    return [n for n in names if pct[n] == low], low


def _best_lines(rec: dict) -> list[str]:
    names = list(rec)
    out_best, out_v = _best(rec, names, "out_of_set")
    in_best, in_v = _best(rec, names, "in_set")
    un_out, un_in = _out_in(rec, "unguarded")
    both = [n for n in out_best if n in in_best]
    if both:
        ties = [n for n in in_best if n not in both]
        who = _and([_called(n) for n in both])
        line = (f"- {who[0].upper()}{who[1:]} "
                f"{'is' if len(both) == 1 else 'are'} the best policy here on both sides: {out_v:.2f} out of the set "
                f"and {in_v:.2f} in it"
                + (f" (in the set as good as {_and([_called(n) for n in ties])})" if ties else "")
                + ("." if "unguarded" in both else
                   f", against the unguarded model's {100 * un_out:.2f} out of the set." if "unguarded" in ties else
                   f", against the unguarded model's {100 * un_out:.2f} and {100 * un_in:.2f}."))
    else:
        line = (f"- Out of the set the best policy here is {_and([_called(n) for n in out_best])} ({out_v:.2f}), "
                f"in the set {_and([_called(n) for n in in_best])} ({in_v:.2f}); the unguarded model: "
                f"{100 * un_out:.2f} out of the set and {100 * un_in:.2f} in it.")
    rules = [n for n in names if n != "unguarded" and not n.startswith("guarded (")]
    r_out, r_out_v = _best(rec, rules, "out_of_set")
    r_in, r_in_v = _best(rec, rules, "in_set")
    others = ", ".join(f"{n} {100 * _mean(rec[n]['out_of_set']):.2f}" for n in rules if n not in r_out)
    rule_names = _and([f"the {n} rule" for n in r_out])
    verb = "is" if len(r_out) == 1 else "are"
    rest = f"; out of the set {others}" if others else ""
    if r_out == r_in:
        line2 = (f"- Of the {len(rules)} rules alone, {rule_names} {verb} the best on both sides ({r_out_v:.2f} out "
                 f"of the set, {r_in_v:.2f} in it{rest}).")
    else:
        line2 = (f"- Of the {len(rules)} rules alone, {rule_names} {verb} the best out of the set "
                 f"({r_out_v:.2f}{rest}) and {_and([f'the {n} rule' for n in r_in])} in it ({r_in_v:.2f}).")
    return [line, line2]


def _guard_alone_line(rec: dict, g: str) -> str:
    """The guarded model against its guard's rule alone, out of the set."""
    rule = _rule_of(g)
    d = round(100 * (_out_in(rec, g)[0] - _out_in(rec, rule)[0]), 2)
    steps = [s for r in rec[g]["out_of_set"].values() for s in r.get("guard_from", [])]
    head = (f"- Out of the set, {g} is {d:+.2f} points against its guard alone (the {rule} rule, "
            f"{100 * _out_in(rec, rule)[0]:.2f})")
    if not steps:
        return head + ": the guard took over on no out-of-set day, so it is the unguarded model there."
    when = f"from step {int(np.median(steps))} in the median"
    if d > 0:
        return (head + f", though the guard takes over {when}: the chutes the model assigned before the flag stay "
                "assigned until the destination's departure (or a full vehicle) frees them; an action only adds "
                "chutes.")
    return head + f"; the guard takes over {when}."


def _against_the_rules(m: dict) -> list[str]:
    """What the issue's comparison leaves out: the best policy and the rules alone, and each guarded mapper against
    its own guard."""
    rec = m["recirculation"]
    guards = _guards(rec)
    lines = _best_lines(rec)
    lines += [_guard_alone_line(rec, g) for g in guards if _rule_of(g) in rec]
    costly = []
    for case in m["cases"]:
        rates = {name: 100 * rec[name]["out_of_set"][case]["rate"] for name in ["unguarded", *guards]}
        if min(rates[g] for g in guards) > rates["unguarded"]:
            costly.append(f"{case} (unguarded {rates['unguarded']:.2f}, "
                          + ", ".join(f"{g} {rates[g]:.2f}" for g in guards) + ")")
    if costly:
        lines.append(f"- {'The guard costs' if len(guards) == 1 else 'Every guard costs'} where the model was the "
                     "better policy although the day is out of the set: " + "; ".join(costly) + ".")
    if len(guards) > 1:
        ranked = sorted(guards, key=lambda g: _out_in(rec, g)[0])
        best, rest = ranked[0], ranked[1:]
        flagged_in = sum(r["switched"] for g in guards for r in rec[g]["in_set"].values())
        everyone = "both" if len(guards) == 2 else "all"
        lines.append(f"- Of the {len(guards)} guards, {best} is the {'better' if len(guards) == 2 else 'best'} out "
                     f"of the set ({100 * _out_in(rec, best)[0]:.2f}, against "
                     + _and([f"{100 * _out_in(rec, g)[0]:.2f} for {g}" for g in rest]) + ")"
                     + (f"; in the set no test day was flagged, so {everyone} are the unguarded model there."
                        if not flagged_in else
                        f"; in the set the guards took over on {flagged_in} test day(s) in all."))
    return lines


def _default_guard_sentence(rec: dict) -> str:
    default = MAPPER_PARAMS["guard"].default
    if default == "off":
        return "The mapper's default guard (parameter `guard`) is off: it monitors and reports, the model decides."
    where = (f"the column *{guarded_key(default)}*" if guarded_key(default) in rec else "not measured here")
    return f"The mapper's default guard (parameter `guard`) is {default}: {where}."


def _recirculation_lines(m: dict) -> list[str]:
    s = m["settings"]
    return ["### Recirculation: the guarded and the unguarded mapper and the rules", "",
            f"Recirculation rate %, mean over the days: in the set {s['in_days']} day(s) of each group, out of the set "
            f"{s['out_days']} day(s) of each case; every policy on the same days. *Unguarded* is the shipped default "
            "model; *guarded (G)* is the same model handing the rest of a flagged day to the rule G. "
            + _default_guard_sentence(m["recirculation"]), "",
            *_recirculation_rows(m), "", *_against_the_rules(m), ""]


def _recorded_lines(m: dict) -> list[str]:
    r, n = m["recorded"], m["noisy"]
    nr, nd, nf = n["recorded"], n["detection"]["all"], n["false_alarms"]
    return ["### Recorded days: a known limitation", "",
            f"The recorded history is not a set of exact mixtures of its groups. `bags/history` (two recorded days "
            f"of each group, read only): {r['bag']['flagged']} of {r['bag']['days']} days flagged, in the median at "
            f"{_when(r['bag'])}. Synthetic-history days (a Wednesday and the Saturday after, per group): weekdays "
            f"{r['weekdays']['flagged']} of {r['weekdays']['days']}, weekends {r['weekends']['flagged']} of "
            f"{r['weekends']['days']}. Each history day varies around its group's average (log-normal noise "
            f"σ = {n['day_noise']:g} per destination, business destinations down on weekends; sim_node/history.py), "
            "and with 200,000 packages a day the monitor sees it within the first hour. So, calibrated on exact "
            "mixtures, the guarded mapper would hand every recorded day to its guard: on such floors calibrate "
            "with day noise (`chute-mapper shift-calibrate --day-noise`).", "",
            f"The same groups calibrated on noisy in-set days (`--day-noise {n['day_noise']:g}`, "
            f"{n['calibration_days']} days, threshold {n['threshold']:.2f}): `bags/history` "
            f"{nr['bag']['flagged']} of {nr['bag']['days']} flagged, synthetic weekdays {nr['weekdays']['flagged']} "
            f"of {nr['weekdays']['days']}, weekends {nr['weekends']['flagged']} of {nr['weekends']['days']}; "
            f"exact in-set days flagged {100 * nf['rate']:.1f} % of {nf['days']}; out-of-set days flagged "
            f"{100 * nd['rate']:.0f} %, within 2 h {100 * nd['within_goal']:.0f} % (median {_when(nd)}):", "",
            *_detection_rows(n["detection"], m["cases"]), ""]


def markdown(m: dict) -> list[str]:
    c = m["calibration"]
    return [START, "## Outside the training set: the shift monitor and the guarded mapper (issue 11)", "",
            f"Generated by `{COMMAND}` ({m['date']}, {m['minutes']:.0f} min); numbers in `docs/shift.json`. Large "
            f"floor; the shipped default model (`{m['model']}`) and the shift monitor it carries: its "
            f"{len(m['false_alarms']['by_group'])} training groups, calibrated (`chute-mapper shift-calibrate "
            f"--model default`) on {c['days']} simulated in-set days for a false-alarm rate α = {100 * c['alpha']:g} % "
            f"per in-set day (threshold {c['threshold']:.2f} on the standardised deviance). A day is flagged at the "
            "first step whose statistic exceeds the threshold; the guarded mapper hands the rest of that day to "
            f"its guard rule (no hysteresis). All days here are of seed {m['seed']}, used for nothing else. A "
            "guarded evaluation runs without ROS: `chute-mapper evaluate --model default --guard reactive "
            "[--out-of-set]`; a recorded day's monitor: `chute-mapper shift BAG --png OUT.png`.", "",
            *_summary_lines(m), *_false_alarm_lines(m), *_detection_lines(m), *_recirculation_lines(m),
            *_recorded_lines(m), END]


def write(m: dict, out: Path) -> None:
    (out / "shift.json").write_text(json.dumps(m, indent=1) + "\n")
    write_section(out / "results.md", START, END, "\n".join(markdown(m)),
                  "# Results: the paper's experiments on our simulator")


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--out", default="docs")
    p.add_argument("--per-group", type=int, default=40, help="in-set days per group for the false alarms")
    p.add_argument("--mixtures", type=int, default=1000, help="in-set mixture days for the false alarms")
    p.add_argument("--detect-days", type=int, default=40, help="days per out-of-set case for the detection")
    p.add_argument("--in-days", type=int, default=2, help="days per group for the recirculation in the set")
    p.add_argument("--out-days", type=int, default=4, help="days per out-of-set case for the recirculation")
    p.add_argument("--noisy-days", type=int, default=1000, help="simulated days of the noisy calibration")
    p.add_argument("--from-json", help="write the section from a shift.json made before (no measuring)")
    args = p.parse_args(argv)
    t0 = time.time()
    if args.from_json:
        m = json.loads(Path(args.from_json).read_text())
    else:
        m = measure(args)
        m["minutes"] = (time.time() - t0) / 60
        m["date"] = dt.date.today().isoformat()
        m["settings"] = {k: getattr(args, k) for k in ("per_group", "mixtures", "detect_days", "in_days", "out_days",
                                                       "noisy_days")}
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    write(m, out)
    print(f"wrote {out / 'results.md'} (section {START}) and {out / 'shift.json'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
