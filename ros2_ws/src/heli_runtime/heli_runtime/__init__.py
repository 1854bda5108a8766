"""The runtime every heli node shares: the node main loop and its stop path (node_main), real-time settings
(realtime), the numba cache folder (jit), parameters declared from one YAML file per node (param_schema, no
ROS, and its rclpy side params), diagnostics, the CDR codec of the stream messages (wire), servo-command
signing (signing), topic names and QoS (topics), time helpers (timeutil) and schedules (schedule).
"""
