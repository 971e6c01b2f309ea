"""Issue 11's evaluation section: written between its markers from docs/shift.json, kept when results.md is
rebuilt, and stating each of the issue's goals with the measured number."""

import json
from pathlib import Path

from chute_mapper.reports.results import keep_sections
from chute_mapper.reports.shift_report import COMMAND, END, START, goals, markdown, write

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
    assert len(rows) == 6  # false alarms, detection, and per guard: out of set and in set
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
