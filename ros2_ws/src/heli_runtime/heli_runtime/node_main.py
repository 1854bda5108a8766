"""The `main()` of every heli executable: init, construct, spin, clean shutdown on Ctrl-C or SIGTERM."""

import datetime
import faulthandler
import os
import signal
import sys
import threading
import time

import rclpy
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.signals import SignalHandlerOptions

from heli_runtime.realtime import GcPolicy, apply_settings, fifo_thread, leave_fifo

REALTIME_PARAMETERS = ('rt_priority', 'cpu_affinity', 'lock_memory', 'gc_mode')
# A stopping node still running this long after SIGINT or SIGTERM exits (watch_stop_signals); below
# the 5 s after which `ros2 launch` and heli_launch escalate to the next signal.
STOP_GRACE_S = 3.0
# A main thread that has not come back to the spin loop for STALL_DUMP_S (a callback or an executor call
# stuck, perhaps in C holding the GIL, where no Python thread runs either) gets every thread's Python stack
# written to stderr by faulthandler's C code (StallDump): the evidence a stuck node otherwise takes with it
# when it is killed. Under the 5 s after which the launchers escalate. A clean-up after a stop signal still
# running after STOP_DUMP_S gets its stack written and the process ended, status 1, by faulthandler's own
# C thread, which needs no GIL: rclpy's destroy_node was seen blocked there for good, in C with the GIL
# held, so that no Python timer could end it and only the launchers' SIGKILL did, 10 s later. STOP_DUMP_S
# is longer than STOP_GRACE_S: where Python still runs, watch_stop_signals ends the process first (status
# 0, its stack written too).
# HELI_STALL_DUMP_S in the environment sets the first (a smaller value finds shorter stalls: 0.2 s shows
# where a loop of 250-500 Hz stops).
STALL_DUMP_S = 4.0
STOP_DUMP_S = 3.5
STALL_DUMP_ENV = 'HELI_STALL_DUMP_S'
# The clean-up dump's timer thread: the highest SCHED_FIFO priority, since it must run whatever else does.
STOP_WATCHDOG_PRIORITY = 99


def dump_header(after_s):
    """The line faulthandler writes first in a dump `after_s` s after it was armed ('Timeout (0:00:02)!')."""
    return f'Timeout ({datetime.timedelta(seconds=after_s)})!'


def stall_dump_s(environ=os.environ):
    """The stall watchdog's delay, s: HELI_STALL_DUMP_S if set (a number > 0), else STALL_DUMP_S."""
    text = environ.get(STALL_DUMP_ENV)
    if text is None:
        return STALL_DUMP_S
    try:
        value = float(text)
    except ValueError:
        value = None
    if value is None or not 0.0 < value < float('inf'):
        raise ValueError(f'{STALL_DUMP_ENV}: expected a number of seconds > 0, got {text!r}')
    return value


class StallDump:
    """A watchdog of the main thread. `alive(now)` (monotonic s) pushes a SIGALRM `after_s` into the future
    (setitimer, at most every `rearm_s`); faulthandler's C handler of SIGALRM writes every thread's stack
    when it comes, GIL or not, and the process goes on. A syscall a thread is in restarts after it. No
    thread is made per re-arm: faulthandler.dump_traceback_later starts a thread each time, a hiccup of
    0.1-1 ms in a 500 Hz loop. `stopping()` arms dump_traceback_later once for the clean-up, where it also
    ends the process (status 1); `cancel()` ends both."""

    def __init__(self, after_s=STALL_DUMP_S, rearm_s=None, stop_after_s=STOP_DUMP_S):
        self.after_s, self.stop_after_s = after_s, stop_after_s
        self.rearm_s = min(1.0, after_s / 4) if rearm_s is None else rearm_s
        self._next = None
        self._registered = False

    def alive(self, now):
        if self._next is None or now >= self._next:
            if not self._registered:
                faulthandler.register(signal.SIGALRM, all_threads=True)
                self._registered = True
            signal.setitimer(signal.ITIMER_REAL, self.after_s)
            self._next = now + self.rearm_s

    def _disarm(self):
        if self._registered:
            signal.setitimer(signal.ITIMER_REAL, 0)
            faulthandler.unregister(signal.SIGALRM)
            self._registered = False

    def stopping(self):
        """Arms the clean-up's dump, which also ends the process (status 1). Its timer thread starts on
        SCHED_FIFO STOP_WATCHDOG_PRIORITY where the OS permits (a thread inherits its creator's policy): above
        every thread of a node, so that threads spinning at the node's priority cannot keep it from ending
        the process. The thread is made now, not when it fires: ending the process then needs no new thread
        (docs/realtime.md: a timer whose thread was made on firing once let a stuck node run on)."""
        self._disarm()
        with fifo_thread(STOP_WATCHDOG_PRIORITY):
            faulthandler.dump_traceback_later(self.stop_after_s, exit=True)

    def cancel(self):
        self._disarm()
        faulthandler.cancel_dump_traceback_later()


