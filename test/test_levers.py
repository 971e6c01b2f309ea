"""The levers report writes its section without touching the rest of the document, its verdicts follow the paired
statistics, and the shipping rule picks on validation days."""

import shutil

import numpy as np
import torch
from safetensors.torch import load_file, save_file

from chute_mapper.learning.model_io import WEIGHTS, read_manifest
from chute_mapper.reports import levers
from chute_mapper.reports.ship_models import choose


def _measure(worst_diffs):
    tuned = {"mean": 0.135, "worst": 0.15, "by_group": [0.15] * 21}
    seeds = [{"seed": i, "mean": 0.13, "worst": 0.15 + d, "no_worse_than_tuned": 19, "wall_s": 100.0}
             for i, d in enumerate(worst_diffs)]
    lv = {"what": "x", "settings": {}, "seeds": seeds,
          "mean": levers._paired([s["mean"] for s in seeds]), "worst": levers._paired([s["worst"] for s in seeds]),
          "mean_minus_tuned": levers._paired([s["mean"] - tuned["mean"] for s in seeds]),
          "worst_minus_tuned": levers._paired([s["worst"] - tuned["worst"] for s in seeds])}
    return {"days_per_group": 2, "test_seed": 901, "groups": [], "reactive": tuned, "tuned_reactive": tuned,
            "levers": {"lockstep": lv}}


def test_the_section_replaces_only_itself(tmp_path):
    doc = tmp_path / "learning_ablation.md"
    doc.write_text("# Title\n\nkept before\n")
    levers.write(_measure([-0.01, -0.011, -0.012]), 200, tmp_path)
    first = doc.read_text()
    assert first.startswith("# Title\n\nkept before\n") and levers.START in first and "| lockstep |" in first
    doc.write_text(first + "\nkept after\n")
    levers.write(_measure([0.02, 0.021, 0.019]), 200, tmp_path)
    text = doc.read_text()
    assert text.count(levers.START) == 1 and text.endswith("kept after\n") and "kept before" in text
    assert (tmp_path / "learning_levers.json").is_file()


def test_verdicts_follow_the_paired_differences():
    assert "on the worst group it beats tuned" in levers._verdict(_measure([-0.01, -0.011, -0.012]))
    assert "on the worst group it loses to tuned" in levers._verdict(_measure([0.01, 0.011, 0.012]))
    assert "worst group it is not distinguishable" in levers._verdict(_measure([-0.01, 0.011, 0.0]))
    # the mean is 0.5 points below tuned in every seed: a sure win
    assert "on the mean it beats tuned" in levers._verdict(_measure([0.0, 0.001, 0.002]))


def test_the_shipping_rule_picks_the_better_candidate_on_validation_days(tmp_path):
    from chute_mapper.learning.model_io import resolve_model

    good = resolve_model("default", "simplified")
    bad = tmp_path / "bad"
    shutil.copytree(good, bad)
    w = load_file(str(bad / WEIGHTS))
    save_file({k: torch.zeros_like(v) for k, v in w.items()}, str(bad / WEIGHTS))  # every action scores the same
    picked, rows = choose("simplified", [bad, good], days=1)
    assert {r["path"] for r in rows} == {str(bad), str(good)}
    worst = {r["path"]: r["worst"] for r in rows}
    assert picked == (good if worst[str(good)] <= worst[str(bad)] else bad)
    assert worst[str(good)] != worst[str(bad)]
    assert read_manifest(good).kind == "vdn"


def test_rebuilding_the_ablation_document_keeps_the_levers_section(tmp_path):
    from chute_mapper.reports.sections import keep_sections

    doc = tmp_path / "learning_ablation.md"
    levers.write(_measure([-0.01, -0.011, -0.012]), 200, tmp_path)
    rebuilt = keep_sections(doc, "# Learner settings\n\nnew ablation tables\n", [(levers.START, levers.END)])
    assert rebuilt.startswith("# Learner settings\n\nnew ablation tables\n") and "| lockstep |" in rebuilt


