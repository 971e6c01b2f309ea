"""The results report end to end on the quick plan: every section, figure and claim is produced and reused."""

import re
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest

from chute_mapper.mapping.evaluation import GroupResult
from chute_mapper.reports import render_large, render_simplified
from chute_mapper.reports.claims import paired, resolved, versus
from chute_mapper.reports.results import PLANS, build
from chute_mapper.reports.shift_report import START

ROOT = Path(__file__).resolve().parents[1]
TUNED_RULES = ("reactive (tuned)", "induction (tuned)")
INDUCTION_CLAIMS = ("DRMARL with Q_CB beats the tuned induction rule (mean and worst group)",
                    "DRMARL (Q_CB) beats the tuned induction rule (mean and worst group)")


def _tables(text: str) -> list[list[list[str]]]:
    """Every Markdown table of ``text``: its rows, each a list of stripped cells (the header first)."""
    tables, rows = [], []
    for line in text.splitlines() + [""]:
        if line.startswith("|"):
            if not re.fullmatch(r"\|(-*\|)+", line.replace(" ", "")):
                rows.append([c.strip() for c in line.strip().strip("|").split("|")])
        elif rows:
            tables, rows = tables + [rows], []
    return tables


def _assert_tuned_induction_wherever_tuned_reactive(text: str) -> int:
    """Every table with a 'reactive (tuned)' column or row has an 'induction (tuned)' one with a number in it;
    the number of such tables."""
    found = 0
    for rows in _tables(text):
        head, first = rows[0], [r[0] for r in rows[1:]]
        if TUNED_RULES[0] in head:
            assert TUNED_RULES[1] in head, head
            col = head.index(TUNED_RULES[1])
            assert all(re.fullmatch(r"\d+\.\d+%?", r[col]) for r in rows[1:]), rows
            found += 1
        if TUNED_RULES[0] in first:
            assert TUNED_RULES[1] in first, first
            row = rows[1 + first.index(TUNED_RULES[1])]
            assert re.match(r"-?\d+\.\d+%", row[1]), row
            found += 1
    return found


@pytest.mark.slow
def test_quick_report_has_every_section_figure_and_verdict(tmp_path):
    runs, out = tmp_path / "runs", tmp_path / "docs"
    path = build(PLANS["quick"], runs, out, retrain=False)
    text = path.read_text()
    assert path.name == "results_quick.md" and "--plan quick" in text
    for heading in ("Simplified floor (Section 5.1, Table 1)", "Table 2 analog", "Table 3 analog", "Fig. 6 analog",
                    "Fig. 8 analog", "Fig. 9 analog", "Fig. 10 analog"):
        assert heading in text, heading
    assert text.count("### What the paper claims, measured here") == 2 and text.count("### Analysis") == 2
    figures = re.findall(r"!\[[^\]]*\]\(([^)]+)\)", text)
    assert len(figures) == 7 and all((out / f).stat().st_size > 1000 for f in figures)
    verdicts = re.findall(r"^\| [^|]+ \| (yes|\*\*no\*\*) \|", text, flags=re.M)
    # with one claim per floor against each tuned rule (reactive, induction) and the simplified online refit's
    assert len(verdicts) == 19
    assert all(f"| {claim} |" in text for claim in INDUCTION_CLAIMS)
    # simplified: Table 1 and per group; large: Table 2, absolute numbers and outside the set
    assert _assert_tuned_induction_wherever_tuned_reactive(text) == 5
    assert not re.search(r"\bnan\b", text, flags=re.I)  # every number is a measured one
    # a second build trains nothing: every run is reused
    log_lines = (runs / "report.log").read_text().count("trained ")
    build(PLANS["quick"], runs, out, retrain=False, only="simplified")
    assert (runs / "report.log").read_text().count("trained ") == log_lines
    assert (out / "results_quick_simplified.md").exists()