# The Fast DDS profile every heli process takes by default, and where Fast DDS looks for one of the user's.
DDS_PROFILE = os.path.join(os.path.dirname(os.path.abspath(__file__)), 'fastdds_profile.xml')
# Fast DDS 2 (Jazzy's) reads the first variable and file, Fast DDS 3 the second; either is the user's choice.
DDS_PROFILE_VARIABLES = ('FASTRTPS_DEFAULT_PROFILES_FILE', 'FASTDDS_DEFAULT_PROFILES_FILE')
DDS_WORKING_DIRECTORY_PROFILES = ('DEFAULT_FASTRTPS_PROFILES.xml', 'DEFAULT_FASTDDS_PROFILES.xml')


def middleware_defaults():
    """The middleware settings every heli process takes unless its environment chooses otherwise; call
    before rclpy.init.

    - DDS discovery stays on this host (Jazzy's ROS_AUTOMATIC_DISCOVERY_RANGE; the older
      ROS_LOCALHOST_ONLY counts as a choice too): who may command the servos starts with who can see them.
    - Fast DDS reads heli_runtime/fastdds_profile.xml (a heartbeat every 10 ms on every writer, so that a
      reliable stream repairs a lost sample within a few ticks instead of holding back its writer's later
      samples for up to 3 s) unless the environment names a profile file (FASTRTPS_DEFAULT_PROFILES_FILE, or
      Fast DDS 3's FASTDDS_DEFAULT_PROFILES_FILE) or the working directory holds Fast DDS's default one.
    - Fast DDS's publication mode (RMW_FASTRTPS_PUBLICATION_MODE) is left to the environment: both modes have
      a failure seen here (docs/realtime.md, "Fast DDS publication mode").
    """
    if 'ROS_AUTOMATIC_DISCOVERY_RANGE' not in os.environ and 'ROS_LOCALHOST_ONLY' not in os.environ:
        os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    if not any(name in os.environ for name in DDS_PROFILE_VARIABLES) and not any(
            os.path.exists(name) for name in DDS_WORKING_DIRECTORY_PROFILES):
        for name in DDS_PROFILE_VARIABLES:
            os.environ[name] = DDS_PROFILE


def make_executor(kind=None, context=None):
    """'events' (rclpy.experimental.EventsExecutor, the default: about five times the message throughput
    of the others here) or 'single' (SingleThreadedExecutor); HELI_EXECUTOR chooses when `kind` is None.
    MultiThreadedExecutor is not offered: it starves timers on two cores."""
    kind = kind or os.environ.get('HELI_EXECUTOR', 'events')
    if kind == 'events':
        from rclpy.experimental import EventsExecutor
        return EventsExecutor(context=context)
    if kind == 'single':
        return SingleThreadedExecutor(context=context)
    raise ValueError(f"executor: expected 'events' or 'single' (HELI_EXECUTOR), got {kind!r}")


def realtime_setup(node, name):
    """Apply the node's real-time parameters (those of REALTIME_PARAMETERS it declares) to its process:
    CPU affinity, SCHED_FIFO, mlockall (each refusal one warning), and the GC policy, started last so that
    the objects of start-up are frozen. Returns the GcPolicy the spin loop calls between callbacks."""
    values = {p: node.get_parameter(p).value for p in REALTIME_PARAMETERS if node.has_parameter(p)}
    warn = node.get_logger().warning
    apply_settings(values.get('rt_priority', 0), values.get('cpu_affinity', ''),
                   values.get('lock_memory', False), warn)
    policy = GcPolicy(values.get('gc_mode', 'auto'))
    policy.after_startup(time.monotonic())
    return policy


