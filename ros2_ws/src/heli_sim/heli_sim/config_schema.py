from heli_runtime.config_schema import *  # noqa: F401,F403  TEMPORARY until heli_studies imports move
from heli_runtime.config_schema import ConfigError, Section, check_number, check_vector, load_yaml_mapping, resolve_named_file  # noqa: F401
