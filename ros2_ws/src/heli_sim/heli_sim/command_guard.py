"""The plant's command authentication and its security report, without ROS.

`CommandGuard` decides whether a finite servo command may be applied: with `command_auth` on (the default) only
one signed with the key of `command_key_file` and newer than the last accepted one of its link
(heli_runtime.signing.CommandVerifier), and without a key it refuses to start; with `command_auth` off, the
user's explicit opt-out, every one. Either way it keeps the link ids of the applied commands. Its report
for /diagnostics adds the authentication figures and names the security problem: commands refused since
the previous report, a second writer on servo_command or commands from a second link.
"""

import time

from heli_runtime.signing import CommandVerifier, load_key_parameter

NO_KEY = ('parameter command_key_file: empty while command_auth is on (servo commands must be authenticated): '
          'give the key the controller signs with (-p command_key_file:=PATH; ./heli keygen PATH makes one), or '
          'opt out with -p command_auth:=off')
OFF = 'off (command_auth off): any writer is obeyed'


class CommandGuard:
    """`settings` holds the plant's parameter values by name (command_key_file, command_max_skew);
    `warn(kind, text)` reports a refused command (the node throttles per kind)."""

    def __init__(self, settings, warn):
        key_file = settings['command_key_file']
        auth = settings.get('command_auth', 'on')
        if auth == 'on' and not key_file:
            raise ValueError(NO_KEY)
        self.verifier = (CommandVerifier(load_key_parameter(key_file), settings['command_max_skew'])
                         if auth == 'on' else None)
        self.verifying_ns = 0            # time inside the verifier (its cost, on /diagnostics)
        self.links = set()               # link ids of the applied commands
        self.writers = 0                 # publishers on servo_command, at the last report
        self._refused_reported = 0       # verifier refusals up to the previous report
        self.warn = warn

    def authentic(self, msg):
        """True if the command may be applied: signed with the key and newer than the last accepted one
        of its link (always true without a key). A refusal is counted and reported (throttled)."""
        verifier = self.verifier
        if verifier is None:
            self.links.add(msg.link_id)
            return True
        started = time.perf_counter_ns()
        reason = verifier.check(msg)
        self.verifying_ns += time.perf_counter_ns() - started
        if reason is None:
            self.links.add(msg.link_id)
            return True
        self.warn(reason, f'refused a servo command: {verifier.last_refusal} '
                  f'({verifier.refused[reason]} {reason} so far)')
        return False

    def report(self, values, command_writers):
        """Adds the command-authentication figures to `values`, with `command_writers` publishers on
        servo_command; returns the problem if commands were refused since the previous report, a second
        writer is on servo_command or commands came from a second link, else None."""
        self.writers = command_writers
        links = ', '.join(map(str, sorted(self.links)))
        values['servo_command writers'] = command_writers
        values['command links seen'] = links or 'none'
        problems = []
        if command_writers > 1:
            problems.append(f'{command_writers} writers on servo_command (expected one controller)')
        if len(self.links) > 1:
            problems.append(f'commands from {len(self.links)} links ({links})')
        verifier = self.verifier
        if verifier is None:
            values['command authentication'] = OFF
            return '; '.join(problems) or None
        values['command authentication'] = 'on (HMAC-SHA256)'
        values['accepted signed commands'] = verifier.accepted
        values['command verification time (s, total)'] = f'{self.verifying_ns * 1e-9:.6f}'
        for reason, n in verifier.refused.items():
            values[f'refused commands: {reason}'] = n
        new = verifier.refused_total - self._refused_reported
        self._refused_reported = verifier.refused_total
        if new:
            problems.insert(0, f'{new} servo commands refused since the last report (last: {verifier.last_refusal})')
        return '; '.join(problems) or None
