"""Authenticated servo commands, modelled on MAVLink 2 message signing. No ROS import.

The Fast DDS of the PyPI wheels has no security plugins, so any process on the DDS domain can publish
`servo_command`. The controller therefore signs every command and the plant, as a servo bus would,
accepts only commands that verify:

- a secret key of 32 bytes, read from a file that only its owner may read (mode 0600 or stricter);
- a link id (0-255) naming the writer, so that two writers with the same key are told apart;
- a 48-bit timestamp in units of 10 us (as MAVLink: time since 2015-01-01 UTC), strictly increasing per
  link; the verifier refuses a timestamp that is not newer than the last accepted one on that link, and
  the first command of a link if its timestamp is further than `max_skew` from the verifier's own clock
  (so that a recording cannot be replayed to a freshly started plant either);
- signature = the first 64 bits of HMAC-SHA256(key, layout), where layout is the canonical byte layout
  `command_layout` of the signed fields (stamp, frame id, servo values, measurement stamp and tick,
  reference stamp, mode, link id, timestamp).

What this does not stop (docs/security.md): a process that can read the key file signs as the
controller; a writer that floods the topic still costs the plant the time to refuse each command; a
dropped or delayed command is not detected here (the plant's stale-command diagnostics do that).
"""

import hashlib
import hmac
import os
import stat
import struct
import time

KEY_BYTES = 32
SIGNATURE_BITS = 64
TIMESTAMP_BITS = 48
TIMESTAMP_MAX = (1 << TIMESTAMP_BITS) - 1
TIMESTAMP_UNIT_NS = 10_000                      # 10 us, as MAVLink 2
EPOCH_2015_NS = 1_420_070_400 * 1_000_000_000   # 2015-01-01T00:00:00Z in Unix nanoseconds
DEFAULT_LINK_ID = 1
# Domain separation: a signature over one message type can never be taken for another's.
# v2: with the reference stamp (ServoCommand.reference_stamp).
_TAG = b'heli/ServoCommand/v2\0'
# stamp sec, nanosec; delta x3; measurement stamp sec, nanosec; measurement tick; reference stamp sec,
# nanosec; mode; link id; timestamp
_LAYOUT = struct.Struct('<iI3diIQiIBBQ')
_pack = _LAYOUT.pack
_SIGNATURE_BYTES = SIGNATURE_BITS // 8

REFUSAL_REASONS = ('unsigned', 'forged', 'replayed', 'clock_skew')


class KeyFileError(ValueError):
    """A key file that cannot be used; the message names the file and the problem."""


def command_layout(msg):
    """The canonical bytes of a ServoCommand's signed fields (any object with its attributes).

    Little-endian, fixed widths; the frame id follows as UTF-8 with a 2-byte length prefix, so no two
    different commands have the same layout."""
    header = msg.header
    return _TAG + _fields(msg, header, msg.link_id, msg.signature_timestamp) + _frame_bytes(header.frame_id)


def _fields(msg, header, link_id, timestamp):
    """The layout after the tag, up to the frame id: `msg`'s fields with its `header`, signed as `link_id`
    at `timestamp` (a signer or verifier that holds these already does not read them again)."""
    stamp, measured, referenced = header.stamp, msg.measurement_stamp, msg.reference_stamp
    return _pack(stamp.sec, stamp.nanosec, msg.delta_lon, msg.delta_lat, msg.delta_ped, measured.sec,
                 measured.nanosec, msg.measurement_tick, referenced.sec, referenced.nanosec, msg.mode, link_id,
                 timestamp)


def _frame_bytes(frame_id):
    """The layout's end: the frame id as UTF-8 with its 2-byte length prefix."""
    frame = frame_id.encode('utf-8')
    return struct.pack('<H', len(frame)) + frame


