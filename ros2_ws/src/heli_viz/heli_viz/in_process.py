"""The live server's streams in the one-process run (`heli_run --live`), taken from the stack's own
publications in the same process instead of DDS subscriptions: each stream publisher of the four nodes
hands the bytes it publishes to the server's handler as well, right after publishing them. The bytes are
those a subscription would have delivered, so heli_viz.streams works on them unchanged; what is saved
is the delivery of every 500 Hz sample to one more reader (in Fast DDS about 15-20 us of the loop's own
thread per sample, four streams per tick), for samples the server then mostly thins away.

The controller's internals go out only while someone subscribes (heli_control.controller_state), so the
server takes them from that publisher's `taps` rather than from its publish. What the stack publishes
before the controller's step is handled once its command is out (AfterTheCommand), and the server's
flush follows a command too, so that neither lies between a state and its command. No ROS import: the stack's
nodes and publishers are used through their attributes (heli_bringup.harness.Stack).
"""


def tap(publisher, listener):
    """Make `publisher.publish(data)` also call `listener(data)`, after the publication."""
    publish = publisher.publish

    def publish_and_tap(data):
        publish(data)
        listener(data)
    publisher.publish = publish_and_tap


def attach(stack, handlers):
    """Hand the publications of `stack`'s nodes to `handlers` ({resolved topic name: callable taking the
    serialized message}); the topics taken in process, sorted. A handler whose topic no node of the stack
    publishes is left out (another law's internals)."""
    handlers = dict(handlers)
    taken = []
    internals = stack.controller.internals
    handler = handlers.pop(internals.publisher.topic_name, None)
    if handler is not None:
        internals.taps.append(handler)
        taken.append(internals.publisher.topic_name)
    for node in stack.nodes:
        for publisher in node.publishers:
            handler = handlers.pop(publisher.topic_name, None)
            if handler is not None:
                tap(publisher, handler)
                taken.append(publisher.topic_name)
    return sorted(taken)


class AfterTheCommand:
    """Holds the server's handling of what the stack publishes before the controller's step (the true
    state, the reference, the poses) until the controller's command has gone out, then runs it in the
    order it came: in real time the server's work on a sample then lies outside the state-to-command path
    (the plant's timer call would otherwise decode and write the state and its pose before the noise node
    is served), and in lockstep it is the same work on the same thread. Everything else runs at once,
    after what is held (`drain`; the node's flush timer drains too, should no command come)."""

    def __init__(self):
        self.held = []

    def arrange(self, handlers, command_topic, direct=(), after_command=None):
        """`handlers` ({topic: handler}) with the command's draining first, those of `direct` as they are
        (the controller's internals, published after the command), every other one held. `after_command()`,
        if given, runs after the command's handler: work put there waits for no state (the server's flush)."""
        arranged = {}
        for topic, handler in handlers.items():
            if topic == command_topic:
                arranged[topic] = self.first_drained(handler, after_command)
            elif topic in direct:
                arranged[topic] = handler
            else:
                arranged[topic] = self._holding(handler)
        return arranged

    def _holding(self, handler):
        held = self.held

        def hold(data):
            held.append((handler, data))
        return hold

    def first_drained(self, handler, then=None):
        """`handler`, called once what is held has run (and followed by `then()`, if given)."""
        def drain_and_handle(*args):
            if self.held:
                self.drain()
            handler(*args)
            if then is not None:
                then()
        return drain_and_handle

    def drain(self):
        held = self.held.copy()
        self.held.clear()                  # the same list: the holding handlers append to it
        for handler, data in held:
            handler(data)
