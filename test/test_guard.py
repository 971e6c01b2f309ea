"""The guarded mapper (issue 11, part 2): the policies see each step's induction, the guard takes over for the rest
of a flagged day and only then, and bad input to the monitor is warned about once and never stops the mapper.

Fast: the simplified floor, with the shipped simplified model's monitor (its groups and cached calibration).
"""

import numpy as np
import pytest

from chute_mapper.learning.model_io import resolve_model
from chute_mapper.learning.monitor_io import load_monitor
from chute_mapper.mapping.baselines import ReactivePolicy
from chute_mapper.mapping.evaluation import evaluate, evaluate_distributions
from chute_mapper.mapping.guard import GUARDS, GuardedPolicy, ShiftWarning, guarded, make_guard
from chute_mapper.mapping.policy import Policy
from chute_mapper.mapping.runner import run_day
from chute_mapper.mapping.shift import ShiftGroups, ShiftInputError, ShiftMonitor, calibrate
from chute_mapper.mapping.shift_cases import designed_shifts, out_of_set_cases
from chute_mapper.mapping.tuning import load_tuned
from sim_node.induction import InductionDistribution, normal_destination_probabilities


class Recording(Policy):
    """The reactive rule, remembering the steps it decided and the induction it was shown."""

    def __init__(self, cfg, name):
        self.rule, self.name = ReactivePolicy(cfg), name
        self.acted: list[int] = []
        self.seen: list[tuple[int, np.ndarray]] = []

    def reset(self, seed, group=None):
        self.acted, self.seen = [], []

    def act(self, obs):
        self.acted.append(obs.step)
        return self.rule.act(obs)

    def observe_induction(self, step, arrivals):
        self.seen.append((step, np.array(arrivals)))


@pytest.fixture(scope="module")
def monitor(simplified):
    return load_monitor(resolve_model("default", "simplified"), simplified.config.floor)


def _outside(simplified) -> InductionDistribution:
    """N(8, 2) over destinations: no mixture of the simplified floor's N(-4..4, 2) groups."""
    floor = simplified.config.floor
    p = normal_destination_probabilities(8.0, 2.0, floor.n_destinations)
    return InductionDistribution("mu=8", np.tile(p, (floor.n_steps, 1)), simplified.config.induction.volume,
                                 "per_step")


def _pair(simplified, monitor, **kwargs):
    cfg = simplified.config.floor
    inner, guard = Recording(cfg, "inner"), Recording(cfg, "guard")
    return GuardedPolicy(inner, monitor, guard, **kwargs), inner, guard


def test_run_day_shows_the_policy_every_steps_induction(simplified):
    cfg = simplified.config.floor
    pol = Recording(cfg, "recording")
    m = run_day(simplified.floor(), pol, 3, 0, 0)
    assert [s for s, _ in pol.seen] == list(range(cfg.n_steps))
    assert sum(int(a.sum()) for _, a in pol.seen) == m.arrived
    assert all(a.shape == (cfg.n_destinations,) for _, a in pol.seen)


def test_plain_policies_report_nothing_and_results_stay_as_they_were(simplified):
    res = evaluate(simplified.floor(), ReactivePolicy(simplified.config.floor), [0], 1, [0], simplified.groups.labels)
    assert res[0].reports == [] and ReactivePolicy(simplified.config.floor).day_report() == {}
    assert "reports" not in res[0].to_dict()


def test_the_guard_takes_over_for_the_rest_of_an_out_of_set_day(simplified, monitor):
    pol, inner, guard = _pair(simplified, monitor)
    switches = []
    pol.on_switch = switches.append
    res = evaluate_distributions(simplified.config.floor, pol, [_outside(simplified)], 1, [0])[0]
    rep = res.reports[0]
    T = simplified.config.floor.n_steps
    assert rep["switches"] == 1 and rep["flagged_at"] is not None and rep["guard_from"] == rep["flagged_at"] + 1
    assert rep["statistic_max"] > rep["threshold"] and rep["monitor_error"] is None
    assert inner.acted == list(range(rep["guard_from"])) and guard.acted == list(range(rep["guard_from"], T))
    assert len(switches) == 1 and switches[0].from_step == rep["guard_from"] and switches[0].guard == "guard"
    assert [s for s, _ in inner.seen] == list(range(T))  # both still see the induction
    pol.reset(1, group=None)  # the next day starts with the inner policy again
    assert pol.active is inner and pol.switch is None


def test_the_guard_stays_off_on_in_set_days(simplified, monitor):
    pol, inner, guard = _pair(simplified, monitor)
    res = evaluate(simplified.floor(), pol, list(range(len(simplified.groups))), 2, [0], simplified.groups.labels)
    reports = [r for g in res for r in g.reports]
    assert len(reports) == 2 * len(simplified.groups)
    assert sum(r["switches"] for r in reports) == 0 and guard.acted == []
    assert all(r["flagged_at"] is None and r["statistic_max"] <= r["threshold"] for r in reports)


def test_guard_off_monitors_and_never_switches(simplified, monitor):
    inner = Recording(simplified.config.floor, "inner")
    pol = guarded(inner, monitor, "off", simplified.config.floor)
    assert pol.guard is None and pol.name == "inner (monitored)"
    rep = evaluate_distributions(simplified.config.floor, pol, [_outside(simplified)], 1, [0])[0].reports[0]
    assert rep["flagged_at"] is not None and rep["switches"] == 0 and rep["guard_from"] is None
    assert inner.acted == list(range(simplified.config.floor.n_steps))


