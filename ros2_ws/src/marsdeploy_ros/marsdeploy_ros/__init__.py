"""ROS 2 node graph for flight-software-in-the-loop tests of the wing deployment.

Nodes are thin glue: all physics, limits and evaluation come from ``sim_core``.
"""