def test_paired_differences_decide_only_beyond_two_standard_errors():
    mu, se = paired([5.0, 6.0, 7.0], [1.0, 2.0, 3.0])
    assert mu == 4.0 and se == 0.0 and resolved(mu, se).startswith("resolved")
    mu, se = paired([1.0, 9.0], [5.0, 5.0])
    assert mu == 0.0 and resolved(mu, se).startswith("not resolved")
    assert resolved(*paired([1.0], [2.0])) == "one seed: not tested"


def test_results_md_has_the_tuned_induction_rule_wherever_it_has_the_tuned_reactive_rule():
    text = (ROOT / "docs" / "results.md").read_text()
    text = text[:text.index(START)] if START in text else text  # the shift section is another command's
    assert _assert_tuned_induction_wherever_tuned_reactive(text) == 5
    for claim in INDUCTION_CLAIMS:
        # seed means with the paired difference over the seeds and its standard error
        assert re.search(rf"^\| {re.escape(claim)} \| (yes|\*\*no\*\*) \| mean [\d.]+% vs [\d.]+% \([-+][\d.]+ ± "
                         rf"[\d.]+ over [35] seeds, (not )?resolved\), worst ", text, flags=re.M), claim


def _verdict(lines: list[str], claim: str) -> str:
    return next(line for line in lines if line.startswith(f"| {claim} |"))


def test_the_tuned_induction_claims_need_both_the_mean_and_the_worst_group():
    # simplified: DRMARL beats the induction rule on the mean only, the tuned reactive rule on both
    s = {m: {"mean": 5.0, "worst": 9.0} for m in ("MARL", "DRMARL (random)", "DRMARL (exhaustive)",
                                                  "DRMARL (Q_CB refitted online)", "MARL (group-specific)",
                                                  "reactive", "static (mixture forecast)")}
    s |= {"DRMARL (with Q_CB)": {"mean": 4.0, "worst": 8.0, "mean_seeds": [3.5, 4.5], "worst_seeds": [7.5, 8.5]},
          "reactive (tuned)": {"mean": 6.0, "worst": 9.0}, "induction (tuned)": {"mean": 5.0, "worst": 7.5}}
    lines = render_simplified._claims(s, {"DRMARL (with Q_CB)": [1.0], "DRMARL (exhaustive)": [2.0]})
    assert _verdict(lines, INDUCTION_CLAIMS[0]).endswith(
        "| **no** | mean 4.00% vs 5.00% (-1.00 ± 0.50 over 2 seeds, not resolved), "
        "worst 8.00% vs 7.50% (+0.50 ± 0.50 over 2 seeds, not resolved) |")
    assert "| yes |" in _verdict(lines, "DRMARL with Q_CB beats the tuned reactive rule (mean and worst group)")

    # large: recirculation rate per group of each policy (a learner: per seed); DRMARL beats the induction rule on
    # both on the seed means, resolved on neither
    rates = {m: [0.20, 0.22] for m in ("reactive", "reactive (tuned)", "static (own group's forecast)")}
    rates |= {"induction (tuned)": [0.11, 0.13]}
    seeds = {m: [[0.20, 0.22], [0.20, 0.22]] for m in ("MARL (Year 4)", "DRMARL (random)", "DRMARL (exhaustive)")}
    seeds |= {"DRMARL (with Q_CB)": [[0.10, 0.11], [0.11, 0.14]]}

    def results(r):
        return [GroupResult("p", g + 1, "", [SimpleNamespace(recirculation_rate=x, throughput=1.0,
                                                             recirculation_amount=x)]) for g, x in enumerate(r)]

    per_seed = {m: [results(r) for r in v] for m, v in seeds.items()}
    res = {m: results(r) for m, r in rates.items()} | {m: results(np.mean(v, axis=0)) for m, v in seeds.items()}
    data = SimpleNamespace(res=res, per_seed=per_seed, seeds=[0, 1], gs_res=results([0.05, 0.05]), gs_groups=[0, 1])
    line = _verdict(render_large._claims(data), INDUCTION_CLAIMS[1])
    assert line.endswith("| yes | mean 11.50% vs 12.00% (-0.50 ± 1.00 over 2 seeds, not resolved), "
                         "worst 12.50% vs 13.00% (-0.50 ± 1.50 over 2 seeds, not resolved) |"), line


