import pytest
from pettingzoo.test import parallel_api_test

from sim_node.floor import InfeasibleActionError
from sim_node.parallel_env import ChuteMappingParallelEnv


@pytest.mark.parametrize("name", ["simplified", "large_scale"])
def test_pettingzoo_parallel_api(request, name):
    env = ChuteMappingParallelEnv(request.getfixturevalue(name), on_infeasible="fallback")
    parallel_api_test(env, num_cycles=200)


def test_budget_is_in_infos_and_state(simplified):
    env = ChuteMappingParallelEnv(simplified, group=3)
    obs, infos = env.reset(seed=1)
    assert all(info["budget"] == 10 for info in infos.values())
    assert env.state().shape == env.state_space.shape
    actions = {a: (1 if i < 4 else 0) for i, a in enumerate(env.possible_agents)}
    obs, rew, term, trunc, infos = env.step(actions)
    assert infos["dest_0"]["budget"] == 6 and not infos["dest_0"]["fallback"]
    assert set(obs) == set(env.possible_agents)


def test_over_budget_raises_by_default_and_is_counted_as_fallback_when_asked(simplified):
    env = ChuteMappingParallelEnv(simplified, group=1)
    env.reset(seed=0)
    everyone = {a: 1 for a in env.possible_agents}  # 20 > 10
    with pytest.raises(InfeasibleActionError, match="20 new chutes but only 10"):
        env.step(everyone)
    env = ChuteMappingParallelEnv(simplified, group=1, on_infeasible="fallback")
    env.reset(seed=0)
    _, _, _, _, infos = env.step(everyone)
    assert infos["dest_0"]["fallback"] and infos["dest_0"]["budget"] == 10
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