def run_node(node_class, name, args=None):
    """Spin one node on a single-threaded executor (see `make_executor`) until SIGINT or SIGTERM.

    The signals only raise a flag, checked between callbacks: shutting the context down from inside a
    signal handler would interrupt a callback mid-publish (rclpy's default handler does, and the
    EventsExecutor then logs the interrupted callback as a fatal error). A construction error (a bad
    parameter) prints one line naming it and exits with status 2.
    """
    middleware_defaults()
    try:
        watchdog = StallDump(stall_dump_s())
    except ValueError as exc:
        print(f'{name}: {exc}', file=sys.stderr)
        return 2
    stop, stage = [], ['start-up']
    watch_stop_signals(name, stop, stage)
    rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    try:
        node = node_class()
    except ValueError as exc:
        print(f'{name}: {exc}', file=sys.stderr)
        rclpy.try_shutdown()
        return 2
    start = getattr(node, 'start', None)
    if start is not None:
        start()
    try:
        executor = make_executor()
    except ValueError as exc:
        print(f'{name}: {exc}', file=sys.stderr)
        node.destroy_node()
        rclpy.try_shutdown()
        return 2
    executor.add_node(node)
    try:
        gc_policy = realtime_setup(node, name)
    except ValueError as exc:
        print(f'{name}: {exc}', file=sys.stderr)
        node.destroy_node()
        rclpy.try_shutdown()
        return 2
    try:
        # spin_once in a loop, not spin(): the loop sees the stop flag within 0.1 s (the EventsExecutor's
        # spin() would not return on a signal at all). Between two callbacks the GC policy may collect.
        stage[0] = 'spinning'
        while not stop and rclpy.ok():
            executor.spin_once(timeout_sec=0.1)
            now = time.monotonic()
            gc_policy.maybe_collect(now)
            watchdog.alive(now)
    except ExternalShutdownException:
        pass
    finally:
        # A repeated Ctrl-C (a terminal and `ros2 launch` both send one) must not kill the process during
        # its clean-up or the interpreter's teardown, where Python restores the default handlers.
        for sig in (signal.SIGINT, signal.SIGTERM):
            signal.signal(sig, signal.SIG_IGN)
        # The clean-up has no deadline: on normal scheduling, threads of the node that would spin in it
        # share the CPUs with the rest of the machine instead of holding them (realtime.leave_fifo).
        leave_fifo()
        watchdog.stopping()
        stage[0] = 'executor shutdown'
        executor.shutdown()
        # The node's own outputs first (a recorder's bag), then rclpy's and the middleware's clean-up.
        stage[0] = 'node clean-up'
        finish = getattr(node, 'finish', None)
        if finish is not None:
            finish()
        stage[0] = 'node destruction'
        node.destroy_node()
        stage[0] = 'rclpy shutdown'
        rclpy.try_shutdown()
        watchdog.cancel()
        stage[0] = 'interpreter exit'
    return 0


def watch_stop_signals(name, stop, stage, grace_s=STOP_GRACE_S):
    """SIGINT and SIGTERM append to `stop` (the spin loop ends at its next turn and the clean-up runs).
    Python runs a signal handler only when the main thread is back in the interpreter, which an executor
    call stuck in C never is; but the C-level handler writes the signal to the wakeup fd from whichever
    thread takes it. A thread reading that fd starts a timer at the first signal: if the process is still
    there `grace_s` later, it says which stage (`stage[0]`) it was stuck in and exits, since the stop was
    asked for and a node has nothing left to save."""
    read_end, write_end = os.pipe()
    os.set_blocking(write_end, False)
    signal.set_wakeup_fd(write_end, warn_on_full_buffer=False)
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda *_: stop.append(True))

    def stuck():
        print(f'{name}: still in {stage[0]} {grace_s:g} s after the stop signal; exiting', file=sys.stderr,
              flush=True)
        faulthandler.dump_traceback(all_threads=True)
        os._exit(0)

    def take():
        if os.read(read_end, 64):
            stop.append(True)
            timer = threading.Timer(grace_s, stuck)
            timer.daemon = True
            timer.start()
    threading.Thread(target=take, name='stop-signals', daemon=True).start()