def test_a_paired_comparison_against_a_rule_uses_the_learners_seed_spread():
    assert versus([9.0, 10.0, 11.0], [12.0]) == "10.00% vs 12.00% (-2.00 ± 0.58 over 3 seeds, resolved)"
    assert versus([9.0, 10.0, 11.0], [9.5, 10.5, 11.5]) == "10.00% vs 10.50% (-0.50 ± 0.00 over 3 seeds, resolved)"
    assert versus([9.0, 13.0], [10.0]) == "11.00% vs 10.00% (+1.00 ± 2.00 over 2 seeds, not resolved)"
    assert versus([9.0], [10.0]) == "9.00% vs 10.00% (one seed)"


def test_the_simplified_analysis_counts_each_seeds_good_checkpoints():
    """Good checkpoints: within 1 point of the best any learner's checkpoint reaches; the test result follows them."""
    curves = {"MARL": [[31.4, 3.1, 31.4], [31.4, 31.4, 31.4]], "DRMARL (random)": [[31.4, 4.0, 4.2], [31.4] * 3],
              "DRMARL (with Q_CB)": [[31.4] * 3, [3.2, 31.4, 31.4]], "DRMARL (exhaustive)": [[3.1] * 3, [3.5] * 3]}
    data = SimpleNamespace(validation_worsts=curves)
    W = {"MARL": np.array([3.04, 30.9]), "DRMARL (random)": np.array([3.9, 30.9]),
         "DRMARL (with Q_CB)": np.array([30.9, 3.1]), "DRMARL (exhaustive)": np.array([3.04, 3.4])}
    (_, line) = render_simplified._settling(data, W, optimum=3.05)
    assert ("per seed: MARL 1/3, 0/3; DRMARL (random) 1/3, 0/3; DRMARL (with Q_CB) 0/3, 1/3; DRMARL (exhaustive) "
            "3/3, 3/3.") in line  # best 3.10 %: 4.0 is good, 4.2 is not
    assert "In 8 of 8 runs the test worst group is within 1 point of the floor's best (3.05%) exactly when" in line
    # three checkpoints are fewer than the last ten that make a run settled
    assert "Runs that settle there (their last 10 checkpoints all good): MARL 0 of 2, " in line
    assert "every seed settles" not in line


def test_the_simplified_analysis_says_which_learners_settle():
    """A learner whose every seed ends on ten good checkpoints settles; one seed that leaves them does not."""
    good, poor = [3.1] * 10, [31.4] * 10
    curves = {"MARL": [poor + good, poor + good], "DRMARL (exhaustive)": [poor + good, good + poor]}
    W = {"MARL": np.array([3.04, 3.04]), "DRMARL (exhaustive)": np.array([3.04, 3.04])}
    (_, line) = render_simplified._settling(SimpleNamespace(validation_worsts=curves), W, optimum=3.05)
    assert "(their last 10 checkpoints all good): MARL 2 of 2, DRMARL (exhaustive) 1 of 2." in line
    assert "MARL: every seed settles, so the result does not rest on checkpoint selection." in line
    assert "DRMARL (exhaustive): a seed that reaches the optimum may have found a good checkpoint" in line


def test_the_group_specific_learner_says_what_the_chute_price_does_to_it_on_validation_days():
    from chute_mapper.reports.compute import GS_PRICED

    data = SimpleNamespace(group_specific_validation={"MARL (group-specific)": [0.96, 0.94], GS_PRICED: [1.39, 1.24]},
                           labels=[f"g{i}" for i in range(9)])
    (_, line) = render_simplified._group_specific_price(data)
    assert "0.95% without it and 1.31% with it (per seed: 0.96 vs 1.39, 0.94 vs 1.24), lower without." in line
    data.group_specific_validation[GS_PRICED] = [0.90, 0.90]
    assert "not lower without" in render_simplified._group_specific_price(data)[1]
