"""Issue 11's evaluation section: written between its markers from docs/shift.json, kept when results.md is
rebuilt, and stating each of the issue's goals with the measured number."""

import json
from pathlib import Path

import pytest

from chute_mapper.mapping.guard import GUARDS
from chute_mapper.reports.results import keep_sections
from chute_mapper.reports.shift_report import (
    COMMAND,
    END,
    GUARD_RULES,
    START,
    goals,
    guarded_key,
    markdown,
    policy_names,
    rule_key,
    write,
)
from chute_mapper.ros.params import MAPPER_PARAMS

ROOT = Path(__file__).resolve().parents[1]


def _measured() -> dict:
    return json.loads((ROOT / "docs" / "shift.json").read_text())


def test_the_section_in_results_md_is_the_one_shift_json_makes():
    text = (ROOT / "docs" / "results.md").read_text()
    section = text[text.index(START): text.index(END) + len(END)]
    assert section == "\n".join(markdown(_measured()))
    assert COMMAND in section


def test_every_goal_of_the_issue_is_stated_with_its_number():
    rows = goals(_measured())
    assert len(rows) == 2 + 2 * len(GUARD_RULES)  # false alarms, detection, and per guard: out of set and in set
    assert all(measured and isinstance(ok, bool) for _, measured, ok in rows)
    section = "\n".join(markdown(_measured()))
    assert all(f"| {goal} | {measured} |" in section for goal, measured, _ in rows)
    assert "known limitation" in section and "bags/history" in section


def test_write_replaces_its_section_and_keeps_the_rest(tmp_path):
    m = _measured()
    doc = tmp_path / "results.md"
    doc.write_text("# Results\n\nsomething before\n")
    write(m, tmp_path)
    first = doc.read_text()
    assert first.startswith("# Results\n\nsomething before\n\n" + START) and first.rstrip().endswith(END)
    write(m, tmp_path)
    assert doc.read_text() == first
    assert json.loads((tmp_path / "shift.json").read_text()) == m


def test_rebuilding_results_md_keeps_the_shift_section(tmp_path):
    doc = tmp_path / "results.md"
    doc.write_text(f"# old\n\n{START}\nshift numbers\n{END}\n")
    assert keep_sections(doc, "# new\n") == f"# new\n\n{START}\nshift numbers\n{END}\n"
    assert keep_sections(doc, f"# new\n{START}\nx\n{END}\n") == f"# new\n{START}\nx\n{END}\n"
    assert keep_sections(tmp_path / "absent.md", "# new\n") == "# new\n"


# ------------------------------------------------------------------ fake recirculation numbers (no measuring)
def _rows(labels, rate: float, switched: int = 0, guard_from: tuple = ()) -> dict:
    return {label: {"rate": rate, "days": 2, "switched": switched, "guard_from": list(guard_from)} for label in labels}


def _fake(out_of_set: dict[str, float], in_set: dict[str, float], flagged_in: bool = False) -> dict:
    """The measured dict with made-up recirculation: every policy at one rate per side (the same on every day)."""
    m = _measured()
    cases = list(m["cases"])
    rec = {}
    for name in policy_names():
        g = name.startswith("guarded (")
        flagged = g and flagged_in
        rec[name] = {"in_set": _rows(["g0", "g1"], in_set[name], int(flagged), (5,) if flagged else ()),
                     "out_of_set": _rows(cases, out_of_set[name], 2 if g else 0, (1, 3) if g else ())}
    m["recirculation"] = rec
    return m


def _section(m: dict) -> str:
    return "\n".join(markdown(m))


