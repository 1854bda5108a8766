"""Authenticated streams, modelled on MAVLink 2 message signing. No ROS import.

The Fast DDS of the PyPI wheels has no security plugins, so any process on the DDS domain can publish any
topic. Every stream the loop acts on is therefore signed by its writer and verified by its reader:
`servo_command` (controller -> plant), `true_state` (plant -> sensor noise), `measured_state` (sensor
noise -> controller) and `reference` (reference generator -> controller), each a message type that ends
with link_id, signature_timestamp and signature (heli_runtime.signed_layout):

- a secret key of 32 bytes, read from a file that only its owner may read (mode 0600 or stricter), one
  key for all the streams of a vehicle;
- a link id (0-255) naming the writer (LINK_IDS: one per stream by default), so that two writers with the
  same key are told apart;
- a 48-bit timestamp in units of 10 us (as MAVLink: time since 2015-01-01 UTC), strictly increasing per
  link; the verifier refuses a timestamp that is not newer than the last accepted one on that link, and
  the first sample of a link if its timestamp is further than `max_skew` from the verifier's own clock
  (so that a recording cannot be replayed to a freshly started reader either);
- signature = BLAKE2s-64(key, tag || the serialized sample but its last 8 bytes): keyed BLAKE2s with a
  64-bit digest (RFC 7693: the key in the hash's parameter block, not a wrapper construction) over the
  type's tag and the sample's CDR bytes up to its signature field, link_id and signature_timestamp
  included (heli_runtime.signed_layout). The 8 digest bytes are the signature field's bytes on the wire.
  The writer signs the bytes it publishes and the reader verifies the bytes it receives, before it builds
  a sample of them: nothing is read out of the sample or packed again for the MAC.

What this does not stop (docs/security.md): a process that can read the key file signs as any writer; a
writer that floods a topic still costs the reader the time to refuse each sample; a dropped or delayed
sample is not detected here (the readers' stale-input diagnostics do that).
"""

import hashlib
import hmac
import os
import stat
import struct
import time

from heli_runtime.signed_layout import (  # noqa: F401
    COMMAND_TYPE,
    REFERENCE_TYPE,
    SIGNING_VERSION,
    STATE_TYPE,
    TIMESTAMP_START,
    signed_layout,
)

KEY_BYTES = 32
SIGNATURE_BITS = 64
TIMESTAMP_BITS = 48
TIMESTAMP_MAX = (1 << TIMESTAMP_BITS) - 1
TIMESTAMP_UNIT_NS = 10_000                      # 10 us, as MAVLink 2
EPOCH_2015_NS = 1_420_070_400 * 1_000_000_000   # 2015-01-01T00:00:00Z in Unix nanoseconds
# The link id each stream's writer signs with unless told otherwise (its node's link_id parameter): a
# reader that sees a second link on its stream reports it.
LINK_IDS = {'servo_command': 1, 'true_state': 2, 'measured_state': 3, 'reference': 4}
DEFAULT_LINK_ID = LINK_IDS['servo_command']
_SIGNATURE_BYTES = SIGNATURE_BITS // 8
_LE_XCDR1 = b'\x00\x01\x00\x00'                 # the encapsulation heli_runtime.wire writes
_pack_timestamp = struct.Struct('<Q').pack
_unpack_tail = struct.Struct('<QQ').unpack_from     # signature_timestamp, signature: the last 16 bytes
MAC_NAME = 'BLAKE2s-64'
_compare_digest = hmac.compare_digest           # constant time: no timing leak of the digest
# What a refusal calls one sample of each type.
NOUNS = {COMMAND_TYPE: 'command', STATE_TYPE: 'state', REFERENCE_TYPE: 'reference'}

REFUSAL_REASONS = ('unsigned', 'forged', 'replayed', 'clock_skew')


class KeyFileError(ValueError):
    """A key file that cannot be used; the message names the file and the problem."""


def layout_of(msg, type_name=COMMAND_TYPE):
    """The signed bytes of `msg`, a `type_name` (any object with its attributes): the type's tag, then
    its heli_runtime.wire serialization but the signature (heli_runtime.signed_layout)."""
    return signed_layout(type_name).signed_bytes(msg)


