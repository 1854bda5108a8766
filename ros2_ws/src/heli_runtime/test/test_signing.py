"""heli_runtime.signing: signed servo commands, the verifier's refusals, the key file rules."""

import hmac
import os
import subprocess
import sys

import pytest

from heli_msgs.msg import ServoCommand

from heli_runtime import signing
from heli_runtime.signing import CommandSigner, CommandVerifier, KeyFileError

T0_NS = 1_800_000_000 * 10 ** 9   # a fixed wall-clock time (2027) for deterministic timestamps


class FakeClock:
    def __init__(self, ns=T0_NS):
        self.ns = ns

    def __call__(self):
        return self.ns


def command(delta=(0.1, -0.2, 2.4), tick=7, mode=ServoCommand.MODE_ACTIVE):
    msg = ServoCommand()
    msg.header.stamp.sec, msg.header.stamp.nanosec = 12, 500_000_000
    msg.header.frame_id = 'world'
    msg.delta_lon, msg.delta_lat, msg.delta_ped = delta
    msg.measurement_stamp.sec, msg.measurement_stamp.nanosec = 12, 498_000_000
    msg.measurement_tick = tick
    msg.mode = mode
    return msg


KEY = bytes(range(32))


def test_signature_is_truncated_hmac_sha256_of_the_layout():
    clock = FakeClock()
    msg = CommandSigner(KEY, link_id=3, clock_ns=clock).sign(command())
    assert msg.link_id == 3
    assert msg.signature_timestamp == (T0_NS - signing.EPOCH_2015_NS) // 10_000
    assert msg.signature_timestamp < 2 ** 48
    digest = hmac.new(KEY, signing.command_layout(msg), 'sha256').digest()
    assert msg.signature == int.from_bytes(digest[:8], 'big')
    assert msg.signature != 0


def test_signer_and_verifier_compute_signature_of_as_the_frame_id_changes():
    """The signer's and the verifier's MAC (keyed once, copied per command, the frame id's bytes kept)
    is signature_of for every command, the frame id changing between them."""
    signer, verifier = CommandSigner(KEY, clock_ns=FakeClock()), CommandVerifier(KEY, clock_ns=FakeClock())
    for i, frame in enumerate(['world', 'world', 'base_link', '', 'wörld', 'world']):
        msg = command(delta=(0.1 * i, -0.2, 2.4), tick=i)
        msg.header.frame_id = frame
        signer.sign(msg)
        assert msg.signature == signing.signature_of(KEY, msg), frame
        assert verifier.check(msg) is None, frame
        msg.header.frame_id = frame + 'x'
        assert verifier.check(msg) == 'forged', frame
    # The RFC 2104 construction for any key length (a key longer than SHA-256's block is hashed first).
    for key in (b'', b'k' * 32, b'k' * 64, bytes(range(100))):
        want = int.from_bytes(hmac.new(key, signing.command_layout(msg), 'sha256').digest()[:8], 'big')
        assert signing._Mac(key).signature(msg) == want, len(key)


def test_layout_covers_every_signed_field():
    base = signing.command_layout(CommandSigner(KEY, clock_ns=FakeClock()).sign(command()))
    changes = {'delta_lon': 0.1000001, 'delta_lat': 0.0, 'delta_ped': 49.0, 'measurement_tick': 8,
               'mode': ServoCommand.MODE_NEUTRAL, 'link_id': 2, 'signature_timestamp': 1}
    for field, value in changes.items():
        msg = CommandSigner(KEY, clock_ns=FakeClock()).sign(command())
        setattr(msg, field, value)
        assert signing.command_layout(msg) != base, field
    for attr in ('stamp', 'measurement_stamp'):
        msg = CommandSigner(KEY, clock_ns=FakeClock()).sign(command())
        obj = msg.header.stamp if attr == 'stamp' else msg.measurement_stamp
        obj.nanosec += 1
        assert signing.command_layout(msg) != base, attr
    msg = CommandSigner(KEY, clock_ns=FakeClock()).sign(command())
    msg.header.frame_id = 'world2'
    assert signing.command_layout(msg) != base


def test_timestamps_strictly_increase_within_one_clock_unit():
    clock = FakeClock()
    signer = CommandSigner(KEY, clock_ns=clock)
    stamps = [signer.sign(command()).signature_timestamp for _ in range(5)]
    assert stamps == [stamps[0] + i for i in range(5)]
    clock.ns -= 10 ** 9   # the wall clock steps back: timestamps still increase
    assert signer.sign(command()).signature_timestamp == stamps[-1] + 1