def test_the_report_measures_every_guard_and_every_rule_alone():
    names = policy_names()
    assert GUARD_RULES == tuple(g for g in GUARDS if g != "off") and "tuned_induction" in GUARD_RULES
    assert names[0] == "unguarded"
    assert {"guarded (reactive)", "guarded (tuned_reactive)", "guarded (tuned_induction)"} <= set(names)
    assert {"reactive", "tuned reactive", "tuned induction"} <= set(names)
    assert all(guarded_key(g) in names and rule_key(g) in names for g in GUARD_RULES)
    # the shipped numbers are of every one of them, and the table has a column for each
    m = _measured()
    assert list(m["recirculation"]) == names
    header = next(line for line in markdown(m) if line.startswith("| days | unguarded |"))
    assert all(f"| {n} |" in header for n in names)
    assert header.endswith("guard took over (" + " / ".join(GUARD_RULES) + ") |")


def _out(**named) -> dict[str, float]:
    rates = dict.fromkeys(policy_names(), 0.16)
    rates.update(named)
    return rates


def test_the_prose_names_the_best_rule_from_the_numbers():
    out = _out(**{"tuned induction": 0.086, "guarded (tuned_induction)": 0.088, "tuned reactive": 0.169,
                  "guarded (tuned_reactive)": 0.168, "unguarded": 0.157})
    inside = dict.fromkeys(policy_names(), 0.133)
    inside["tuned induction"], inside["reactive"] = 0.131, 0.154
    section = _section(_fake(out, inside))
    assert ("- The tuned induction rule alone is the best policy here on both sides: 8.60 out of the set and 13.10 "
            "in it, against the unguarded model's 15.70 and 13.30.") in section
    assert "tuned reactive rule alone is the best" not in section
    assert "- Of the 3 rules alone, the tuned induction rule is the best on both sides (8.60 out of the set" in section
    assert ("- Of the 3 guards, guarded (tuned_induction) is the best out of the set (8.80, against 16.00 for "
            "guarded (reactive) and 16.80 for guarded (tuned_reactive)); in the set no test day was flagged, so all "
            "are the unguarded model there.") in section


def test_the_prose_names_a_guarded_model_or_two_bests_from_the_numbers():
    # the default guard best out of the set, and as good as the unguarded model in it (never flagged there)
    out = _out(**{"guarded (tuned_induction)": 0.087, "tuned induction": 0.09, "unguarded": 0.157})
    inside = dict.fromkeys(policy_names(), 0.133)
    inside.update({"reactive": 0.154, "tuned reactive": 0.135, "tuned induction": 0.134})
    section = _section(_fake(out, inside))
    assert ("- Guarded (tuned_induction) is the best policy here on both sides: 8.70 out of the set and 13.30 in it "
            "(in the set as good as the unguarded model, guarded (reactive) and guarded (tuned_reactive)), against "
            "the unguarded model's 15.70 out of the set.") in section
    # a rule best out of the set, the unguarded model in it (the guards flagged in-set days and lost there)
    inside.update({g: 0.14 for g in map(guarded_key, GUARD_RULES)})
    section = _section(_fake(out, inside, flagged_in=True))
    assert ("- Out of the set the best policy here is guarded (tuned_induction) (8.70), in the set the unguarded "
            "model (13.30); the unguarded model: 15.70 out of the set and 13.30 in it.") in section
    assert "in the set the guards took over on 6 test day(s) in all." in section


@pytest.mark.parametrize("guard", GUARD_RULES)
def test_every_guard_is_set_against_its_own_rule_alone(guard):
    out = _out(**{guarded_key(guard): 0.10, rule_key(guard): 0.12})
    section = _section(_fake(out, dict.fromkeys(policy_names(), 0.133)))
    assert (f"- Out of the set, guarded ({guard}) is -2.00 points against its guard alone (the {rule_key(guard)} "
            "rule, 12.00); the guard takes over from step 2 in the median.") in section
    assert sum(line.startswith("- Out of the set, guarded (") for line in section.splitlines()) == len(GUARD_RULES)


def test_the_section_says_which_guard_is_the_mappers_default():
    default = MAPPER_PARAMS["guard"].default
    assert default == "tuned_induction"
    section = _section(_measured())
    assert f"The mapper's default guard (parameter `guard`) is {default}: the column *guarded ({default})*." in section
