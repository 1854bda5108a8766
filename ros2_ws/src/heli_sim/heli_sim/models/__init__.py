"""The plant models, one folder each: the dynamics (Python reference and compiled right-hand side) and
its constant sets (YAML files), registered by name in heli_sim.models.registry. No ROS import."""
