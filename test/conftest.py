import os
import random

import pytest

# DDS stays on loopback, and every test run gets its own domain so concurrent runs never cross.
os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
os.environ.setdefault("ROS_DOMAIN_ID", str(random.SystemRandom().randint(1, 101)))


@pytest.fixture(scope="session")
def simplified():
    from sim_node.scenario import Scenario

    return Scenario.load("simplified")


@pytest.fixture(scope="session")
def large_scale():
    from sim_node.scenario import Scenario

    return Scenario.load("large_scale")
