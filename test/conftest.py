import os
import random
import sys
import tempfile
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

# DDS stays on loopback, and every test run gets its own domain so concurrent runs never cross.
DOMAIN = int(os.environ.get("CHUTE_MAPPER_TEST_DOMAIN") or random.SystemRandom().randint(1, 101))
# localhost_env: ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST, Fast DDS with the project's profile (UDP on 127.0.0.1 only)
from chute_mapper.ros.dds import localhost_env  # noqa: E402

localhost_env(os.environ)
os.environ["ROS_DOMAIN_ID"] = str(DOMAIN)
os.environ.setdefault("ROS_LOG_DIR", tempfile.mkdtemp(prefix="chute_mapper_test_ros_log_"))


@pytest.fixture(scope="session")
def simplified():
    from sim_node.scenario import Scenario

    return Scenario.load("simplified")


@pytest.fixture(scope="session")
def large_scale():
    from sim_node.scenario import Scenario

    return Scenario.load("large_scale")
