"""A timer that ends the process with a chosen status from a thread that runs no Python (Linux; no ROS import).

`ExitTimer(after_s, status).arm()` asks glibc for a POSIX timer (timer_create, SIGEV_THREAD) whose
notification is `_exit(status)` itself: when it expires, glibc starts a thread that calls `_exit` directly.
That thread needs neither the GIL nor the main thread, so the process ends even while a thread blocks
for good inside a C library holding the GIL, where no Python timer can run (heli_runtime.node_main: rclpy's
node destruction, seen blocked so inside the middleware). `cancel()` deletes the timer. Nothing is
flushed at the exit: whoever arms it flushes what must be written first.
"""

import ctypes

CLOCK_MONOTONIC = 1
SIGEV_THREAD = 2


class _Sigevent(ctypes.Structure):
    """struct sigevent of Linux (64 bytes): the value passed to the notification, then for SIGEV_THREAD the
    function and its thread's attributes."""
    _fields_ = [('value', ctypes.c_void_p), ('signo', ctypes.c_int), ('notify', ctypes.c_int),
                ('function', ctypes.c_void_p), ('attributes', ctypes.c_void_p), ('_pad', ctypes.c_int * 8)]


class _Timespec(ctypes.Structure):
    _fields_ = [('sec', ctypes.c_long), ('nsec', ctypes.c_long)]


class _Itimerspec(ctypes.Structure):
    _fields_ = [('interval', _Timespec), ('value', _Timespec)]


def _libc():
    # The process's own symbols, libc's among them: ctypes.util.find_library would run ldconfig in a
    # subprocess, at the watchdog's real-time priority.
    return ctypes.CDLL(None, use_errno=True)


class ExitTimer:
    """Ends the process with exit status `status` (0-255) `after_s` seconds after `arm()`, unless
    `cancel()` comes first. Arming raises OSError where the C library refuses the timer."""

    def __init__(self, after_s, status=0, libc=None):
        if not (isinstance(status, int) and not isinstance(status, bool) and 0 <= status <= 255):
            raise ValueError(f'status: expected an integer in 0..255, got {status!r}')
        if not 0.0 < after_s < float('inf'):
            raise ValueError(f'after_s: expected a number of seconds > 0, got {after_s!r}')
        self.after_s, self.status = after_s, status
        self._libc = libc or _libc()
        self._timer = None

    @property
    def armed(self):
        return self._timer is not None

    def arm(self):
        if self._timer is not None:
            return self
        libc = self._libc
        event = _Sigevent()
        event.notify = SIGEV_THREAD
        event.value = self.status or None          # union sigval: _exit receives it as its int argument
        event.function = ctypes.cast(libc._exit, ctypes.c_void_p).value
        timer = ctypes.c_void_p()
        if libc.timer_create(CLOCK_MONOTONIC, ctypes.byref(event), ctypes.byref(timer)) != 0:
            errno = ctypes.get_errno()
            raise OSError(errno, f'timer_create: {_strerror(errno)}')
        seconds = int(self.after_s)
        spec = _Itimerspec(value=_Timespec(seconds, int(round((self.after_s - seconds) * 1e9))))
        if libc.timer_settime(timer, 0, ctypes.byref(spec), None) != 0:
            errno = ctypes.get_errno()
            libc.timer_delete(timer)
            raise OSError(errno, f'timer_settime: {_strerror(errno)}')
        self._timer = timer
        return self

    def cancel(self):
        if self._timer is not None:
            self._libc.timer_delete(self._timer)
            self._timer = None


def _strerror(errno):
    import os
    return os.strerror(errno)
