"""Launch the deployment graph: simulator, release sequencer, monitor and MCAP recorder.

    ros2 launch marsdeploy_ros deployment_launch.py [params_file:=FILE] [record:=out.mcap]
        [config_file:=FILE] [F:=0.7] [T_SR:=1.0] [real_time_factor:=1.0]

All four nodes read one parameters file (config/deployment.yaml by default). The deployment is
sim_core configuration: the simulator, the sequencer and the monitor each get the same
``config_file`` and the same shorthands F and T_SR (overrides of deployment.F / deployment.T_SR),
so they run one configuration; each reports its hash and the monitor checks that they agree.
"""

import os

from ament_index_python.packages import get_package_share_directory
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument, SetEnvironmentVariable
from launch.substitutions import EnvironmentVariable, LaunchConfiguration
from launch_ros.actions import Node

from sim_core.interface.dds import LOOPBACK_PROFILE


def generate_launch_description() -> LaunchDescription:
    share = get_package_share_directory("marsdeploy_ros")
    params = LaunchConfiguration("params_file")
    args = [
        DeclareLaunchArgument(
            "params_file", default_value=os.path.join(share, "config", "deployment.yaml")
        ),
        DeclareLaunchArgument("record", default_value="deployment.mcap"),
        # .nan: the configuration's own value (defaults: the paper's F 0.7, T_SR 1.0 s)
        DeclareLaunchArgument("F", default_value=".nan"),
        DeclareLaunchArgument("T_SR", default_value=".nan"),
        DeclareLaunchArgument("real_time_factor", default_value="1.0"),
        DeclareLaunchArgument("config_file", default_value=""),
        DeclareLaunchArgument(
            "fastdds_profile",
            default_value=EnvironmentVariable(
                "FASTRTPS_DEFAULT_PROFILES_FILE",
                # the loopback profile ships with sim_core (the package holds no copy of it)
                default_value=str(LOOPBACK_PROFILE),
            ),
        ),
    ]
    # the same deployment parameters for every node that reads the sim_core configuration
    deployment = {
        "config_file": LaunchConfiguration("config_file"),
        "F": LaunchConfiguration("F"),
        "T_SR": LaunchConfiguration("T_SR"),
    }
    return LaunchDescription(
        [
            *args,
            SetEnvironmentVariable(
                "FASTRTPS_DEFAULT_PROFILES_FILE", LaunchConfiguration("fastdds_profile")
            ),
            Node(
                package="marsdeploy_ros",
                executable="monitor",
                name="monitor",
                output="screen",
                parameters=[params, deployment],
            ),
            Node(
                package="marsdeploy_ros",
                executable="recorder",
                name="recorder",
                output="screen",
                parameters=[params, {"output": LaunchConfiguration("record")}],
            ),
            Node(
                package="marsdeploy_ros",
                executable="release_sequencer",
                name="release_sequencer",
                output="screen",
                parameters=[params, deployment],
            ),
            Node(
                package="marsdeploy_ros",
                executable="simulator",
                name="simulator",
                output="screen",
                parameters=[
                    params,
                    deployment,
                    {"real_time_factor": LaunchConfiguration("real_time_factor")},
                ],
            ),
        ]
    )
