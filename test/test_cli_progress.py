"""Long commands show progress on stderr (issue 12, "Tools"), silent with --no-progress and for library callers;
train's --episodes and --cb-episodes cover what their help says."""

import pytest

from chute_mapper.cli import DayBar, main
from chute_mapper.learning.model_io import read_manifest
from chute_mapper.mapping.baselines import ReactivePolicy
from chute_mapper.mapping.evaluation import days_reported_to, evaluate
from conftest import ROOT

SHIPPED_SIMPLIFIED = ROOT / "chute_mapper" / "models" / "simplified"


def test_evaluate_reports_each_test_day_only_when_asked(simplified, capsys):
    floor, policy, labels = simplified.floor(), ReactivePolicy(simplified.config.floor), simplified.groups.labels
    calls = []
    quiet = evaluate(floor, policy, [0, 1], 2, [0], labels)
    loud = evaluate(floor, policy, [0, 1], 2, [0], labels, on_day=lambda done, total: calls.append((done, total)))
    assert calls == [(1, 4), (2, 4), (3, 4), (4, 4)]
    assert [r.to_dict() for r in loud] == [r.to_dict() for r in quiet]
    with days_reported_to(lambda done, total: calls.append(total)):  # for evaluations a library function runs
        evaluate(floor, policy, [0], 1, [0, 1], labels)
    evaluate(floor, policy, [0], 1, [0], labels)  # outside the block: silent again
    assert calls[4:] == [2, 2]
    assert capsys.readouterr() == ("", "")


def test_day_bar_opens_one_bar_per_evaluation(capsys):
    bar = DayBar("test days")
    for done in (1, 2, 3):
        bar(done, 3)
    assert bar.bar is None and "test days" in capsys.readouterr().err
    DayBar("test days", enabled=False)(1, 1)
    assert capsys.readouterr().err == ""


def test_evaluate_command_shows_a_bar_on_stderr_unless_no_progress(capsys):
    args = ["evaluate", "--scenario", "simplified", "--policy", "reactive,static", "--groups", "1,2", "--days", "1"]
    assert main(args) == 0
    out, err = capsys.readouterr()
    assert "evaluate:" in err and "/4" in err and "evaluate:" not in out
    assert main(args + ["--no-progress"]) == 0
    assert capsys.readouterr().err == ""


def test_cb_episodes_sets_q_cb_and_the_stages_are_announced(tmp_path, capsys):
    out = tmp_path / "cb"
    assert main(["train", "--algo", "cb", "--scenario", "simplified", "--marl-model", str(SHIPPED_SIMPLIFIED),
                 "--cb-episodes", "2", "--episodes", "7", "--summary-days", "1", "--out", str(out)]) == 0
    err = capsys.readouterr().err
    assert "training Q_CB (2 episodes, --cb-episodes), exploring with" in err and "--episodes does not apply" in err
    m = read_manifest(out)
    assert m.kind == "cb" and m.training.episodes == 2 and m.training.config["cb"]["episodes"] == 2


def test_drmarl_with_cb_names_the_episodes_of_each_stage_and_shows_the_test_days(tmp_path, capsys):
    out = tmp_path / "d"
    assert main(["train", "--algo", "drmarl", "--group-selection", "cb", "--scenario", "simplified", "--episodes", "1",
                 "--cb-episodes", "2", "--summary-days", "1", "--out", str(out)]) == 0
    err = capsys.readouterr().err
    assert ("training the exploring MARL policy (1 episode, --episodes), then Q_CB (2 episodes, --cb-episodes), "
            "then DRMARL (1 episode, --episodes)") in err
    assert "evaluating:" in err and "/9 [" in err  # the manifest's test days on every group, which train nothing
    assert read_manifest(out / "prereq_cb").training.episodes == 2
    assert read_manifest(out / "prereq_cb" / "marl").training.episodes == 1
    assert read_manifest(out).training.episodes == 1


@pytest.mark.parametrize("args", [["--algo", "marl"], ["--algo", "drmarl", "--group-selection", "random"],
                                  ["--algo", "drmarl", "--group-selection", "cb", "--cb-model", "x"]])
def test_cb_episodes_where_no_q_cb_is_trained_is_a_one_line_error(tmp_path, capsys, args):
    assert main(["train", *args, "--scenario", "simplified", "--cb-episodes", "3", "--out", str(tmp_path / "m")]) == 2
    err = capsys.readouterr().err
    assert err.startswith("chute-mapper: error: --cb-episodes:") and err.count("\n") == 1


def test_episodes_help_says_what_it_covers(capsys):
    with pytest.raises(SystemExit):
        main(["train", "--help"])
    text = " ".join(capsys.readouterr().out.split())
    assert "episodes of Q' training" in text and "not Q_CB's own episodes (--cb-episodes)" in text
    assert "--cb-episodes CB_EPISODES episodes of Q_CB (Algorithm 1)" in text
