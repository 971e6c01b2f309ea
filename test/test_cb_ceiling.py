"""The ceiling on Q_CB's hit rate: the same days and truth as Q_CB's evaluation, the day itself untouched."""

import pytest
import torch

from chute_mapper.learning.qnet import BanditNet, SharedQNet
from chute_mapper.learning.training.cb import evaluate_cb
from chute_mapper.learning.training.cb_ceiling import hit_ceiling
from chute_mapper.learning.training.config import default_train_config
from chute_mapper.learning.training.loop import net_shape


@pytest.fixture(scope="module")
def nets(simplified):
    cfg = default_train_config("simplified")
    torch.manual_seed(3)
    policy = SharedQNet(net_shape(simplified, cfg, tuple(cfg.hidden)))
    cb = BanditNet(net_shape(simplified, cfg, tuple(cfg.cb.hidden)), len(simplified.groups))
    return cfg, policy, cb


def test_q_cbs_hit_rate_is_its_evaluations_on_the_same_days(simplified, nets):
    cfg, policy, cb = nets
    c = hit_ceiling(simplified, cfg, policy, days=2, seed=5, draws=3, cb=cb)
    ev = evaluate_cb(simplified, cfg, cb, policy, days=2, seed=5)
    # the fresh draws leave the day alone: the same states, the same realised worst group at every step
    assert c.steps == ev.steps == 2 * simplified.config.floor.n_steps
    assert c.cb_hit_rate == pytest.approx(ev.argmin_hit_rate)
    assert c.random_hit_rate == pytest.approx(1 / 9) and c.draws == 3
    assert all(0.0 <= x <= 1.0 for x in (c.ceiling, c.expected_hit_rate, c.cb_expected_hit_rate))


def test_the_ceiling_is_one_when_the_draws_are_the_days_own_noise(simplified, nets):
    cfg, policy, _ = nets
    own = hit_ceiling(simplified, cfg, policy, days=1, seed=5, draws=2, noise=lambda floor, step, k: floor.noise)
    fresh = hit_ceiling(simplified, cfg, policy, days=1, seed=5, draws=2)
    assert own.ceiling == own.expected_hit_rate == 1.0 and own.cb_hit_rate is None
    assert fresh.ceiling < 1.0  # the realised draw decides the worst group at some steps: no predictor can know it


def test_draws_must_be_positive(simplified, nets):
    cfg, policy, _ = nets
    with pytest.raises(ValueError, match="draws must be at least 1, got 0"):
        hit_ceiling(simplified, cfg, policy, days=1, seed=5, draws=0)


def test_the_documented_ceiling_is_its_commands_output():
    """docs/learning_ablation.md's ceiling section is what the report writes from docs/cb_ceiling.json."""
    import json
    from pathlib import Path

    from chute_mapper.reports import cb_ceiling

    docs = Path(__file__).resolve().parents[1] / "docs"
    m = json.loads((docs / "cb_ceiling.json").read_text())
    text = (docs / "learning_ablation.md").read_text()
    section = text[text.index(cb_ceiling.START): text.index(cb_ceiling.END) + len(cb_ceiling.END)]
    assert section == "\n".join(cb_ceiling.markdown(m))
    assert {r["floor"] for r in m["rows"]} == {"simplified", "large_scale"}
    assert all(r["ceiling"] <= 1.0 and r["steps"] > 0 for r in m["rows"])



@pytest.mark.parametrize("worst_case", ["reward", "return"])
def test_full_feedback_observes_every_groups_truth_and_the_day_goes_on_as_under_bandit_feedback(simplified, nets,
                                                                                                 worst_case):
    """cb.feedback: full sees, for a step's (state, action), the targets Q_CB is judged against; its entry for the
    group the step ran under is what bandit feedback sees, and the day continues identically."""
    import numpy as np

    from chute_mapper.learning.training.cb import feedback_step, judged_steps, marl_value
    from chute_mapper.learning.training.controller import VDNController
    from chute_mapper.learning.training.loop import reward_scale

    base, policy, _ = nets
    cfg = base.with_overrides(worst_case=worst_case)
    value = marl_value(policy) if worst_case == "return" else None
    controller = VDNController(policy.eval(), simplified.config.floor)
    scale, G = reward_scale(simplified), len(simplified.groups)
    steps = 0
    for st in judged_steps(simplified, cfg, policy, days=1, seed=5):
        g = steps % G
        snap = st.floor.snapshot()
        _, y_full = feedback_step(st.floor, st.actions, g, True, scale, cfg.gamma, value, controller.observation)
        after_full = st.floor.observe()
        st.floor.restore(snap)
        _, y_bandit = feedback_step(st.floor, st.actions, g, False, scale, cfg.gamma, value, controller.observation)
        after_bandit = st.floor.observe()
        st.floor.restore(snap)
        np.testing.assert_allclose(y_full, st.truth, rtol=1e-6, atol=1e-9)
        assert y_full[g] == pytest.approx(y_bandit, rel=1e-6, abs=1e-9)
        assert (after_full.features() == after_bandit.features()).all()
        steps += 1
    assert steps == simplified.config.floor.n_steps


def test_the_reading_says_whether_the_best_q_cb_meets_the_goal_below_or_within_the_ceiling():
    from chute_mapper.reports.cb_ceiling import _reading

    def row(floor, method, ceiling, hit):
        return {"floor": floor, "method": method, "states": "its own", "ceiling": ceiling, "cb_hit_rate": hit}

    met, short, gap = _reading([row("simplified", "a", 1.0, 0.5), row("simplified", "b", 1.0, 0.9),
                                row("large_scale", "a", 0.5, 0.1), row("other", "c", 0.9, 0.7)])
    assert "reaches 90 % (b): the goal is met" in met
    assert "below the issue's 80 %" in short and "reaches 10 %" in short
    assert gap.startswith("- other") and "reaches 70 % (c): the gap is the predictor's" in gap
