"""A reader's authentication of one signed stream and its security report, without ROS.

`StreamGuard` decides whether a sample of its stream may be acted on: with `command_auth` on (the default)
only one signed with the key of `command_key_file` and newer than the last accepted one of its link
(heli_runtime.signing.Verifier); with `command_auth` off, the user's explicit opt-out, every one. Either
way it keeps the link ids of the samples it let through. Its report for /diagnostics adds the figures and
names the security problem: samples refused since the previous report, a second writer on the stream
(the graph's publisher count) or samples from a second link. The plant guards servo_command
(heli_sim.command_guard), the sensor-noise node true_state, the controller measured_state and reference.

`guard_settings` reads the two parameters every node of the stack shares (command_auth, command_key_file)
and `writer_signer` makes a writer's Signer; `verified_reader` is a raw subscription's callback that
checks a sample's signature on its received bytes before the sample is built.
"""

import time

from heli_runtime.signing import (  # noqa: F401
    COMMAND_TYPE,
    MAC_NAME,
    REFERENCE_TYPE,
    STATE_TYPE,
    Signer,
    Verifier,
    load_key_parameter,
)
from heli_runtime.wire import WireFormatError

OFF_TEXT = 'off (command_auth off): any writer is obeyed'


def no_key(what, writers):
    """The one-line refusal of a reader with command_auth on and no key: `what` it authenticates, signed
    by `writers`."""
    return (f'parameter command_key_file: empty while command_auth is on ({what} must be authenticated): give '
            f'the key {writers} with (-p command_key_file:=PATH; ./heli keygen PATH makes one), or opt out '
            f'with -p command_auth:=off')


def reader_key(settings, what, writers):
    """The verification key of a reader whose parameter values by name are `settings`, or None with
    command_auth off; a ValueError (one line, naming the parameter) with it on and no usable key file."""
    auth = settings.get('command_auth', 'on')
    if auth not in ('on', 'off'):
        raise ValueError(f"parameter command_auth: expected 'on' or 'off', got {auth!r}")
    if auth == 'off':
        return None
    if not settings['command_key_file']:
        raise ValueError(no_key(what, writers))
    return load_key_parameter(settings['command_key_file'])


def writer_signer(settings, type_name):
    """The TimedSigner of a writer of `type_name` with its node's `settings` (command_key_file, link_id), or
    None without a key file (its samples go unsigned, and readers that hold a key refuse them)."""
    key_file = settings['command_key_file']
    if not key_file:
        return None
    return TimedSigner(Signer(type_name, load_key_parameter(key_file), settings['link_id']))


class TimedSigner:
    """A Signer that counts the time spent inside it (`signing_ns`, its cost on /diagnostics)."""

    def __init__(self, signer):
        self.signer = signer
        self.link_id = signer.link_id
        self.encoder = signer.encoder
        self.signing_ns = 0

    def sign_encoded(self, data):
        started = time.perf_counter_ns()
        data = self.signer.sign_encoded(data)
        self.signing_ns += time.perf_counter_ns() - started
        return data

    def encode(self, msg):
        """The signed serialized bytes of `msg` (Signer.encode); only the signing is timed."""
        msg.link_id = self.link_id
        data = self.encoder(msg)
        started = time.perf_counter_ns()
        data = self.signer.sign_encoded(data)
        self.signing_ns += time.perf_counter_ns() - started
        return data

    def describe(self, values, noun):
        """Adds this signer's figures to `values` ('<noun> signing', '<noun> signing time (s, total)')."""
        values[f'{noun} signing'] = f'on, link {self.link_id}'
        values[f'{noun} signing time (s, total)'] = f'{self.signing_ns * 1e-9:.6f}'


def signed_encoder(encode, signer):
    """`encode` (a heli_runtime.wire encoder) without a `signer`, else the signer's `encode`: the serialized
    bytes of a sample, signed."""
    return encode if signer is None else signer.encode


def describe_signer(signer, values, noun):
    """The signing figures of a writer's `signer` (None: unsigned) in `values`."""
    if signer is None:
        values[f'{noun} signing'] = 'off (no command_key_file)'
    else:
        signer.describe(values, noun)


