"""The generic signer and verifier for each signed type, the stream guard's report and the verified reader."""

import hashlib

import numpy as np
import pytest

from heli_runtime import signed_layout, signing
from heli_runtime.signing import COMMAND_TYPE, REFERENCE_TYPE, STATE_TYPE, Signer, Verifier
from heli_runtime.stream_auth import StreamGuard, verified_reader
from heli_runtime.wire import (
    CommandSample,
    StateSample,
    decode_reference,
    decode_state,
    encode_reference,
    encode_state,
    reference_bytes,
)

KEY = bytes(range(32))
T0_NS = 1_700_000_000 * 10**9


class FakeClock:
    def __init__(self, ns=T0_NS):
        self.ns = ns

    def __call__(self):
        self.ns += 20_000
        return self.ns


def _state():
    msg = StateSample.blank('world')
    msg.header.stamp.sec, msg.header.stamp.nanosec = 3, 2_000_000
    msg.eta, msg.eta_dot = np.array([0.1, -0.2, 0.3]), np.array([1e-3, 2e-3, -3e-3])
    msg.tick = 1501
    return msg


def _reference():
    return decode_reference(reference_bytes('', 3_002_000_000, [0.1 * i for i in range(9)]))


def _command():
    return CommandSample.blank('world')


SAMPLES = {STATE_TYPE: (_state, 'state'), REFERENCE_TYPE: (_reference, 'reference'),
           COMMAND_TYPE: (_command, 'command')}


@pytest.mark.parametrize('type_name', list(SAMPLES))
def test_each_type_signs_and_refuses_unsigned_forged_replayed_and_skewed_with_exact_texts(type_name):
    make, noun = SAMPLES[type_name]
    clock = FakeClock()
    signer, verifier = Signer(type_name, KEY, 9, clock), Verifier(type_name, KEY, 60.0, clock)
    unsigned = make()
    unsigned.link_id = 9
    assert verifier.check(unsigned) == 'unsigned'
    assert verifier.last_refusal == f'unsigned {noun} (link 9)'
    first = signer.sign(make())
    assert verifier.check(first) is None
    assert verifier.check(first) == 'replayed'
    assert verifier.last_refusal == (f'timestamp {first.signature_timestamp} of link 9 is not newer than the '
                                     f'last accepted {first.signature_timestamp}: replayed or reordered')
    forged = signer.sign(make())
    forged.header.stamp.nanosec += 1
    assert verifier.check(forged) == 'forged'
    assert verifier.last_refusal == (f'signature does not verify (link 9, timestamp {forged.signature_timestamp}): '
                                     f'wrong key or altered {noun}')
    other = Signer(type_name, KEY, 10, FakeClock(T0_NS + 61 * 10**9)).sign(make())
    assert verifier.check(other) == 'clock_skew'
    assert verifier.last_refusal.startswith(f'first {noun} of link 10 has timestamp {other.signature_timestamp}, +61.')
    assert verifier.refused == {'unsigned': 1, 'forged': 1, 'replayed': 1, 'clock_skew': 1}
    assert verifier.accepted == 1 and verifier.links == {9: first.signature_timestamp}


@pytest.mark.parametrize('type_name', list(SAMPLES))
def test_the_layout_is_derived_from_the_msg_file_and_covers_every_field_but_the_signature(type_name):
    make, _ = SAMPLES[type_name]
    layout = signed_layout.signed_layout(type_name)
    assert layout.tag == f"heli/{type_name.rsplit('/', 1)[-1]}/v4\0".encode()
    msg = Signer(type_name, KEY, 5, FakeClock()).sign(make())
    data = layout.encode(msg)
    want = int.from_bytes(hashlib.blake2s(layout.tag + data[:-8], key=KEY, digest_size=8).digest(), 'little')
    assert msg.signature == want == signing.signature_of(KEY, msg, type_name)
    base = layout.signed_bytes(msg)
    assert base == layout.tag + data[:-8]
    msg.signature ^= 1
    assert layout.signed_bytes(msg) == base            # the signature is not signed
    for name in ('link_id', 'signature_timestamp'):
        setattr(msg, name, getattr(msg, name) + 1)
        assert layout.signed_bytes(msg) != base, name
        setattr(msg, name, getattr(msg, name) - 1)


