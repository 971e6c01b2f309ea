"""The mapper's decisions on bad input, without DDS: a bad floor state is refused with a reason (the node logs and
counts it and keeps serving), a bad floor info or model is a clear error (the node refuses to start)."""

import shutil

import numpy as np
import pytest
import yaml
from safetensors.torch import load_file, save_file

from chute_mapper.learning.model_io import ModelError, resolve_model
from chute_mapper.ros.mapper_node import decide_state, floor_policy
from sim_node import topics as T
from sim_node.floor import FEATURE_NAMES


@pytest.fixture(scope="module")
def served(simplified):
    """(scenario, path, policy) as the mapper gets them from the sim's /floor/info, with the shipped model."""
    info = T.floor_info_text(simplified.config, FEATURE_NAMES, simplified.groups.labels, {})
    return floor_policy(info, "default", "dp")


def _state(scenario, day=0, **rows):
    obs = scenario.floor().reset(0, 1)
    table = {k: v.copy() for k, v in T.parse_table(T.state_msg(obs, day), T.STATE_FIELDS).items()}
    for field, value in rows.items():
        table[field][:] = value
    return T.table_msg(T.STATE_FIELDS, table, scenario.config.floor.n_destinations)


def test_a_good_state_gets_an_assignment_within_its_budget(simplified, served):
    scenario, path, policy = served
    assert scenario.name == "simplified" and path == resolve_model("default", "simplified")
    step, day, decision = decide_state(policy, _state(simplified, day=4))
    assert (step, day) == (0, 4)
    assert decision.action.shape == (20,) and 0 <= decision.action.sum() <= 10


@pytest.mark.parametrize("rows, error", [
    ({"chutes_available": -5}, "chutes_available is -5"),  # was AllocationError out of the solver
    ({"closed": 2}, "closed is 2"),
    ({"step": 500}, "step is 500"),
    ({"day": -3}, "day is -3"),
])
def test_a_bad_state_is_refused_with_a_topic_error_naming_field_and_value(simplified, served, rows, error):
    with pytest.raises(T.TopicError, match=error):
        decide_state(served[2], _state(simplified, **rows))


def test_a_floor_info_without_a_scenario_is_a_clear_error(simplified):
    info = yaml.safe_load(T.floor_info_text(simplified.config, FEATURE_NAMES, simplified.groups.labels, {}))
    del info["scenario"]
    with pytest.raises(T.TopicError, match="no 'scenario' key"):  # was KeyError: 'scenario'
        floor_policy(yaml.safe_dump(info), "default", "dp")


def test_a_model_with_a_nan_weight_is_refused_before_the_mapper_is_ready(tmp_path, simplified):
    model = tmp_path / "nan_model"
    shutil.copytree(resolve_model("default", "simplified"), model)
    tensors = load_file(str(model / "weights.safetensors"))
    name = next(k for k, v in tensors.items() if v.is_floating_point())
    tensors[name].view(-1)[0] = np.nan
    save_file(tensors, str(model / "weights.safetensors"))
    info = T.floor_info_text(simplified.config, FEATURE_NAMES, simplified.groups.labels, {})
    with pytest.raises(ModelError, match=f"tensor '{name}' has 1 non-finite"):
        floor_policy(info, str(model), "dp")
