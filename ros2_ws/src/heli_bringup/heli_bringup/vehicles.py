"""Several vehicles on one DDS domain: a vehicle is one stack under a namespace of its own.

Every stream, service and parameter of the stack has a relative name, so pushing the node namespace
(`__ns`) moves it under the vehicle's namespace. Two names are global by ROS convention: `/diagnostics`
(shared by every vehicle: each report names its node by its full name, `veh1/plant_simulator`) and
`/clock`. In lockstep the plant publishes the vehicle's simulated time on /clock and its peers (the
reference generator, and rclpy's time source of every node with use_sim_time) read it, so two lockstep
vehicles on one /clock would each take the other's ticks. A vehicle's nodes therefore remap `/clock` to
`<namespace>/clock`, all of them, the recorder included: each vehicle keeps a clock of its own. In the
root namespace nothing is remapped and /clock stays where ROS tools look for it.

The namespace is checked before anything starts (`check_namespace`, heli_runtime.namespaces): one line
names the value and the rule. No ROS import.
"""


def clock_topic(namespace):
    """The vehicle's /clock: `<namespace>/clock`, or /clock in the root namespace."""
    return f'{namespace}/clock' if namespace else '/clock'


def remappings(namespace):
    """The remap rules of every node of the vehicle (launch_ros `remappings`): /clock to the vehicle's."""
    return [('/clock', clock_topic(namespace))] if namespace else []


def ros_arguments(namespace):
    """The ROS arguments (after --ros-args) that put a node under `namespace` (checked) with its clock."""
    if not namespace:
        return []
    args = ['-r', f'__ns:={namespace}']
    for old, new in remappings(namespace):
        args += ['-r', f'{old}:={new}']
    return args


def diagnostic_name(namespace, node):
    """The DiagnosticStatus name of `node` of the vehicle: `veh1/plant_simulator`, or `plant_simulator`."""
    return f'{namespace.strip("/")}/{node}' if namespace else node


def parameter_sections(parameter_file):
    """{node name: its parameters} of a ROS parameter file, each section keyed `/**/<node>`, `<node>` or its
    full name (the first of a node's sections, where it has several)."""
    import yaml
    with open(parameter_file, encoding='utf-8') as f:
        doc = yaml.safe_load(f) or {}
    sections = {}
    for key, section in doc.items() if isinstance(doc, dict) else ():
        if isinstance(section, dict):
            sections.setdefault(str(key).rsplit('/', 1)[-1], dict(section.get('ros__parameters') or {}))
    return sections


def plant_settings(parameter_file):
    """The plant's parameters in a ROS parameter file, {} if it has none: what the recorder must match (timing,
    stream reliability)."""
    return parameter_sections(parameter_file).get('plant_simulator', {})
