"""The vocabulary shared by the simulation, the ROS 2 nodes and the tools; no ROS, no physics.

Everything here is plain data or plain encoding, so an offline run, a node of the graph and a
reader of a recording speak the same words without importing one another:

* :mod:`.names`: run statuses, event kinds, the failure texts, the bodies and the wings;
* :mod:`.contract`: the graph's topics, message types, frames, QoS (as plain data) and the named
  channels of the loads topic;
* :mod:`.messages`: one published instant as a plain dataclass and its ROS 2 message contents
  (dicts that the CDR encoder and the rclpy nodes both fill from);
* :mod:`.ros2msg`: full ``ros2msg`` definitions (the MCAP schema text) from the installed .msg files;
* :mod:`.cdr`: CDR encoding of those messages from their definitions (and a fixed layout: one
  shape's bytes with only its numbers rewritten);
* :mod:`.streams`: the graph's every-sample messages as CDR bytes, written in place, and the
  readers of the two the recorder and the monitor take apart (odometry, loads);
* :mod:`.mcap_writer`: MCAP files in the ROS 2 profile, as rosbag2 writes them.

Rule (tests/test_layering.py): nothing in this package imports the rest of ``sim_core``, rclpy,
``marsdeploy_ros`` or ``marsdeploy_tools``.
"""
