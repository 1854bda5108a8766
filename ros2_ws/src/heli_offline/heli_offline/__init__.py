"""heli_offline: the closed loop without ROS (scenarios, the Python loop and its compiled core, metrics, figures)."""
