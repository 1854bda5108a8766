"""heli_runtime.signing: signed servo commands, the verifier's refusals, the key file rules."""

import hashlib
import os
import stat
import struct
import subprocess
import sys

import pytest

from heli_msgs.msg import ServoCommand

from heli_runtime import signing, wire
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
    msg.reference_stamp.sec, msg.reference_stamp.nanosec = 12, 496_000_000
    msg.mode = mode
    return msg


KEY = bytes(range(32))
# The signature of command() signed by link 3 at T0_NS under KEY (BLAKE2s-64 of the tag and its bytes).
EXPECTED_SIGNATURE = '40fa01566996214f'


def test_signature_is_keyed_blake2s_of_the_serialized_bytes_before_it():
    clock = FakeClock()
    msg = CommandSigner(KEY, link_id=3, clock_ns=clock).sign(command())
    assert msg.link_id == 3
    assert msg.signature_timestamp == (T0_NS - signing.EPOCH_2015_NS) // 10_000
    assert msg.signature_timestamp < 2 ** 48
    data = wire.encode_command(msg)
    signed = b'heli/ServoCommand/v4\0' + data[:-8]
    assert signing.command_layout(msg) == signed
    digest = hashlib.blake2s(signed, key=KEY, digest_size=8).digest()
    assert data[-8:] == digest and msg.signature == int.from_bytes(digest, 'little')
    assert digest.hex() == EXPECTED_SIGNATURE
    assert struct.unpack('<QQ', data[-16:]) == (msg.signature_timestamp, msg.signature)


def test_signer_and_verifier_compute_signature_of_as_the_frame_id_changes():
    """The signer's and the verifier's MAC (keyed once, copied per command) is signature_of for every
    command, the frame id changing between them."""
    signer, verifier = CommandSigner(KEY, clock_ns=FakeClock()), CommandVerifier(KEY, clock_ns=FakeClock())
    for i, frame in enumerate(['world', 'world', 'base_link', '', 'wörld', 'world']):
        msg = command(delta=(0.1 * i, -0.2, 2.4), tick=i)
        msg.header.frame_id = frame
        signer.sign(msg)
        assert msg.signature == signing.signature_of(KEY, msg), frame
        assert verifier.check(msg) is None, frame
        msg.header.frame_id = frame + 'x'
        assert verifier.check(msg) == 'forged', frame


def test_layout_covers_every_signed_field():
    base = signing.command_layout(CommandSigner(KEY, clock_ns=FakeClock()).sign(command()))
    changes = {'delta_lon': 0.1000001, 'delta_lat': 0.0, 'delta_ped': 49.0, 'measurement_tick': 8,
               'mode': ServoCommand.MODE_NEUTRAL, 'link_id': 2, 'signature_timestamp': 1}
    for field, value in changes.items():
        msg = CommandSigner(KEY, clock_ns=FakeClock()).sign(command())
        setattr(msg, field, value)
        assert signing.command_layout(msg) != base, field
    for attr in ('stamp', 'measurement_stamp', 'reference_stamp'):
        msg = CommandSigner(KEY, clock_ns=FakeClock()).sign(command())
        obj = msg.header.stamp if attr == 'stamp' else getattr(msg, attr)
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


# ----- timestamps, bounds and refusal texts -----

EPOCH_NS = 1_420_070_400 * 10 ** 9        # 2015-01-01T00:00:00Z, written out here
T0_UNITS = (1_800_000_000 - 1_420_070_400) * 100_000   # T0_NS in 10 us units since 2015


