"""The results report end to end on the quick plan: every section, figure and claim is produced and reused."""

import re

import pytest

from chute_mapper.reports.claims import paired, resolved
from chute_mapper.reports.results import PLANS, build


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
    assert len(verdicts) == 16  # with one claim per floor against the tuned reactive rule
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
