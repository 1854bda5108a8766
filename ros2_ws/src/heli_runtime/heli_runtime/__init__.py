"""The stack's wiring contract, shared by every heli node: topic names, QoS profiles, time helpers, and
the parameter declarations' loader (param_schema, no ROS) with its rclpy side (params).

Installed by heli_msgs beside its generated message modules, because the topic names and their QoS are
as much a part of the interface as the message types are.
"""
