"""Tools over recorded deployments: MCAP inspection, evaluation, export and replay.

Reading needs only ``mcap`` and ``mcap-ros2-support`` (no ROS install); replay needs rclpy.
"""
