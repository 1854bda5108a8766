"""The plant's command authentication and its security report, without ROS.

`CommandGuard` is the heli_runtime.stream_auth.StreamGuard of servo_command: with `command_auth` on (the
default) only a command signed with the key of `command_key_file` and newer than the last accepted one of
its link is applied, and without a key the plant refuses to start; with `command_auth` off, the user's
explicit opt-out, every finite one. Its report for /diagnostics names commands refused since the previous
report, a second writer on servo_command or commands from a second link.
"""

from heli_runtime.signing import COMMAND_TYPE
from heli_runtime.stream_auth import OFF_TEXT, StreamGuard, no_key, reader_key

NO_KEY = no_key('servo commands', 'the controller signs')
OFF = OFF_TEXT


class CommandGuard(StreamGuard):
    """`settings` holds the plant's parameter values by name (command_auth, command_key_file,
    command_max_skew); `warn(kind, text)` reports a refused command (the node throttles per kind)."""

    def __init__(self, settings, warn):
        super().__init__('servo_command', COMMAND_TYPE, reader_key(settings, 'servo commands', 'the controller signs'),
                         warn, 'servo command', 'command', 'commands', 'controller',
                         settings['command_max_skew'])
