import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st
from pettingzoo.test import api_test, parallel_api_test

from sim_node import parallel_env as pz
from sim_node.floor import InfeasibleActionError
from sim_node.parallel_env import ChuteMappingParallelEnv, project_onto_budget


def test_the_default_passes_pettingzoos_own_parallel_test():
    parallel_api_test(pz.parallel_env(), num_cycles=200)


def test_the_strict_mode_fails_that_test_by_raising():
    with pytest.raises(InfeasibleActionError, match="new chutes but only"):
        parallel_api_test(pz.parallel_env(over_budget="raise"), num_cycles=200)


def test_the_aec_factory_passes_pettingzoos_api_test():
    api_test(pz.env(), num_cycles=200)


@pytest.mark.parametrize("name", ["simplified", "large_scale"])
@pytest.mark.parametrize("over_budget", ["project", "fallback"])
def test_pettingzoo_parallel_api(request, name, over_budget):
    env = ChuteMappingParallelEnv(request.getfixturevalue(name), over_budget=over_budget)
    parallel_api_test(env, num_cycles=200)


def test_random_actions_are_mostly_over_budget_and_projected(simplified):
    """What parallel_api_test sends: random actions, most of them over the budget; each step is projected."""
    env = pz.parallel_env(scenario=simplified, group=1)
    env.reset(seed=0)
    while env.agents:
        actions = {a: env.action_space(a).sample() for a in env.agents}
        budget = env.floor.budget()
        _, _, _, _, infos = env.step(actions)
        granted = [infos[a]["granted"] for a in env.possible_agents]
        assert sum(granted) <= budget
        assert [infos[a]["requested"] for a in env.possible_agents] == [int(actions[a]) for a in env.possible_agents]
        assert all(info["projected"] == (sum(actions.values()) > budget) for info in infos.values())
    assert env.projected_steps > 0 and env.fallback_steps == 0


@given(st.lists(st.integers(0, 6), min_size=1, max_size=30), st.integers(0, 60))
def test_projection_never_exceeds_the_budget_or_a_request(requested, budget):
    got = project_onto_budget(requested, budget)
    want = np.array(requested)
    assert got.sum() <= budget and np.all(got <= want) and np.all(got >= 0)
    if want.sum() <= budget:
        assert np.array_equal(got, want)
    else:
        assert got.sum() == budget  # nothing wasted
        cut = got < want  # the largest requests are trimmed first, to within one chute of a common level
        assert got[cut].max() - got[cut].min() <= 1
        assert np.all(want[~cut] <= got[cut].min() + 1)
    assert np.array_equal(project_onto_budget(requested, budget), got)  # deterministic


def test_projection_trims_the_largest_requests_first():
    assert project_onto_budget([3, 1, 2, 0], 4).tolist() == [2, 1, 1, 0]
    assert project_onto_budget([3, 1, 3, 0], 5).tolist() == [2, 1, 2, 0]
    assert project_onto_budget([2, 2, 2], 3).tolist() == [1, 1, 1]
    assert project_onto_budget([2, 2, 2], 4).tolist() == [2, 1, 1]  # the chute left goes to the lowest index
    assert project_onto_budget([5, 5], 0).tolist() == [0, 0]


def test_an_unknown_over_budget_rule_is_refused(simplified):
    with pytest.raises(ValueError, match="over_budget must be one of project, raise, fallback"):
        ChuteMappingParallelEnv(simplified, over_budget="clip")


def test_budget_is_in_infos_and_state(simplified):
    env = ChuteMappingParallelEnv(simplified, group=3)
    obs, infos = env.reset(seed=1)
    assert all(info["budget"] == 10 for info in infos.values())
    assert env.state().shape == env.state_space.shape
    actions = {a: (1 if i < 4 else 0) for i, a in enumerate(env.possible_agents)}
    obs, rew, term, trunc, infos = env.step(actions)
    assert infos["dest_0"]["budget"] == 6 and not infos["dest_0"]["fallback"] and not infos["dest_0"]["projected"]
    assert infos["dest_0"]["requested"] == infos["dest_0"]["granted"] == 1
    assert set(obs) == set(env.possible_agents)


def test_over_budget_is_projected_by_default_raises_when_strict_and_is_a_fallback_when_asked(simplified):
    everyone = {f"dest_{i}": 1 for i in range(20)}  # 20 > 10
    env = ChuteMappingParallelEnv(simplified, group=1)
    env.reset(seed=0)
    _, _, _, _, infos = env.step(everyone)
    assert [infos[f"dest_{i}"]["granted"] for i in range(20)] == [1] * 10 + [0] * 10
    assert all(info["projected"] and info["requested"] == 1 and not info["fallback"] for info in infos.values())
    assert env.projected_steps == 1 and env.floor.budget() == 0

    env = ChuteMappingParallelEnv(simplified, group=1, over_budget="raise")
    env.reset(seed=0)
    with pytest.raises(InfeasibleActionError, match="20 new chutes but only 10"):
        env.step(everyone)
    assert env.floor.step_index == 0  # the floor did not move

    env = ChuteMappingParallelEnv(simplified, group=1, over_budget="fallback")
    env.reset(seed=0)
    _, _, _, _, infos = env.step(everyone)
    assert infos["dest_0"]["fallback"] and infos["dest_0"]["budget"] == 10 and infos["dest_0"]["granted"] == 0
    assert env.fallback_steps == 1


def test_episode_is_one_day_and_seeded(simplified):
    def run(seed):
        env = ChuteMappingParallelEnv(simplified)
        env.reset(seed=seed)
        steps = 0
        while env.agents:
            env.step({a: 0 for a in env.agents})
            steps += 1
        return steps, env.metrics()

    s, m1 = run(4)
    assert s == 10
    assert run(4)[1] == m1


def test_missing_agents_are_named(simplified):
    env = ChuteMappingParallelEnv(simplified)
    env.reset(seed=0)
    with pytest.raises(ValueError, match="no action for 1 agent"):
        env.step({a: 0 for a in env.possible_agents[1:]})


def test_the_usage_example_in_the_docs_runs():
    from conftest import ROOT

    text = (ROOT / "docs" / "model.md").read_text().split("### As a PettingZoo environment", 1)[1]
    code = text.split("```python\n", 1)[1].split("```", 1)[0]
    exec(compile(code, "docs/model.md", "exec"), {})