def test_the_tuned_induction_rule_is_a_reference_of_its_own():
    m = _measure([0.0, 0.001, 0.002])
    rule = {"mean": 0.065, "worst": 0.09, "by_group": [0.09] * 21}
    lv = m["levers"]["lockstep"]
    lv["mean_minus_tuned_induction"] = levers._paired([s["mean"] - rule["mean"] for s in lv["seeds"]])
    lv["worst_minus_tuned_induction"] = levers._paired([s["worst"] - rule["worst"] for s in lv["seeds"]])
    for s in lv["seeds"]:
        s["no_worse_than_tuned_induction"] = 2
    m["tuned_induction"] = rule
    verdict = levers._verdict(m)
    assert "on the mean it beats tuned reactive" in verdict
    assert "on the mean it loses to the tuned induction rule" in verdict
    assert "worst group it loses to the tuned induction rule" in verdict
    text = "\n".join(levers.markdown(m, 200))
    assert "Tuned induction rule" in text and "mean 6.50, worst group 9.00" in text
    row = next(line for line in text.splitlines() if line.startswith("| lockstep |"))
    assert "| 2/2/2 |" in row and "| +6.50 ± 0.00 |" in row  # groups no worse than it; mean − tuned induction (points)


def test_train_only_names_an_unknown_lever(capsys, tmp_path):
    assert levers.main(["--runs", str(tmp_path), "--train-only", "nope"]) == 2
    err = capsys.readouterr().err
    assert "--train-only 'nope' is no lever" in err and "induction_rule" in err and "lighter_imitation" in err
    assert not any(tmp_path.iterdir())  # nothing trained, nothing written


def test_a_lever_whose_q_cb_was_refitted_online_shows_its_hit_rate():
    m = _measure([0.0, 0.001, 0.002])
    for s, h in zip(m["levers"]["lockstep"]["seeds"], (0.4, 0.5, 0.6)):
        s["hit_rate"] = h
    row = next(line for line in levers.markdown(m, 200) if line.startswith("| lockstep |"))
    assert "Q_CB names the worst group at 50 % of test-day steps: 40, 50, 60" in row
    assert levers.GROUP_SELECTION["Q_CB online"] == "cb_online"
    assert "Q_CB online" in [name for name, _, _ in levers.LEVERS]


def test_the_simplified_goal_line_names_who_meets_it():
    from chute_mapper.reports.levers import count_good_checkpoints, qcb_markdown

    def method(worsts, ref="DRMARL (exhaustive)"):
        rows = [{"seed": s, "mean": w / 2, "worst": w, "validation_worst": w + 0.001,
                 "validation_curve": [0.3, w + 0.001, 0.3]} for s, w in enumerate(worsts)]
        return {"selection": "exhaustive", "seeds": rows, "reference": ref,
                "mean": {"mean": float(np.mean(worsts)) / 2, "se": 0.0},
                "worst": {"mean": float(np.mean(worsts)), "se": 0.0},
                "worst_minus_exhaustive": {"mean": 0.0, "se": 0.0}}

    q = {"days_per_group": 2, "test_seed": 901, "static_own_group": {"mean": 0.01, "worst": 0.0305},
         "methods": {"DRMARL (exhaustive)": method([0.0304, 0.0304, 0.0310]),
                     "DRMARL (exhaustive), joint TD": method([0.0305, 0.0954, 0.0700])}}
    q["eval_every"] = 10
    count_good_checkpoints(q)
    text = "\n".join(qcb_markdown(q))
    assert ("is met by: DRMARL (exhaustive) (3.06 %, spread 0.06). Not met by: DRMARL (exhaustive), joint TD "
            "(6.53 %, spread 6.49).") in text
    # good checkpoints: at most 1 point above the best validation worst group (3.14 %): one of three on every seed
    # but the joint TD's 9.64 % and 7.10 % ones
    assert "| DRMARL (exhaustive) | 3.14–3.20 | 1/3, 1/3, 1/3 | 1.53 | 3.06 | 3.04–3.10 |" in text
    assert "| DRMARL (exhaustive), joint TD | 3.15–9.64 | 1/3, 0/3, 0/3 |" in text
    assert "(every 10 episodes) whose worst group is at most 1 point above the best any run here reaches (so at most " \
           "4.14 %;" in text
    assert ("How often training sits at a good policy: 4 of 18 validation checkpoints (22 %) over all 6 runs, at most "
            "1 of 3 in one run; 4 runs have at least one. In 6 of the 6 runs the test days' worst group is within 1 "
            "point of the oracle's (4.05 % or less) exactly when the run has a good checkpoint.") in text


def test_a_q_cb_row_is_compared_with_exhaustive_selection_under_the_same_settings():
    from chute_mapper.reports.levers import EXHAUSTIVE, QCB_METHODS, qcb_reference

    assert qcb_reference("cb", {"td": "joint"}) == "DRMARL (exhaustive), joint TD"
    assert qcb_reference("cb_online", {"cb": {"feedback": "full"}}) == EXHAUSTIVE  # Q_CB's settings aside
    assert qcb_reference("cb", {"worst_case": "return"}) == "DRMARL (exhaustive), worst case of reward + γV (eq. 17)"
    assert qcb_reference("exhaustive", {"td": "joint"}) == EXHAUSTIVE
    labels = [label for label, _, _, _ in QCB_METHODS]
    assert all(qcb_reference(sel, settings) in labels for _, sel, settings, _ in QCB_METHODS)