def test_verifier_accepts_signed_and_refuses_unsigned_forged_replayed():
    clock = FakeClock()
    signer, verifier = CommandSigner(KEY, clock_ns=clock), CommandVerifier(KEY, clock_ns=clock)
    first = signer.sign(command())
    assert verifier.check(first) is None
    assert verifier.check(command()) == 'unsigned'
    altered = signer.sign(command())
    altered.delta_ped = 49.0           # changed after signing
    assert verifier.check(altered) == 'forged'
    assert 'signature does not verify' in verifier.last_refusal
    assert verifier.check(first) == 'replayed'
    assert 'not newer than the last accepted' in verifier.last_refusal
    assert verifier.check(signer.sign(command())) is None
    assert verifier.accepted == 2
    assert verifier.refused == {'unsigned': 1, 'forged': 1, 'replayed': 1, 'clock_skew': 0}


def test_wrong_key_is_refused():
    clock = FakeClock()
    other = bytes(31) + b'\x01'
    verifier = CommandVerifier(KEY, clock_ns=clock)
    assert verifier.check(CommandSigner(other, clock_ns=clock).sign(command())) == 'forged'
    assert verifier.accepted == 0


def test_recording_replayed_to_a_fresh_verifier_later_is_refused():
    clock = FakeClock()
    recorded = CommandSigner(KEY, clock_ns=clock).sign(command())
    clock.ns += 61 * 10 ** 9           # a minute later, a freshly started plant
    fresh = CommandVerifier(KEY, max_skew=60.0, clock_ns=clock)
    assert fresh.check(recorded) == 'clock_skew'
    assert 'a replay?' in fresh.last_refusal
    # A genuine signer on the same link is accepted, and the recording stays refused after it.
    assert fresh.check(CommandSigner(KEY, clock_ns=clock).sign(command())) is None
    assert fresh.check(recorded) == 'replayed'


def test_links_are_tracked_separately():
    clock = FakeClock()
    verifier = CommandVerifier(KEY, clock_ns=clock)
    a, b = CommandSigner(KEY, link_id=1, clock_ns=clock), CommandSigner(KEY, link_id=2, clock_ns=clock)
    assert verifier.check(a.sign(command())) is None
    assert verifier.check(b.sign(command())) is None
    assert sorted(verifier.links) == [1, 2]


def test_key_file_created_0600_and_loaded(tmp_path):
    path = tmp_path / 'k'
    key = signing.create_key_file(path)
    assert len(key) == 32 and signing.load_key(path) == key
    assert os.stat(path).st_mode & 0o777 == 0o600
    with pytest.raises(KeyFileError, match='exists already'):
        signing.create_key_file(path)


@pytest.mark.parametrize('mode', [0o644, 0o640, 0o604, 0o660])
def test_key_file_readable_by_others_is_refused(tmp_path, mode):
    path = tmp_path / 'k'
    signing.create_key_file(path)
    os.chmod(path, mode)
    with pytest.raises(KeyFileError) as info:
        signing.load_key(path)
    assert str(info.value) == (f'{path}: mode {mode:04o} lets group or others access the key; it must be '
                               f'0600 or stricter (chmod 600 {path})')


@pytest.mark.parametrize('size', [0, 16, 31, 33, 64])
def test_key_file_of_wrong_size_is_refused(tmp_path, size):
    path = tmp_path / 'k'
    fd = os.open(path, os.O_WRONLY | os.O_CREAT, 0o600)
    os.write(fd, b'x' * size)
    os.close(fd)
    with pytest.raises(KeyFileError, match=r'holds .*bytes, expected exactly 32') as info:
        signing.load_key(path)
    assert str(path) in str(info.value)


def test_missing_key_file_and_parameter_name(tmp_path):
    path = tmp_path / 'none'
    with pytest.raises(KeyFileError) as info:
        signing.load_key_parameter(path)
    assert str(info.value) == (f'parameter command_key_file: {path}: no such file '
                               f'(create one with ./heli keygen {path})')
    with pytest.raises(KeyFileError, match='not a regular file'):
        signing.load_key(tmp_path)


def test_keygen_command(tmp_path):
    path = tmp_path / 'cmd.key'
    run = subprocess.run([sys.executable, '-m', 'heli_runtime.signing', str(path)], capture_output=True, text=True)
    assert run.returncode == 0, run.stderr
    assert len(signing.load_key(path)) == 32
    again = subprocess.run([sys.executable, '-m', 'heli_runtime.signing', str(path)], capture_output=True, text=True)
    assert again.returncode == 2 and again.stderr.strip() == (
        f'error: key file {path}: exists already (refusing to overwrite a key in use; remove it first)')
