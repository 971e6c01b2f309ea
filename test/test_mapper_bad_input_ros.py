"""A real mapper_node process fed bad input over DDS by this test (in the sim's place): a bad floor state is
refused and counted and the mapper keeps serving; a floor info without its scenario, or a model with a NaN weight,
ends it with status 3 and one error naming the problem."""

from __future__ import annotations

import shutil
import time

import numpy as np
import pytest
import yaml
from safetensors.torch import load_file, save_file

from conftest import DOMAIN
from launch_scripts.processes import NodeProcess, ros_env
from ros_helpers import spun_node, wait_until
from sim_node import topics as T
from sim_node.floor import FEATURE_NAMES
from sim_node.node_runtime import publisher, subscription

pytestmark = pytest.mark.ros


@pytest.fixture(scope="module")
def ros():
    """An rclpy node of the test process, spun in a background thread."""
    with spun_node("test_bad_input") as node:
        yield node




def _info(scenario) -> dict:
    return yaml.safe_load(T.floor_info_text(scenario.config, FEATURE_NAMES, scenario.groups.labels, {}))


def _publish_info(ros, info: dict):
    from std_msgs.msg import String

    pub = publisher(ros, T.FLOOR_INFO)  # latched: the mapper gets it when it joins
    pub.publish(String(data=yaml.safe_dump(info, sort_keys=False)))
    return pub


def _mapper(model, tmp_path):
    return NodeProcess.node("mapper", "mapper_node", {"model": model}, ros_env(DOMAIN, tmp_path / "ros_log"),
                            tmp_path)


def test_a_bad_floor_state_is_refused_and_counted_and_the_mapper_keeps_serving(ros, tmp_path, simplified):
    answers = []
    info_pub = _publish_info(ros, _info(simplified))
    state_pub = publisher(ros, T.FLOOR_STATE)
    sub = subscription(ros, T.ASSIGNMENT, lambda m: answers.append(T.step_day(T.parse_table(m))))
    mapper = _mapper("default", tmp_path)
    try:
        mapper.wait_ready(60)
        wait_until(lambda: state_pub.get_subscription_count() >= 1 and sub.get_publisher_count() >= 1, 30,
              "the mapper's endpoints")
        obs = simplified.floor().reset(0, 1)
        bad = T.parse_table(T.state_msg(obs, 0), T.STATE_FIELDS)
        bad["chutes_available"] = np.full(20, -5, dtype=np.int32)
        state_pub.publish(T.table_msg(T.STATE_FIELDS, bad, 20))  # was: AllocationError, the mapper died
        state_pub.publish(T.state_msg(obs, 1))
        wait_until(lambda: len(answers) >= 1, 30, "the answer to the good state")
        time.sleep(0.5)  # an answer to the bad state would have come by now
        alive = mapper.returncode is None
    finally:
        code = mapper.stop()
        for ent in (info_pub, state_pub):
            ros.destroy_publisher(ent)
        ros.destroy_subscription(sub)
    assert alive, mapper.output()
    assert answers == [(0, 1)]
    out = mapper.output()
    assert "refusing a floor state (1 refused so far): floor state field chutes_available is -5" in out, out
    assert "Traceback" not in out and code == 0


@pytest.mark.parametrize("case", ["no scenario in the floor info", "a NaN weight"])
def test_an_unusable_floor_info_or_model_ends_the_mapper_with_one_clear_error(ros, tmp_path, simplified, case):
    info, model = _info(simplified), "default"
    if case == "a NaN weight":
        model = tmp_path / "nan_model"
        from chute_mapper.learning.model_io import resolve_model

        shutil.copytree(resolve_model("default", "simplified"), model)
        tensors = load_file(str(model / "weights.safetensors"))
        name = next(k for k, v in tensors.items() if v.is_floating_point())
        tensors[name].view(-1)[0] = float("nan")
        save_file(tensors, str(model / "weights.safetensors"))
        expected = f"mapper_node: error: {model / 'weights.safetensors'}: tensor '{name}' has 1 non-finite"
    else:
        del info["scenario"]
        expected = "mapper_node: error: floor info has no 'scenario' key"
    info_pub = _publish_info(ros, info)
    mapper = _mapper(str(model), tmp_path)
    try:
        mapper.proc.wait(60)
    finally:
        code = mapper.stop()
        ros.destroy_publisher(info_pub)
    out = mapper.output()
    assert code == 3 and expected in out and "READY" not in out and "Traceback" not in out, out


def _induction(step, day, n):
    return T.table_msg(T.INDUCTION_FIELDS, {"step": step, "day": day, "arrived": np.ones(n, dtype=np.int32)}, n)


def test_bad_induction_is_warned_about_once_a_day_and_the_mapper_keeps_serving(ros, tmp_path, simplified):
    """A wrong-sized induction table (twice), a day that starts mid-way, an earlier day's induction: one warning
    each, no crash, and the next state is answered (by the unguarded model)."""
    answers = []
    info_pub = _publish_info(ros, _info(simplified))
    state_pub, ind_pub = publisher(ros, T.FLOOR_STATE), publisher(ros, T.FLOOR_INDUCTION)
    sub = subscription(ros, T.ASSIGNMENT, lambda m: answers.append(T.step_day(T.parse_table(m))))
    mapper = _mapper("default", tmp_path)
    try:
        mapper.wait_ready(60)
        wait_until(lambda: min(state_pub.get_subscription_count(), ind_pub.get_subscription_count(),
                          sub.get_publisher_count()) >= 1, 30, "the mapper's endpoints")
        obs = simplified.floor().reset(0, 1)
        state_pub.publish(T.state_msg(obs, 0))
        wait_until(lambda: len(answers) >= 1, 30, "the answer to day 0's first state")
        for msg in (_induction(0, 0, 19), _induction(1, 0, 19), _induction(4, 1, 20), _induction(3, 0, 20)):
            ind_pub.publish(msg)  # the floor has 20 destinations; day 1 heard from step 4; day 0 after day 1
        time.sleep(0.5)
        state_pub.publish(T.state_msg(obs, 1))
        wait_until(lambda: len(answers) >= 2, 30, "the answer to day 1's state")
        alive = mapper.returncode is None
    finally:
        code = mapper.stop()
        for ent in (info_pub, state_pub, ind_pub):
            ros.destroy_publisher(ent)
        ros.destroy_subscription(sub)
    out = mapper.output()
    assert alive and answers == [(0, 0), (0, 1)], out
    assert out.count("counts are shaped (19,)") == 1 and "day 0: shift monitor: step 0: counts are shaped" in out
    assert "day 1: shift monitor: got step 4, expected 0: the day starts mid-way" in out
    assert "day 1: ignoring floor/induction of day 0 (step 3): day 1 is being served" in out
    assert out.count("[mapper_node]: day ") == 3 and "Traceback" not in out and code == 0, out  # one warning each
