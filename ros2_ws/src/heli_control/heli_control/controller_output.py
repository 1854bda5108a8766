"""What the rise_controller node sends for its loop, without ROS: the servo commands and rise_state.

`ControllerOutput` hands each input to heli_control.controller_loop.ControllerLoop with the time of its
arrival (`now_ns()`, the node's clock) and sends what the loop returns: each command serialized
(heli_runtime.wire), its bytes signed when the node has a `signer` (heli_runtime.signing.CommandSigner; the
time inside it counted for /diagnostics), and handed to `send` (the servo_command publisher's publish);
after each step of the law, rise_state through `internals` (heli_control.controller_state
.ControllerStatePublisher). `monitor` (the node's CycleMonitor: begin() -> started, end(started)) times
every call that the loop answered.
"""

import time

from heli_runtime.wire import encode_command

from heli_control.controller_loop import MODE_ACTIVE


class ControllerOutput:
    def __init__(self, loop, send, internals, monitor, now_ns, signer=None):
        self.loop = loop
        self.send = send
        self.internals = internals
        self.monitor = monitor
        self.now_ns = now_ns
        self.signer = signer
        self.signing_ns = 0                 # time inside the signer (its cost, on /diagnostics)

    def answer(self, handler, *sample):
        """Hand an input to the loop (`handler`: one of its methods, called with `sample` and the time);
        send the command it returns, and rise_state after a step."""
        started = self.monitor.begin()
        loop = self.loop
        ticks = loop.ticks
        command = handler(*sample, self.now_ns())
        if command is not None:
            self.publish(command)
            if loop.ticks != ticks:
                self.internals.publish(command, loop.law, loop.stepped_on)
            self.monitor.end(started)

    def watchdog(self):
        """The loop's watchdog (realtime, at the control rate): the commands it returns, in order, and
        rise_state after the step of a backlog."""
        started = self.monitor.begin()
        loop = self.loop
        ticks = loop.ticks
        commands = loop.on_watchdog(self.now_ns())
        for command in commands:
            self.publish(command)
            if command.mode == MODE_ACTIVE and loop.ticks != ticks:
                self.internals.publish(command, loop.law, loop.stepped_on)
        if commands:
            self.monitor.end(started)

    def deactivate(self):
        """The loop stops commanding: its neutral command, sent once."""
        self.publish(self.loop.deactivate(self.now_ns()))

    def publish(self, command):
        if command is None:
            return
        signer = self.signer
        if signer is None:
            self.send(encode_command(command))
            return
        command.link_id = signer.link_id
        data = encode_command(command)
        started = time.perf_counter_ns()
        data = signer.sign_encoded(data)
        self.signing_ns += time.perf_counter_ns() - started
        self.send(data)

    def diagnostic_values(self, now_ns):
        """The loop's figures for /diagnostics at `now_ns` (the node's clock), with the signer's."""
        loop = self.loop
        values = loop.diagnostic_values(now_ns)
        signer = self.signer
        values['command signing'] = f'on, link {signer.link_id}' if signer else 'off (no command_key_file)'
        if signer is not None:
            values['command signing time (s, total)'] = f'{self.signing_ns * 1e-9:.6f}'
        values['neutral mode'] = loop.neutral.mode
        values['lifecycle'] = loop.lifecycle
        return values