def test_guards_are_the_baselines(simplified):
    cfg = simplified.config.floor
    assert GUARDS == ("off", "reactive", "tuned_reactive", "tuned_induction")
    assert make_guard("off", cfg) is None and make_guard("reactive", cfg).name == "reactive"
    assert make_guard("tuned_reactive", cfg, "simplified").params == load_tuned("simplified")
    assert make_guard("tuned_induction", cfg, "simplified").params == load_tuned("simplified", rule="induction")
    with pytest.raises(ValueError, match="guard 'static' is not one of off, reactive, tuned_reactive, tuned_induction"):
        make_guard("static", cfg)


# ---------------------------------------------------------------------------------------------- bad input
def test_a_wrong_sized_induction_table_is_warned_once_and_the_inner_policy_keeps_mapping(simplified, monitor):
    pol, inner, guard = _pair(simplified, monitor)
    pol.reset(0)
    with pytest.warns(ShiftWarning, match=r"step 0: counts are shaped \(19,\).*keeps inner for the rest of the day"):
        pol.observe_induction(0, np.zeros(19))
    obs = simplified.floor().reset(0, 0)
    assert pol.act(obs).shape == (20,) and inner.acted == [0]
    pol.observe_induction(1, np.zeros(20))  # the monitor is off for the day: no second warning, no error
    assert pol.day_report()["monitor_error"].startswith("shift monitor: step 0: counts are shaped (19,)")
    messages = []
    pol._warn = messages.append
    pol.reset(1)  # the next day the monitor starts again; further errors are not warned again
    pol.observe_induction(0, np.zeros(20))
    assert pol.day_report()["monitor_error"] is None and pol.last_reading.step == 0
    pol.observe_induction(2, np.zeros(20))
    assert messages == [] and "steps 1..1 are missing" in pol.day_report()["monitor_error"]


def test_a_day_that_starts_mid_way_is_warned_and_not_monitored(simplified, monitor):
    messages = []
    pol, inner, _ = _pair(simplified, monitor, warn=messages.append)
    pol.reset(0)
    pol.observe_induction(3, np.ones(20, dtype=int))
    assert len(messages) == 1 and "the day starts mid-way" in messages[0]
    assert pol.day_report()["flagged_at"] is None and pol.active is inner


def test_a_monitor_for_another_floor_never_stops_a_day(simplified):
    """A monitor whose groups have 19 destinations on the 20-destination floor: every day runs to its end with the
    inner policy, with one warning."""
    sg = ShiftGroups.of(simplified.groups)
    e = sg.expected[:, :, :19]
    small = ShiftGroups(e / e.sum(axis=2, keepdims=True) * sg.volume, sg.mode, sg.labels)
    monitor = ShiftMonitor(small, calibrate(small, alpha=0.1, days=100))
    with pytest.raises(ShiftInputError, match="19 destinations, the floor is 10 x 20"):
        guarded(ReactivePolicy(simplified.config.floor), monitor, "reactive", simplified.config.floor)
    pol, inner, guard = _pair(simplified, monitor)
    with pytest.warns(ShiftWarning) as caught:
        res = evaluate(simplified.floor(), pol, [0, 1], 2, [0], simplified.groups.labels)
    assert len(caught) == 1 and guard.acted == []
    assert all(r["monitor_error"] and r["switches"] == 0 for g in res for r in g.reports)
    assert all(len(g.days) == 2 for g in res)


# ---------------------------------------------------------------------------------------------- shift cases
def test_designed_shifts_are_what_they_say(large_scale):
    sg = ShiftGroups.of(large_scale.groups)
    surge, grown, early = designed_shifts(sg, 12.0)
    assert (surge.name, grown.name, early.name) == ("surge", "grown", "early")
    assert surge.volume == int(round(1.2 * sg.volume)) and grown.volume == early.volume == sg.volume
    d = int(np.argmax(np.abs(grown.probs.sum(axis=0) - surge.probs.sum(axis=0))))
    share = surge.probs.sum(axis=0)
    assert grown.probs.sum(axis=0)[d] / share[d] > 3  # four times its packages, against a renormalised rest
    np.testing.assert_allclose(early.probs[:-12], surge.probs[12:] / surge.probs[12:].sum())
    assert early.probs[-12:].sum() == 0
    names = [c.name for c in out_of_set_cases(large_scale)]
    assert names[:4] == ["Y5 w01-13", "Y5 w14-26", "Y5 w27-39", "Y5 w40-52"] and names[4:] == ["surge", "grown",
                                                                                               "early"]


def test_per_step_groups_have_no_earlier_wave(simplified):
    assert [c.name for c in out_of_set_cases(simplified)] == ["surge", "grown"]


def test_the_guard_default_is_the_best_rule_out_of_the_set_as_the_docs_quote_it():
    """docs/topics.md quotes ``python -m chute_mapper.reports.guard_rules`` for the mapper's default guard."""
    import re
    from pathlib import Path

    from chute_mapper.reports.guard_rules import measure
    from chute_mapper.ros.params import MAPPER_PARAMS

    m = measure(days=2, seed=901)
    assert set(m["rules"]) == set(GUARDS) - {"off"}
    best = min(m["rules"], key=lambda r: (m["rules"][r]["worst"], m["rules"][r]["mean"]))
    assert MAPPER_PARAMS["guard"].default == best
    doc = (Path(__file__).resolve().parents[1] / "docs" / "topics.md").read_text()
    quoted = re.search(r"([\d.]+) % mean on 2 days of each out-of-set distribution, seed 901, against ([\d.]+) % "
                       r"for `tuned_reactive`", doc)
    assert quoted is not None
    assert float(quoted.group(1)) == round(100 * m["rules"][best]["mean"], 2)
    assert float(quoted.group(2)) == round(100 * m["rules"]["tuned_reactive"]["mean"], 2)
