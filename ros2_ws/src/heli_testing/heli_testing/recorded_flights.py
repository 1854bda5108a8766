"""A lockstep flight of the paper scenario recorded in the one-process harness, for the bag tools' tests."""

import contextlib


@contextlib.contextmanager
def recorded_lockstep_stack(path, domain_id, duration):
    """The paper scenario's lockstep stack for `duration` simulated s on `domain_id`, heli_record in the same
    process recording it into `path`: yields (stack, recording), for the caller to hook the stack and fly it
    (`stack.spin_until_done`). The stack is closed on leaving; the recording is the caller's to close (or,
    as a killed recorder, to leave unclosed)."""
    from heli_bags.recorder import BagRecording
    from heli_bringup.harness import Stack
    from heli_offline.scenario import load_scenario
    scenario = load_scenario('paper', {'duration': duration})
    recording = BagRecording(path, scenario, 'lockstep')
    with Stack(scenario, 'lockstep', 'events', domain_id, duration, extra_nodes=recording.extra_nodes()) as stack:
        yield stack, recording
