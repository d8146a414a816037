"""Launch the deployment graph: simulator, release sequencer, monitor and MCAP recorder.

    ros2 launch marsdeploy_ros deployment_launch.py [params_file:=FILE] [record:=out.mcap]
        [F:=0.7] [T_SR:=1.0] [real_time_factor:=1.0]

All four nodes read one parameters file (config/deployment.yaml by default); the arguments
override the most used parameters.
"""

import os

from ament_index_python.packages import get_package_share_directory
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument, SetEnvironmentVariable
from launch.substitutions import EnvironmentVariable, LaunchConfiguration
from launch_ros.actions import Node


def generate_launch_description() -> LaunchDescription:
    share = get_package_share_directory("marsdeploy_ros")
    params = LaunchConfiguration("params_file")
    args = [
        DeclareLaunchArgument(
            "params_file", default_value=os.path.join(share, "config", "deployment.yaml")
        ),
        DeclareLaunchArgument("record", default_value="deployment.mcap"),
        DeclareLaunchArgument("F", default_value="0.7"),
        DeclareLaunchArgument("T_SR", default_value="1.0"),
        DeclareLaunchArgument("real_time_factor", default_value="1.0"),
        DeclareLaunchArgument(
            "fastdds_profile",
            default_value=EnvironmentVariable(
                "FASTRTPS_DEFAULT_PROFILES_FILE",
                default_value=os.path.join(share, "config", "fastdds_loopback.xml"),
            ),
        ),
    ]
    return LaunchDescription([
        *args,
        SetEnvironmentVariable("FASTRTPS_DEFAULT_PROFILES_FILE", LaunchConfiguration("fastdds_profile")),
        Node(package="marsdeploy_ros", executable="monitor", name="monitor", parameters=[params],
             output="screen"),
        Node(package="marsdeploy_ros", executable="recorder", name="recorder", output="screen",
             parameters=[params, {"output": LaunchConfiguration("record")}]),
        Node(package="marsdeploy_ros", executable="release_sequencer", name="release_sequencer",
             output="screen", parameters=[params, {"T_SR": LaunchConfiguration("T_SR")}]),
        Node(package="marsdeploy_ros", executable="simulator", name="simulator", output="screen",
             parameters=[params, {"F": LaunchConfiguration("F"),
                                  "real_time_factor": LaunchConfiguration("real_time_factor")}]),
    ])  # fmt: skip
