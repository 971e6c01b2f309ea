"""The launcher's progress lines: at most one per interval, only when a step was heard, counted per day."""

from launch_scripts.progress import DayProgress


def test_a_line_every_interval_with_the_last_step_and_the_fallback_count():
    p = DayProgress(n_steps=132, every_s=10.0)
    assert p.line(0.0) is None  # nothing heard yet
    for s in range(5):
        p.outcome(0, s, fallback=s == 3)
    assert p.line(5.0) is None  # too soon
    assert p.line(10.0) == "day 0: step 5/132, 1 on the fallback so far"
    assert p.line(25.0) is None  # no new step since the last line
    p.outcome(0, 5, fallback=True)
    assert p.line(26.0) == "day 0: step 6/132, 2 on the fallback so far"
    p.outcome(1, 0, fallback=False)  # a new day starts its own count
    assert p.line(40.0) == "day 1: step 1/132, 0 on the fallback so far"


def test_a_late_outcome_of_an_earlier_step_does_not_move_progress_back():
    p = DayProgress(n_steps=10, every_s=0.0)
    p.outcome(2, 7, False)
    p.outcome(2, 6, False)
    assert p.line(1.0) == "day 2: step 8/10, 0 on the fallback so far"