def test_wall_timestamp_counts_10_us_units_since_2015_within_48_bits():
    """0 at 2015-01-01 UTC, one per 10 us after it, clamped to [0, 2**48 - 1]."""
    assert signing.wall_timestamp(EPOCH_NS) == 0
    assert signing.wall_timestamp(EPOCH_NS + 10_000) == 1
    assert signing.wall_timestamp(EPOCH_NS + 19_999) == 1
    assert signing.wall_timestamp(T0_NS) == T0_UNITS == 37_992_960_000_000
    assert signing.wall_timestamp(EPOCH_NS - 10 ** 9) == 0
    top = signing.wall_timestamp(EPOCH_NS + 2 ** 49 * 10_000)
    assert top == 2 ** 48 - 1 and isinstance(top, int)


def test_signer_timestamp_starts_at_zero_for_a_clock_at_or_before_2015():
    """The signer's first timestamp is the clock's, never below 0; later ones climb by one unit."""
    at_epoch = CommandSigner(KEY, clock_ns=FakeClock(EPOCH_NS))
    assert [at_epoch.sign(command()).signature_timestamp for _ in range(2)] == [0, 1]
    before = CommandSigner(KEY, clock_ns=FakeClock(EPOCH_NS - 10 ** 9))
    assert [before.sign(command()).signature_timestamp for _ in range(2)] == [0, 1]
    assert CommandSigner(KEY, clock_ns=FakeClock()).sign(command()).signature_timestamp == T0_UNITS


def test_signer_refuses_a_timestamp_beyond_48_bits():
    """2**48 - 1 is the last timestamp signed; the next one raises OverflowError."""
    signer = CommandSigner(KEY, clock_ns=FakeClock(EPOCH_NS + (2 ** 48 - 1) * 10_000))
    assert signer.sign(command()).signature_timestamp == 2 ** 48 - 1
    with pytest.raises(OverflowError, match='^signature timestamp beyond 48 bits$'):
        signer.sign(command())


def test_a_command_signed_at_timestamp_zero_verifies():
    """A signed command whose timestamp is 0 (signed at 2015-01-01) is checked like any other, not taken
    for an unsigned one."""
    clock = FakeClock(EPOCH_NS)
    msg = CommandSigner(KEY, link_id=4, clock_ns=clock).sign(command())
    assert msg.signature_timestamp == 0 and msg.signature != 0
    assert CommandVerifier(KEY, clock_ns=clock).check(msg) is None


def test_unsigned_and_zero_signature_refusals_say_which():
    """Signature and timestamp both 0: 'unsigned'; a zero signature with a timestamp: 'forged'."""
    verifier = CommandVerifier(KEY, clock_ns=FakeClock())
    msg = command()
    msg.link_id = 7
    assert verifier.check(msg) == 'unsigned'
    assert verifier.last_refusal == 'unsigned command (link 7)'
    msg.signature_timestamp = T0_UNITS
    assert verifier.check(msg) == 'forged'
    assert verifier.last_refusal == (f'signature does not verify (link 7, timestamp {T0_UNITS}): wrong key or '
                                     f'altered command')
    assert verifier.refused == {'unsigned': 1, 'forged': 1, 'replayed': 0, 'clock_skew': 0}
    assert verifier.refused_total == 2


@pytest.mark.parametrize('offset_units, accepted', [
    (0, True), (100_000, True), (-100_000, True), (5_900_000, True), (-5_900_000, True),
    (6_000_000, True), (-6_000_000, True), (6_000_001, False), (-6_000_001, False)])
def test_first_command_of_a_link_within_max_skew_is_accepted(offset_units, accepted):
    """max_skew = 60 s (the default) is 6_000_000 units: a first command up to that far from the
    verifier's clock, either way, is accepted; one unit further is refused as clock skew."""
    verifier = CommandVerifier(KEY, clock_ns=FakeClock())
    assert verifier.max_skew_units == 6_000_000
    msg = CommandSigner(KEY, clock_ns=FakeClock(T0_NS + offset_units * 10_000)).sign(command())
    assert msg.signature_timestamp == T0_UNITS + offset_units
    assert verifier.check(msg) == (None if accepted else 'clock_skew')