def signature_of(key, msg):
    """The truncated HMAC-SHA256 of `msg`'s layout under `key`, as an unsigned 64-bit integer."""
    digest = hmac.digest(key, command_layout(msg), 'sha256')
    return int.from_bytes(digest[:SIGNATURE_BITS // 8], 'big')


class _Mac:
    """`signature_of` under one key, for a signer or verifier that computes it once per command.

    HMAC-SHA256 as RFC 2104 defines it, H((K ^ opad) || H((K ^ ipad) || m)), from two SHA-256 states made
    once, the inner one already fed K ^ ipad and the layout's tag, the outer one K ^ opad: per command a
    copy of each, the rest of the layout and the inner digest. The same signature as `signature_of`, at
    about half the cost of hmac's own copy (which adds a Python object per call). The frame id's bytes
    are kept while it stays the same."""

    _BLOCK = 64     # SHA-256's block size

    def __init__(self, key):
        if len(key) > self._BLOCK:
            key = hashlib.sha256(key).digest()
        key = key.ljust(self._BLOCK, b'\0')
        self._inner = hashlib.sha256(bytes(b ^ 0x36 for b in key))
        self._inner.update(_TAG)
        self._outer = hashlib.sha256(bytes(b ^ 0x5C for b in key))
        self._frame = (None, None)      # (frame id, _frame_bytes of it)

    def digest(self, msg, link_id, timestamp):
        """The signature of `msg` signed as `link_id` at `timestamp`, as its 8 big-endian bytes."""
        header = msg.header
        frame_id = header.frame_id
        if frame_id != self._frame[0]:
            self._frame = (frame_id, _frame_bytes(frame_id))
        inner = self._inner.copy()
        inner.update(_fields(msg, header, link_id, timestamp) + self._frame[1])
        outer = self._outer.copy()
        outer.update(inner.digest())
        return outer.digest()[:_SIGNATURE_BYTES]

    def signature(self, msg):
        """`signature_of(key, msg)`."""
        return int.from_bytes(self.digest(msg, msg.link_id, msg.signature_timestamp), 'big')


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


class CommandSigner:
    """Signs ServoCommands in place: link id, a strictly increasing 48-bit timestamp, the signature.

    The timestamp follows the wall clock (so a restarted controller continues above its predecessor's
    last timestamp) and is bumped by one unit whenever two commands fall within one 10 us unit."""

    def __init__(self, key, link_id=DEFAULT_LINK_ID, clock_ns=time.time_ns):
        self.key = _check_key(key, 'signing key')
        self._mac = _Mac(self.key)
        if not (isinstance(link_id, int) and 0 <= link_id <= 255):
            raise ValueError(f'link_id: expected an integer in [0, 255], got {link_id!r}')
        self.link_id = link_id
        self.clock_ns = clock_ns
        self.last_timestamp = -1

    def sign(self, msg):
        # wall_timestamp, clamped from below by the next unit after the last one (so never under 0).
        timestamp = (self.clock_ns() - EPOCH_2015_NS) // TIMESTAMP_UNIT_NS
        if timestamp <= self.last_timestamp:
            timestamp = self.last_timestamp + 1
        if timestamp > TIMESTAMP_MAX:
            raise OverflowError('signature timestamp beyond 48 bits')
        self.last_timestamp = timestamp
        link_id = self.link_id
        msg.link_id = link_id
        msg.signature_timestamp = timestamp
        msg.signature = int.from_bytes(self._mac.digest(msg, link_id, timestamp), 'big')
        return msg


class CommandVerifier:
    """Accepts a ServoCommand only if it is signed, its signature verifies under the key, and its
    timestamp is newer than the last accepted one of its link (the first one of a link: within
    `max_skew` seconds of this verifier's clock).

    `check(msg)` returns None for an accepted command, else the reason, one of REFUSAL_REASONS, with a
    sentence (`last_refusal`); refusals are counted per reason in `refused`. `links` maps each link id
    seen with a valid signature to its last accepted timestamp."""

    def __init__(self, key, max_skew=60.0, clock_ns=time.time_ns):
        self.key = _check_key(key, 'verification key')
        self._mac = _Mac(self.key)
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
        signature, timestamp, link_id = msg.signature, msg.signature_timestamp, msg.link_id
        if signature == 0 and timestamp == 0:
            return self._refuse('unsigned', f'unsigned command (link {link_id})')
        if not hmac.compare_digest(self._mac.digest(msg, link_id, timestamp), signature.to_bytes(8, 'big')):
            return self._refuse('forged', f'signature does not verify (link {link_id}, timestamp '
                                f'{timestamp}): wrong key or altered command')
        last = self.links.get(link_id)
        if last is None:
            now = wall_timestamp(self.clock_ns())
            if abs(timestamp - now) > self.max_skew_units:
                return self._refuse('clock_skew', f'first command of link {link_id} has timestamp '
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


def main(argv=None):
    """`./heli keygen PATH [--force]`: write a fresh command key file (mode 0600)."""
    import argparse
    import sys
    parser = argparse.ArgumentParser(prog='heli keygen', description='Write a fresh 32-byte servo-command '
                                     'key (mode 0600) for the command_key_file parameter of the controller '
                                     'and the plant.')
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