def test_a_run_settles_when_its_last_checkpoints_are_all_good_and_openings_are_listed():
    from chute_mapper.reports.levers import count_good_checkpoints, qcb_markdown
    from chute_mapper.reports.runs import SETTLED_TAIL

    def run(seed, curve, opening=None):
        r = {"seed": seed, "mean": 0.01, "worst": curve[-1], "validation_worst": curve[-1], "validation_curve": curve}
        return r if opening is None else {**r, "opening": opening}

    good, poor = 0.031, 0.314
    hopping = [poor] * (SETTLED_TAIL - 1) + [good] + [poor] * SETTLED_TAIL  # one good checkpoint, then poor again
    settled = [poor] * SETTLED_TAIL + [good] * SETTLED_TAIL
    almost = [poor] * SETTLED_TAIL + [good] * (SETTLED_TAIL - 1) + [poor]

    def method(rows):
        return {"selection": "exhaustive", "seeds": rows, "reference": "DRMARL (exhaustive)",
                "mean": {"mean": 0.01, "se": 0.0}, "worst": {"mean": 0.1, "se": 0.0},
                "worst_minus_exhaustive": {"mean": 0.0, "se": 0.0}}

    q = {"days_per_group": 2, "test_seed": 901, "static_own_group": {"mean": 0.01, "worst": 0.0305},
         "eval_every": 10, "opening_group": "1 (mu=-4)",
         "methods": {"DRMARL (exhaustive)": method([run(0, hopping), run(1, almost)]),
                     "DRMARL (exhaustive), chute price 0.1, last checkpoint": method(
                         [run(0, settled, [[0, 1, 2], [0]]), run(1, settled, [[0, 1, 15], []])])}}
    count_good_checkpoints(q)
    assert [r["settled"] for m in q["methods"].values() for r in m["seeds"]] == [False, False, True, True]
    text = "\n".join(qcb_markdown(q))
    assert ("by method: DRMARL (exhaustive), chute price 0.1, last checkpoint: 2 of 2; every other method") in text
    assert "| DRMARL (exhaustive), chute price 0.1, last checkpoint | 0 | 1, 2, 3 | 1 | 3.10 |" in text
    assert "| DRMARL (exhaustive), chute price 0.1, last checkpoint | 1 | 1, 2, 16 | none | 3.10 |" in text
    assert "test day 0 of group 1 (mu=-4)" in text


def test_the_opening_is_what_the_policy_does_on_the_first_steps(simplified):
    from chute_mapper.mapping.baselines import ForecastStaticPolicy
    from chute_mapper.reports.levers import _opening
    from sim_node.seeds import day_seed, policy_seed

    policy = ForecastStaticPolicy(simplified.config.floor, simplified.groups, simplified.years(), "group")
    opening = _opening(policy, simplified, 901, 0)
    floor = simplified.floor()
    obs = floor.reset(day_seed(901, 0), 0)
    policy.reset(policy_seed(901, 0), group=0)
    first = policy.act(obs)
    assert opening[0] == list(np.flatnonzero(first)) and len(opening) == 2
    assert sum(len(o) for o in opening) <= simplified.config.floor.n_chutes


def test_the_simplified_rows_keep_the_settings_they_were_measured_at(tmp_path):
    """The rows pin validation every 10th episode and no chute price, whatever the simplified defaults became."""
    from chute_mapper.reports.levers import QCB_BASE, QCB_METHODS, qcb_runs
    from chute_mapper.reports.runs import RunSet

    runs = RunSet(tmp_path)
    qcb_runs(runs, [0])
    by_name = {spec.name.split("/")[-1]: spec.cfg for spec in runs.specs}
    assert len(by_name) == len(QCB_METHODS)
    for _, _, settings, slug in QCB_METHODS:
        for key, pinned in QCB_BASE.items():
            assert getattr(by_name[slug], key) == settings.get(key, pinned), (slug, key)


def test_every_lever_is_a_candidate_of_the_shipping_rule():
    from pathlib import Path

    text = (Path(__file__).resolve().parents[1] / "Makefile").read_text()
    start = text.index("\nmodels:")
    models = text[start:text.index("\n\n", start)]
    for name, _, _ in levers.LEVERS:
        slug = name.strip("+ ").replace(" ", "_")
        assert f"runs/levers/{slug}/seed*" in models, f"make models does not consider lever {name!r}"
