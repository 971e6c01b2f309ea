"""ament_python package layout, as `ros2 pkg create --build-type ament_python` makes it.

The repository root is the ROS package `chute_mapper`; it ships two Python packages: `chute_mapper`
(learning, mapping, CLI, mapper node) and `sim_node` (the floor simulator and its node).
"""

from glob import glob

from setuptools import find_packages, setup

package_name = "chute_mapper"

setup(
    name=package_name,
    version="0.1.0",
    packages=find_packages(include=["chute_mapper", "chute_mapper.*", "sim_node", "sim_node.*"]),
    package_data={
        "sim_node": ["scenarios/*.yaml"],
        "chute_mapper": ["models/*/*", "config/*.xml"],
        "chute_mapper.learning.training": ["defaults/*.yaml"],
        "chute_mapper.mapping": ["tuned/*.yaml"],
    },
    data_files=[
        ("share/ament_index/resource_index/packages", ["resource/" + package_name]),
        ("share/" + package_name, ["package.xml"]),
        ("share/" + package_name + "/scenarios", glob("sim_node/scenarios/*.yaml")),
        ("share/" + package_name + "/config", glob("chute_mapper/config/*.xml")),  # the loopback-only DDS profile
        ("share/" + package_name + "/params", glob("params/*.yaml")),  # example params files, one per node
        ("share/" + package_name + "/launch", glob("launch/*.launch.py")),  # ros2 launch chute_mapper ...
    ],
    install_requires=["setuptools"],
    # colcon test runs pytest only for a package that declares it as a test dependency (else: 0 tests, success);
    # the versions are pinned in requirements.txt
    extras_require={"test": ["pytest", "pytest-timeout", "hypothesis"]},
    python_requires=">=3.11",
    zip_safe=True,
    maintainer="chute_mapper developers",
    maintainer_email="chute-mapper@example.com",
    description="DRMARL chute mapping for robotic sortation floors, as ROS 2 nodes",
    license="Apache-2.0",
    entry_points={
        "console_scripts": [
            "chute-mapper = chute_mapper.cli:main",
            "sim_node = sim_node.node:main",
            "mapper_node = chute_mapper.ros.mapper_node:main",
            "recorder = chute_mapper.ros.recorder_node:main",
        ],
    },
)
