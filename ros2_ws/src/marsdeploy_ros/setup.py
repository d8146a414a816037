from glob import glob

from setuptools import find_packages, setup

package_name = "marsdeploy_ros"

setup(
    name=package_name,
    version="0.2.0",
    packages=find_packages(exclude=["test"]),
    data_files=[
        ("share/ament_index/resource_index/packages", ["resource/" + package_name]),
        ("share/" + package_name, ["package.xml"]),
        ("share/" + package_name + "/launch", glob("launch/*_launch.py")),
        ("share/" + package_name + "/config", glob("config/*")),
    ],
    package_data={package_name: ["data/*"]},
    include_package_data=True,
    install_requires=["setuptools"],
    zip_safe=True,
    maintainer="marsdeploy",
    maintainer_email="marsdeploy@example.org",
    description="ROS 2 node graph for flight-software-in-the-loop tests of the wing deployment",
    license="Apache-2.0",
    entry_points={
        "console_scripts": [
            "simulator = marsdeploy_ros.simulator_node:main",
            "release_sequencer = marsdeploy_ros.sequencer_node:main",
            "monitor = marsdeploy_ros.monitor_node:main",
            "recorder = marsdeploy_ros.recorder_node:main",
        ],
        "marsdeploy.commands": ["graph = marsdeploy_ros.graph:register"],
    },
)
