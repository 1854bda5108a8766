"""The live server's streams in the one-process run (`heli_run --live`), taken from the stack's own
publications in the same process instead of DDS subscriptions: each stream publisher of the four nodes
hands the bytes it publishes to the server's handler as well, right after publishing them. The bytes are
those a subscription would have delivered, so heli_viz.streams works on them unchanged; what is saved
is the delivery of every 500 Hz sample to one more reader (in Fast DDS about 15-20 us of the loop's own
thread per sample, four streams per tick), for samples the server then mostly thins away.

The controller's internals go out only while someone subscribes (heli_control.controller_state), so the
server takes them from that publisher's `taps` rather than from its publish. No ROS import: the stack's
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