def test_clock_skew_refusal_names_the_link_timestamp_offset_and_limit():
    clock = FakeClock()
    msg = CommandSigner(KEY, link_id=9, clock_ns=FakeClock(T0_NS - 61_500_000_000)).sign(command())
    verifier = CommandVerifier(KEY, max_skew=2.5, clock_ns=clock)
    assert verifier.max_skew_units == 250_000
    assert verifier.check(msg) == 'clock_skew'
    assert verifier.last_refusal == (f'first command of link 9 has timestamp {T0_UNITS - 6_150_000}, -61.500 s '
                                     f'from this clock (limit 2.5 s): a replay?')
    assert CommandVerifier(KEY, max_skew=0.5, clock_ns=clock).max_skew_units == 50_000


def test_replay_refusal_names_the_timestamps():
    clock = FakeClock()
    signer, verifier = CommandSigner(KEY, link_id=2, clock_ns=clock), CommandVerifier(KEY, clock_ns=clock)
    first, second = signer.sign(command()), signer.sign(command())
    assert verifier.check(second) is None
    assert verifier.check(first) == 'replayed'
    assert verifier.last_refusal == (f'timestamp {T0_UNITS} of link 2 is not newer than the last accepted '
                                     f'{T0_UNITS + 1}: replayed or reordered')
    assert verifier.links == {2: T0_UNITS + 1}


@pytest.mark.parametrize('max_skew', [0, 0.0, -1.0, -0.5])
def test_max_skew_must_be_positive(max_skew):
    with pytest.raises(ValueError) as info:
        CommandVerifier(KEY, max_skew=max_skew)
    assert str(info.value) == f'max_skew: expected a positive number of seconds, got {max_skew!r}'


@pytest.mark.parametrize('link_id', [0, 1, 254, 255])
def test_link_ids_0_to_255_are_signed(link_id):
    assert CommandSigner(KEY, link_id=link_id, clock_ns=FakeClock()).sign(command()).link_id == link_id


@pytest.mark.parametrize('link_id', [-1, 256, 1.0, '1'])
def test_link_id_outside_0_to_255_is_refused(link_id):
    with pytest.raises(ValueError) as info:
        CommandSigner(KEY, link_id=link_id)
    assert str(info.value) == f'link_id: expected an integer in [0, 255], got {link_id!r}'


@pytest.mark.parametrize('key, text', [
    (bytes(31), 'expected a key of 32 bytes, got 31 bytes'),
    (bytes(33), 'expected a key of 32 bytes, got 33 bytes'),
    (b'', 'expected a key of 32 bytes, got 0 bytes'),
    ('k' * 32, 'expected 32 bytes, got str'),
])
def test_a_key_of_the_wrong_size_or_type_is_refused(key, text):
    with pytest.raises(KeyFileError) as info:
        CommandSigner(key)
    assert str(info.value) == f'signing key: {text}'
    with pytest.raises(KeyFileError) as info:
        CommandVerifier(key)
    assert str(info.value) == f'verification key: {text}'
    assert CommandSigner(bytearray(KEY)).key == KEY


@pytest.mark.parametrize('size, holds', [(0, '0 bytes'), (16, '16 bytes'), (31, '31 bytes'),
                                         (33, 'more than 32 bytes'), (64, 'more than 32 bytes')])
def test_key_file_size_refusal_says_what_it_holds(tmp_path, size, holds):
    path = tmp_path / 'k'
    fd = os.open(path, os.O_WRONLY | os.O_CREAT, 0o600)
    os.write(fd, b'x' * size)
    os.close(fd)
    with pytest.raises(KeyFileError) as info:
        signing.load_key(path)
    assert str(info.value) == f'{path}: holds {holds}, expected exactly 32 (a key written by ./heli keygen)'