class StreamGuard:
    """The guard of `topic`'s samples of `type_name` under `key` (None: command_auth off), each called
    `one` in texts ('measured_state sample'); `noun` and `plural` name the figures ('measurement',
    'measurements': 'measurement links seen', 'refused measurements: forged'), `writer` its one expected
    writer ('sensor_noise node'). `warn(kind, text)` reports
    a refusal (the node throttles per kind: the reason, after `warn_prefix`). `max_skew` (s): the
    Verifier's limit on a link's first timestamp."""

    def __init__(self, topic, type_name, key, warn, one, noun, plural, writer, max_skew=60.0, warn_prefix=''):
        self.topic = topic
        self.verifier = Verifier(type_name, key, max_skew) if key is not None else None
        self.one, self.noun, self.plural, self.writer = one, noun, plural, writer
        self.verifying_ns = 0            # time inside the verifier (its cost, on /diagnostics)
        self.links = set()               # link ids of the samples let through
        self.writers = 0                 # publishers on the topic, at the last report
        self._refused_reported = 0       # verifier refusals up to the previous report
        self.warn = warn
        self.warn_prefix = warn_prefix

    def authentic(self, msg, data=None):
        """True if the sample `msg`, received as the serialized `data` (None: as heli_runtime.wire serializes
        `msg`), may be acted on (always without a key); a refusal is counted and reported."""
        if self.verifier is None:
            self.links.add(msg.link_id)
            return True
        if data is None:
            data = self.verifier.encoder(msg)
        return self.admit(data, (msg.link_id, msg.signature_timestamp, msg.signature))

    def admit(self, data, values):
        """`authentic` of the serialized `data` whose decoded values are `values` (heli_runtime.wire `fields`:
        the link id third from the end)."""
        verifier = self.verifier
        if verifier is None:
            self.links.add(values[-3])
            return True
        started = time.perf_counter_ns()
        reason = verifier.check_data(data, values)
        self.verifying_ns += time.perf_counter_ns() - started
        return self._decided(reason, values[-3])

    def _decided(self, reason, link_id):
        if reason is None:
            self.links.add(link_id)
            return True
        verifier = self.verifier
        self.warn(self.warn_prefix + reason, f'refused a {self.one}: {verifier.last_refusal} '
                  f'({verifier.refused[reason]} {reason} so far)')
        return False

    def report(self, values, writers):
        """Adds the figures to `values`, with `writers` publishers on the topic; returns the problem if
        samples were refused since the previous report, a second writer is on the topic or samples came
        from a second link, else None."""
        self.writers = writers
        noun, topic = self.noun, self.topic
        links = ', '.join(map(str, sorted(self.links)))
        values[f'{topic} writers'] = writers
        values[f'{noun} links seen'] = links or 'none'
        problems = []
        if writers > 1:
            problems.append(f'{writers} writers on {topic} (expected one {self.writer})')
        if len(self.links) > 1:
            problems.append(f'{self.plural} from {len(self.links)} links ({links})')
        verifier = self.verifier
        if verifier is None:
            values[f'{noun} authentication'] = OFF_TEXT
            return '; '.join(problems) or None
        values[f'{noun} authentication'] = f'on ({MAC_NAME})'
        values[f'accepted signed {self.plural}'] = verifier.accepted
        values[f'{noun} verification time (s, total)'] = f'{self.verifying_ns * 1e-9:.6f}'
        for reason, n in verifier.refused.items():
            values[f'refused {self.plural}: {reason}'] = n
        new = verifier.refused_total - self._refused_reported
        self._refused_reported = verifier.refused_total
        if new:
            problems.insert(0, f'{new} {self.one}s refused since the last report (last: {verifier.last_refusal})')
        return '; '.join(problems) or None


def verified_reader(decode, admit, handler, refuse):
    """A raw subscription's callback: the sample of `decode` (a heli_runtime.wire decoder) handed to
    `handler` if `admit(data, values)` lets the received bytes with their decoded values through;
    `refuse(text)` when the data is not a sample of the type (WireFormatError). A refused sample is never
    built."""
    fields, build = decode.fields, decode.build

    def on_data(data):
        try:
            header, values = fields(data)
        except WireFormatError as exc:
            refuse(str(exc))
            return
        if admit(data, values):
            handler(build(header, values))
    return on_data