def test_a_signature_of_one_type_does_not_verify_as_another():
    """A reference and a state whose signed values pack alike differ by their type tags."""
    clock = FakeClock()
    state = Signer(STATE_TYPE, KEY, 2, clock).sign(_state())
    assert Verifier(STATE_TYPE, KEY, clock_ns=clock).check(state) is None
    assert signed_layout.signed_layout(STATE_TYPE).tag != signed_layout.signed_layout(REFERENCE_TYPE).tag


def test_an_unsigned_message_type_is_refused_naming_its_fields():
    with pytest.raises(ValueError, match=r'^type_name: heli_msgs/msg/RiseControllerState does not end with the '
                                         r'fields uint8 link_id, uint64 signature_timestamp, uint64 signature'):
        Signer('heli_msgs/msg/RiseControllerState', KEY)
    with pytest.raises(ValueError, match=r"^type_name: no heli_msgs message 'heli_msgs/msg/Nope'"):
        Verifier('heli_msgs/msg/Nope', KEY)


def test_reference_bytes_signed_verify_on_the_wire_values():
    clock = FakeClock()
    signer = Signer(REFERENCE_TYPE, KEY, 4, clock)
    data = reference_bytes('', 5_000_000, [0.5] * 9, signer)
    sample = decode_reference(data)
    assert sample.link_id == 4 and sample.signature != 0
    assert Verifier(REFERENCE_TYPE, KEY, clock_ns=clock).check(sample) is None
    assert encode_reference(sample) == data


def _guard(warned, key=KEY):
    return StreamGuard('measured_state', STATE_TYPE, key, lambda kind, text: warned.append((kind, text)),
                       'measured_state sample', 'measurement', 'measurements', 'sensor_noise node',
                       warn_prefix='measured_state ')


def test_the_verified_reader_hands_on_only_samples_that_verify_and_counts_the_rest():
    warned, got, malformed = [], [], []
    guard = _guard(warned)
    on_data = verified_reader(decode_state, guard.admit, got.append, malformed.append)
    signer = Signer(STATE_TYPE, KEY, 3)
    good = encode_state(signer.sign(_state()))
    fake = _state()
    fake.eta = np.array([0.1, -0.2, 0.3 + np.radians(30)])
    for data in (good, good, encode_state(fake), b'\x00\x01'):
        on_data(data)
    assert len(got) == 1 and got[0].tick == 1501 and got[0].eta.tolist() == [0.1, -0.2, 0.3]
    assert [kind for kind, _ in warned] == ['measured_state replayed', 'measured_state unsigned']
    assert warned[1][1] == 'refused a measured_state sample: unsigned state (link 0) (1 unsigned so far)'
    assert malformed == ['heli_msgs/msg/AttitudeState: 2 bytes, too short for a header']
    values = {}
    problem = guard.report(values, 2)
    assert problem == ('2 measured_state samples refused since the last report (last: unsigned state (link 0)); '
                       '2 writers on measured_state (expected one sensor_noise node)')
    assert values['measured_state writers'] == 2 and values['measurement links seen'] == '3'
    assert values['refused measurements: replayed'] == 1 and values['refused measurements: unsigned'] == 1
    assert values['accepted signed measurements'] == 1
    assert guard.report({}, 1) is None           # nothing new, one writer: no problem


def test_a_second_link_is_reported_even_when_every_sample_verifies():
    guard = _guard([])
    for link in (3, 7):
        assert guard.authentic(Signer(STATE_TYPE, KEY, link).sign(_state()))
    values = {}
    assert guard.report(values, 1) == 'measurements from 2 links (3, 7)'
    assert values['measurement links seen'] == '3, 7'


def test_without_a_key_every_sample_is_used_and_the_opt_out_reported():
    guard = _guard([], key=None)
    assert guard.authentic(_state())
    values = {}
    assert guard.report(values, 1) is None
    assert values['measurement authentication'] == 'off (command_auth off): any writer is obeyed'