def test_a_key_file_reached_through_a_symlink_is_refused(tmp_path):
    """The key file is opened without following a symbolic link (O_NOFOLLOW)."""
    target = tmp_path / 'real'
    signing.create_key_file(target)
    link = tmp_path / 'link'
    os.symlink(target, link)
    with pytest.raises(KeyFileError) as info:
        signing.load_key(link)
    assert str(info.value) == f'{link}: cannot open: Too many levels of symbolic links'


@pytest.mark.parametrize('mode', [0o601, 0o602, 0o610, 0o620, 0o700, 0o707])
def test_any_group_or_other_permission_bit_refuses_the_key_file(tmp_path, mode):
    """Every permission bit of group or others counts, execute included; the owner's bits do not."""
    path = tmp_path / 'k'
    signing.create_key_file(path)
    os.chmod(path, mode)
    if mode & 0o077:
        with pytest.raises(KeyFileError) as info:
            signing.load_key(path)
        assert str(info.value).startswith(f'{path}: mode {mode:04o} lets group or others access the key')
    else:
        assert len(signing.load_key(path)) == 32


def test_the_default_link_id_is_1():
    assert CommandSigner(KEY, clock_ns=FakeClock()).sign(command()).link_id == 1


def test_max_skew_counts_whole_10_us_units_rounded_down():
    """A max_skew that is not a whole number of 10 us units is rounded down to one (an integer)."""
    verifier = CommandVerifier(KEY, max_skew=100.00000999, clock_ns=FakeClock())
    assert verifier.max_skew_units == 10_000_000 and isinstance(verifier.max_skew_units, int)
    early = CommandSigner(KEY, clock_ns=FakeClock(T0_NS - 10_000_000 * 10_000)).sign(command())
    assert verifier.check(early) is None
    late = CommandVerifier(KEY, max_skew=100.00000999, clock_ns=FakeClock())
    assert late.check(CommandSigner(KEY, clock_ns=FakeClock(T0_NS - 10_000_001 * 10_000)).sign(command())) == \
        'clock_skew'


def test_the_received_bytes_are_verified_so_any_byte_changed_before_the_signature_is_forged():
    """sign_encoded changes only the timestamp and the signature of the serialized command; the verifier
    MACs the bytes it is given, padding included, and reads link and timestamp from the decoded values."""
    clock = FakeClock()
    signer = CommandSigner(KEY, link_id=5, clock_ns=clock)
    msg = command()
    msg.link_id = 5
    data = wire.encode_command(msg)
    signed = signer.sign_encoded(data)
    assert len(signed) == len(data) and signed[:-16] == data[:-16]
    values = wire.decode_command.fields(signed)[1]
    assert values[-3:] == (5, (T0_NS - signing.EPOCH_2015_NS) // 10_000, int.from_bytes(signed[-8:], 'little'))
    for i in range(len(signed) - 8):
        altered = bytearray(signed)
        altered[i] ^= 0x01
        verifier = CommandVerifier(KEY, clock_ns=clock)
        assert verifier.check_data(bytes(altered), values) == 'forged', i
    verifier = CommandVerifier(KEY, clock_ns=clock)
    assert verifier.check_data(signed, values) is None
    assert verifier.check_data(signed, values) == 'replayed'
    with pytest.raises(ValueError, match=r"^data: expected a sample serialized by heli_runtime.wire "
                                         r"\(encapsulation 00010000\), got '00000000'$"):
        signer.sign_encoded(b'\x00\x00' + data[2:])


def test_create_run_key_makes_a_private_directory_with_a_loadable_key():
    import shutil
    directory, path = signing.create_run_key('heli_test_key_')
    try:
        assert os.path.dirname(path) == directory and os.path.basename(directory).startswith('heli_test_key_')
        assert stat.S_IMODE(os.stat(directory).st_mode) == 0o700
        assert stat.S_IMODE(os.stat(path).st_mode) == 0o600
        assert len(signing.load_key(path)) == signing.KEY_BYTES
    finally:
        shutil.rmtree(directory)
