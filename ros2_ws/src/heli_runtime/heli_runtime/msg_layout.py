"""The field layouts of heli_msgs' stream messages, read from their .msg files. No ROS import.

Each message's fields after its std_msgs/Header, in order, with their struct codes (`LAYOUTS`, read at
import; the .msg files are found through the ament index, else in this source tree). The CDR codec
(heli_runtime.wire) makes its decoders and encoders from these layouts, so a field added to a .msg is read
and written without an edit there, and a type the codec cannot lay out is refused at import (MsgFileError,
naming the file, the line and the type). ament_index_python, a plain Python package, only finds the files.
"""

import keyword
import re
from pathlib import Path
from typing import NamedTuple

_MSG_PACKAGE = 'heli_msgs'


class MsgFileError(ValueError):
    """A .msg file this module cannot lay out; the text names the file, the line and the reason."""


_SCALARS = {   # .msg primitive type -> struct code (fixed size; no string after the header: its length varies)
    'bool': '?', 'int8': 'b', 'uint8': 'B', 'int16': 'h', 'uint16': 'H', 'int32': 'i', 'uint32': 'I',
    'int64': 'q', 'uint64': 'Q', 'float32': 'f', 'float64': 'd',
}
_FLOAT_ARRAY = re.compile(r'float64\[([1-9][0-9]*)\]')      # a fixed-size float64 array: a numpy array
_TIME_TYPE = 'builtin_interfaces/Time'
TIME_CODES = (('i', 1), ('I', 1))                          # sec int32, nanosec uint32
_HEADER_TYPE = 'std_msgs/Header'                            # stamp (a Time), frame_id (a string)
_FIELD_NAME = re.compile(r'[a-z][a-z0-9_]*')
_KNOWN_TYPES = (f"{', '.join(_SCALARS)}, float64[N], {_TIME_TYPE}; {_HEADER_TYPE} as the first field, "
                f"named header")


class Field(NamedTuple):
    """One field of a message: its name, its type as the .msg writes it, its kind ('header', 'scalar',
    'array' of float64, 'time') and its values' (struct code, count) in the serialized body, in order
    (none for the header, which the codec reads itself)."""

    name: str
    type: str
    kind: str
    codes: tuple

    @property
    def size(self):
        """The number of values the field has in the body."""
        return sum(count for _, count in self.codes)

    def zero(self, stamp_type):
        """The field's value in a zeroed sample (a new `stamp_type()` for a Time; a tuple for an array)."""
        if self.kind == 'time':
            return stamp_type()
        if self.kind == 'array':
            return (0.0,) * self.size
        return {'d': 0.0, 'f': 0.0, '?': False}.get(self.codes[0][0], 0)


class Layout(NamedTuple):
    """A message type's fields as its .msg file declares them (`fields`; the header first)."""

    type_name: str      # e.g. 'heli_msgs/msg/AttitudeState'
    path: Path          # the .msg file read
    fields: tuple       # Field, in declaration order; fields[0] is the std_msgs/Header

    @property
    def body(self):
        """The fields after the header."""
        return self.fields[1:]

    def codes(self):
        """The body's (struct code, count), in order, runs of one code merged."""
        merged = []
        for field in self.body:
            for code, count in field.codes:
                if merged and merged[-1][0] == code:
                    merged[-1] = (code, merged[-1][1] + count)
                else:
                    merged.append((code, count))
        return merged


def _field(path, lineno, type_, name):
    """The Field `type_ name` of line `lineno` of `path`, or MsgFileError."""
    if not _FIELD_NAME.fullmatch(name) or keyword.iskeyword(name) or '__' in name or name.endswith('_'):
        raise MsgFileError(f'{path}:{lineno}: {name!r} is not a field name')
    if type_ in _SCALARS:
        return Field(name, type_, 'scalar', ((_SCALARS[type_], 1),))
    array = _FLOAT_ARRAY.fullmatch(type_)
    if array:
        return Field(name, type_, 'array', (('d', int(array.group(1))),))
    if type_ == _TIME_TYPE:
        return Field(name, type_, 'time', TIME_CODES)
    if type_ == _HEADER_TYPE:
        return Field(name, type_, 'header', ())
    raise MsgFileError(f'{path}:{lineno}: field type {type_!r} is not one heli_runtime.wire reads '
                       f'(it reads {_KNOWN_TYPES})')


def read_layout(path, type_name=None):
    """The Layout of the .msg file `path` (`type_name`: heli_msgs/msg/<its stem> unless given).

    The grammar: `#` comments and blank lines, constants (`uint8 NAME = 1`, not fields), fields
    `TYPE name` (a default value after the name is allowed and ignored: the wire does not carry it).
    The first field must be `std_msgs/Header header`; a type other than a fixed-size primitive, float64[N]
    and builtin_interfaces/Time raises MsgFileError naming the file, the line and the type."""
    path = Path(path)
    type_name = type_name or f'{_MSG_PACKAGE}/msg/{path.stem}'
    try:
        text = path.read_text(encoding='utf-8')
    except (OSError, UnicodeDecodeError) as exc:
        raise MsgFileError(f'{path}: cannot read the message definition: {exc}') from None
    fields = []
    for lineno, line in enumerate(text.splitlines(), 1):
        code = line.split('#', 1)[0]
        words = code.split()
        if not words or '=' in code:
            continue                                            # blank, comment or constant
        if len(words) < 2:
            raise MsgFileError(f'{path}:{lineno}: expected a field `TYPE name`, got {line.strip()!r}')
        field = _field(path, lineno, words[0], words[1])
        if (field.kind == 'header') != (not fields) or (field.kind == 'header' and field.name != 'header'):
            raise MsgFileError(f'{path}:{lineno}: {field.type} {field.name}: heli_runtime.wire reads messages '
                               f'whose first field, and only that, is {_HEADER_TYPE} header')
        if any(f.name == field.name for f in fields):
            raise MsgFileError(f'{path}:{lineno}: field {field.name!r} declared twice')
        fields.append(field)
    if not fields:
        raise MsgFileError(f'{path}: no fields (heli_runtime.wire reads messages whose first field is '
                           f'{_HEADER_TYPE} header)')
    return Layout(type_name, path, tuple(fields))


def msg_dir():
    """The directory of heli_msgs' .msg files: its share folder in the ament index, else this source
    tree's ros2_ws/src/heli_msgs/msg; MsgFileError if neither exists."""
    looked = []
    try:
        from ament_index_python.packages import PackageNotFoundError, get_package_share_directory
    except ImportError:
        looked.append('the ament index (ament_index_python not importable)')
    else:
        try:
            share = Path(get_package_share_directory(_MSG_PACKAGE)) / 'msg'
        except (PackageNotFoundError, OSError) as exc:     # OSError: AMENT_PREFIX_PATH unset or empty
            looked.append(f'the ament index ({type(exc).__name__}: {exc})')
        else:
            if share.is_dir():
                return share
            looked.append(str(share))
    source = Path(__file__).resolve().parents[2] / _MSG_PACKAGE / 'msg'
    if source.is_dir():
        return source
    looked.append(str(source))
    raise MsgFileError(f'{_MSG_PACKAGE}: no msg directory found; looked in {", ".join(looked)}')


def _read_layouts():
    return {f'{_MSG_PACKAGE}/msg/{path.stem}': read_layout(path) for path in sorted(msg_dir().glob('*.msg'))}


# Type name -> Layout of every heli_msgs message: the streams of the loop and each law's internals message.
LAYOUTS = _read_layouts()
