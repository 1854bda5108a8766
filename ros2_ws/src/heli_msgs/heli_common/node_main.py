"""The `main()` of every heli executable: init, construct, spin, clean shutdown on Ctrl-C or SIGTERM."""

import os
import signal
import sys

import rclpy
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor


def localhost_discovery_by_default():
    """DDS discovery stays on this host unless the user chose otherwise (Jazzy's
    ROS_AUTOMATIC_DISCOVERY_RANGE; the older ROS_LOCALHOST_ONLY counts as a choice too): who may command
    the servos starts with who can see them."""
    if 'ROS_AUTOMATIC_DISCOVERY_RANGE' not in os.environ and 'ROS_LOCALHOST_ONLY' not in os.environ:
        os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'


def run_node(node_class, name, args=None):
    """Spin one node on a single-threaded executor (MultiThreadedExecutor starves timers on 2 cores).

    A construction error (a bad parameter) prints one line naming it and exits with status 2.
    """
    localhost_discovery_by_default()
    rclpy.init(args=args)
    # SIGTERM (what a process manager sends) shuts down as cleanly as Ctrl-C does.
    signal.signal(signal.SIGTERM, lambda *_: rclpy.try_shutdown())
    try:
        node = node_class()
    except ValueError as exc:
        print(f'{name}: {exc}', file=sys.stderr)
        rclpy.try_shutdown()
        return 2
    start = getattr(node, 'start', None)
    if start is not None:
        start()
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    try:
        executor.spin()
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        executor.shutdown()
        node.destroy_node()
        rclpy.try_shutdown()
    return 0
