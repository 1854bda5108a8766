"""Altered copies of a recorded bag, for the bad-input tests of the bag tools."""

from pathlib import Path

from heli_bags.reader import open_bag
from heli_bags.writer import BagWriter


def copy_without(src, dst, drop=(), retype=None):
    """A copy of bag `src` without the topics `drop`; retype: (topic, new type, topic whose messages to
    use) writes another type's messages under a topic's name."""
    with open_bag(src) as bag:
        writer = BagWriter(dst, custom_data=bag.custom_data)
        conns = {}
        for topic, t, data in bag.messages():
            if topic in drop:
                continue
            name, msgtype = topic, bag.topics[topic].msgtype
            if retype and topic == retype[2]:
                name, msgtype = retype[0], retype[1]
            elif retype and topic == retype[0]:
                continue
            if name not in conns:
                conns[name] = writer.add_connection(name, msgtype)
            writer.write(conns[name], t, data)
        writer.close()
    return Path(dst)