def command_layout(msg):
    """`layout_of` a ServoCommand."""
    return layout_of(msg, COMMAND_TYPE)


def signature_of(key, msg, type_name=COMMAND_TYPE):
    """The MAC of `msg`'s signed bytes under `key`, as the unsigned 64-bit integer its signature field
    holds (the 8 MAC bytes are the field's bytes on the wire, a little-endian uint64)."""
    digest = hashlib.blake2s(layout_of(msg, type_name), key=key, digest_size=_SIGNATURE_BYTES).digest()
    return int.from_bytes(digest, 'little')


def _keyed(key, type_name):
    """The BLAKE2s-64 state keyed with `key` and fed `type_name`'s tag: a signer or verifier copies it
    for each sample and feeds it the serialized bytes (one C call each, no Python object per sample)."""
    return hashlib.blake2s(signed_layout(type_name).tag, key=key, digest_size=_SIGNATURE_BYTES)


def wall_timestamp(now_ns=None):
    """The 48-bit timestamp of a wall-clock time (Unix ns; default now): 10 us units since 2015."""
    now_ns = time.time_ns() if now_ns is None else now_ns
    return max(0, min(TIMESTAMP_MAX, (now_ns - EPOCH_2015_NS) // TIMESTAMP_UNIT_NS))


def _check_key(key, where):
    if not isinstance(key, (bytes, bytearray)):
        raise KeyFileError(f'{where}: expected {KEY_BYTES} bytes, got {type(key).__name__}')
    if len(key) != KEY_BYTES:
        raise KeyFileError(f'{where}: expected a key of {KEY_BYTES} bytes, got {len(key)} bytes')
    return bytes(key)


def load_key_parameter(path, parameter='command_key_file'):
    """`load_key` for a node parameter: a refusal is a ValueError that names the parameter (one line at
    start-up, as every refused parameter)."""
    try:
        return load_key(path)
    except KeyFileError as exc:
        raise KeyFileError(f'parameter {parameter}: {exc}') from None


def load_key(path):
    """The 32-byte key in file `path`. Refused, with a KeyFileError naming the file and the problem:
    a missing file, not a regular file, readable or writable by group or others (mode must be 0600 or
    stricter: `chmod 600 FILE`), or not exactly 32 bytes."""
    path = os.fspath(path)
    try:
        fd = os.open(path, os.O_RDONLY | getattr(os, 'O_NOFOLLOW', 0))
    except FileNotFoundError:
        raise KeyFileError(f'{path}: no such file (create one with ./heli keygen {path})') from None
    except OSError as exc:
        raise KeyFileError(f'{path}: cannot open: {exc.strerror}') from None
    try:
        st = os.fstat(fd)
        if not stat.S_ISREG(st.st_mode):
            raise KeyFileError(f'{path}: not a regular file')
        mode = stat.S_IMODE(st.st_mode)
        if mode & 0o077:
            raise KeyFileError(f'{path}: mode {mode:04o} lets group or others access the '
                               f'key; it must be 0600 or stricter (chmod 600 {path})')
        data = os.read(fd, KEY_BYTES + 1)
    finally:
        os.close(fd)
    if len(data) != KEY_BYTES:
        size = f'{len(data)} bytes' if len(data) <= KEY_BYTES else f'more than {KEY_BYTES} bytes'
        raise KeyFileError(f'{path}: holds {size}, expected exactly {KEY_BYTES} (a key '
                           f'written by ./heli keygen)')
    return data


def create_key_file(path, overwrite=False):
    """Write a fresh random 32-byte key to `path` with mode 0600; returns the key. An existing file is
    refused unless `overwrite` (it may be the key a running stack uses)."""
    path = os.fspath(path)
    flags = os.O_WRONLY | os.O_CREAT | (os.O_TRUNC if overwrite else os.O_EXCL)
    try:
        fd = os.open(path, flags, 0o600)
    except FileExistsError:
        raise KeyFileError(f'{path}: exists already (refusing to overwrite a key in '
                           f'use; remove it first)') from None
    key = os.urandom(KEY_BYTES)
    try:
        os.fchmod(fd, 0o600)   # the umask cannot widen 0600, but an overwritten file keeps its old mode
        os.write(fd, key)
    finally:
        os.close(fd)
    return key


def create_run_key(prefix='heli_key_'):
    """A fresh key for one run: (its private directory (0700), the key file (0600) in it); the caller
    removes the directory (`shutil.rmtree`) when the run ends."""
    import tempfile
    directory = tempfile.mkdtemp(prefix=prefix)
    path = os.path.join(directory, 'command.key')
    create_key_file(path)
    return directory, path


class Signer:
    """Signs serialized samples of one type (`type_name`, a signed type of heli_runtime.signed_layout): the
    link id, a strictly increasing 48-bit timestamp, the signature.

    The timestamp follows the wall clock (so a restarted writer continues above its predecessor's last
    timestamp) and is bumped by one unit whenever two samples fall within one 10 us unit."""

    def __init__(self, type_name, key, link_id=DEFAULT_LINK_ID, clock_ns=time.time_ns):
        self.key = _check_key(key, 'signing key')
        self._state = _keyed(self.key, type_name)
        self.encoder = signed_layout(type_name).encode
        self.type_name = type_name
        if not (isinstance(link_id, int) and 0 <= link_id <= 255):
            raise ValueError(f'link_id: expected an integer in [0, 255], got {link_id!r}')
        self.link_id = link_id
        self.clock_ns = clock_ns
        self.last_timestamp = -1

    def sign_encoded(self, data):
        """The serialized sample `data` (heli_runtime.wire's encoding: little-endian, zero padding) whose
        link_id is this signer's, with a new signature_timestamp and its signature: its bytes but the last
        16, the timestamp, the MAC of all that."""
        if data[1] != 1 or data[0]:
            raise ValueError(f'data: expected a sample serialized by heli_runtime.wire (encapsulation '
                             f'{_LE_XCDR1.hex()}), got {bytes(data[:4]).hex()!r}')
        # wall_timestamp, clamped from below by the next unit after the last one (so never under 0).
        timestamp = (self.clock_ns() - EPOCH_2015_NS) // TIMESTAMP_UNIT_NS
        if timestamp <= self.last_timestamp:
            timestamp = self.last_timestamp + 1
        if timestamp > TIMESTAMP_MAX:
            raise OverflowError('signature timestamp beyond 48 bits')
        self.last_timestamp = timestamp
        signed = data[:-TIMESTAMP_START] + _pack_timestamp(timestamp)
        state = self._state.copy()
        state.update(signed)
        return signed + state.digest()

    def encode(self, msg):
        """The signed serialized bytes of `msg` (any object with the type's attributes, an rclpy message
        too; its link_id is set to this signer's): what a writer publishes (rclpy publishers take bytes).
        heli_runtime.wire serializes it: rmw's serialization of a typed message leaves its padding bytes
        unset, so only these bytes carry a signature that a reader can verify."""
        msg.link_id = self.link_id
        return self.sign_encoded(self.encoder(msg))

    def sign(self, msg):
        """`msg` with its link_id, signature_timestamp and signature set to those of `encode(msg)`: a
        message object whose wire serialization verifies (tests, tools)."""
        data = self.encode(msg)
        msg.signature_timestamp, msg.signature = _unpack_tail(data, len(data) - TIMESTAMP_START)
        return msg


class Verifier:
    """Accepts a serialized sample of `type_name` only if it is signed, its signature verifies under the
    key, and its timestamp is newer than the last accepted one of its link (the first one of a link: within
    `max_skew` seconds of this verifier's clock).

    `check_data(data, values)` (the bytes as received and their decoded heli_runtime.wire `fields`) or
    `check(msg)` (a message object, as heli_runtime.wire serializes it) returns None for an accepted sample,
    else the reason, one of REFUSAL_REASONS, with a sentence (`last_refusal`); refusals are counted per
    reason in `refused`. `links` maps each link id seen with a valid signature to its last accepted
    timestamp."""

    def __init__(self, type_name, key, max_skew=60.0, clock_ns=time.time_ns):
        self.key = _check_key(key, 'verification key')
        self._state = _keyed(self.key, type_name)
        self.encoder = signed_layout(type_name).encode
        self.type_name = type_name
        self.noun = NOUNS.get(type_name, 'sample')
        if not max_skew > 0:
            raise ValueError(f'max_skew: expected a positive number of seconds, got {max_skew!r}')
        self.max_skew_units = int(max_skew * 1e9) // TIMESTAMP_UNIT_NS
        self.clock_ns = clock_ns
        self.links = {}
        self.accepted = 0
        self.refused = {reason: 0 for reason in REFUSAL_REASONS}
        self.last_refusal = None

    def _refuse(self, reason, text):
        self.refused[reason] += 1
        self.last_refusal = text
        return reason

    def check(self, msg):
        """`check_data` of `msg` (any object with the type's attributes) serialized by heli_runtime.wire."""
        return self.check_data(self.encoder(msg), (msg.link_id, msg.signature_timestamp, msg.signature))

    def check_data(self, data, values):
        """The verdict on the serialized sample `data`, whose decoded values are `values` (heli_runtime.wire
        `fields`, or any sequence that ends with link_id, signature_timestamp and signature)."""
        timestamp = values[-2]
        if timestamp == 0 and values[-1] == 0:
            return self._refuse('unsigned', f'unsigned {self.noun} (link {values[-3]})')
        state = self._state.copy()
        state.update(data[:-8])
        if not _compare_digest(state.digest(), data[-8:]):
            return self._refuse('forged', f'signature does not verify (link {values[-3]}, timestamp '
                                f'{timestamp}): wrong key or altered {self.noun}')
        link_id = values[-3]
        links = self.links
        last = links.get(link_id)
        if last is not None and timestamp > last:          # the usual case: the next sample of a known link
            links[link_id] = timestamp
            self.accepted += 1
            return None
        if last is None:
            now = wall_timestamp(self.clock_ns())
            if abs(timestamp - now) > self.max_skew_units:
                return self._refuse('clock_skew', f'first {self.noun} of link {link_id} has timestamp '
                                    f'{timestamp}, {(timestamp - now) * 1e-5:+.3f} s '
                                    f'from this clock (limit {self.max_skew_units * 1e-5:g} s): a replay?')
        elif timestamp <= last:
            return self._refuse('replayed', f'timestamp {timestamp} of link {link_id} is not '
                                f'newer than the last accepted {last}: replayed or reordered')
        self.links[link_id] = timestamp
        self.accepted += 1
        return None

    @property
    def refused_total(self):
        return sum(self.refused.values())


class CommandSigner(Signer):
    """A Signer of ServoCommands (the controller's)."""

    def __init__(self, key, link_id=DEFAULT_LINK_ID, clock_ns=time.time_ns):
        super().__init__(COMMAND_TYPE, key, link_id, clock_ns)


class CommandVerifier(Verifier):
    """A Verifier of ServoCommands (the plant's)."""

    def __init__(self, key, max_skew=60.0, clock_ns=time.time_ns):
        super().__init__(COMMAND_TYPE, key, max_skew, clock_ns)


def main(argv=None):
    """`./heli keygen PATH [--force]`: write a fresh command key file (mode 0600)."""
    import argparse
    import sys
    parser = argparse.ArgumentParser(prog='heli keygen', description='Write a fresh 32-byte stream '
                                     'key (mode 0600) for the command_key_file parameter of every node of '
                                     'the stack.')
    parser.add_argument('path', help='key file to create')
    parser.add_argument('--force', action='store_true', help='overwrite an existing file')
    args = parser.parse_args(argv)
    try:
        create_key_file(args.path, overwrite=args.force)
    except (KeyFileError, OSError) as exc:
        print(f'error: key file {exc}', file=sys.stderr)
        return 2
    print(f'wrote a {KEY_BYTES}-byte command key to {args.path} (mode 0600)')
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
