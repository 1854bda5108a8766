"""The controller's stream authentication and its security report, without ROS.

`InputAuth` holds the signer of the servo commands (heli_runtime.signing.CommandSigner, link `link_id`,
when a `command_key_file` is given) and a heli_runtime.stream_auth.StreamGuard for each input: measured_state
(written by the sensor_noise node, link 3 by default) and reference (the reference generator, link 4).
With `command_auth` on (the default) only samples signed with the key of `command_key_file` are handed to
the loop, and without a key the controller refuses to start; with it off, the explicit opt-out, every
sample is. A sample refused here never reaches the loop's input checks (heli_control.input_checks).
"""

from heli_runtime.signing import CommandSigner, load_key_parameter
from heli_runtime.stream_auth import REFERENCE_TYPE, STATE_TYPE, StreamGuard, reader_key

WHAT = 'measurements and references'
WRITERS = 'the sensor_noise node and the reference generator sign'


class InputAuth:
    """`settings`: the controller's parameter values by name (command_auth, command_key_file,
    command_max_skew, link_id); `warn(kind, text)` reports a refusal (throttled per kind by the node),
    `log(level, text)` the opt-out at start."""

    def __init__(self, settings, warn, log):
        key_file = settings['command_key_file']
        self.signer = CommandSigner(load_key_parameter(key_file), settings['link_id']) if key_file else None
        key = reader_key(settings, WHAT, WRITERS)
        if key is None:
            log('warn', 'command_auth off: measurements and references are not authenticated, any writer on '
                'measured_state and reference is used')
        skew = settings['command_max_skew']
        self.measurement = StreamGuard('measured_state', STATE_TYPE, key, warn, 'measured_state sample',
                                       'measurement', 'measurements', 'sensor_noise node', skew,
                                       warn_prefix='measured_state ')
        self.reference = StreamGuard('reference', REFERENCE_TYPE, key, warn, 'reference sample', 'reference',
                                     'references', 'reference generator', skew, warn_prefix='reference ')
        self.on = key is not None

    @property
    def verifying_ns(self):
        """The time inside both verifiers (ns, total)."""
        return self.measurement.verifying_ns + self.reference.verifying_ns

    def status(self, level, message, values, measurement_writers, reference_writers):
        """The controller's /diagnostics (level, message) from the loop's `level` and `message` ('ok',
        'warn' or 'error'), with the guards' figures added to `values`: 'error' and the problem when a
        stream had refused samples since the previous report, a second writer or a second link; 'warn'
        while authentication is off and all is well."""
        problems = [p for p in (self.measurement.report(values, measurement_writers),
                                self.reference.report(values, reference_writers)) if p]
        values['input verification time (s, total)'] = f'{self.verifying_ns * 1e-9:.6f}'
        if problems:
            return 'error', '; '.join([message] + problems)
        if not self.on and level == 'ok':
            return 'warn', f'{message}; input authentication off (command_auth off)'
        return level, message
