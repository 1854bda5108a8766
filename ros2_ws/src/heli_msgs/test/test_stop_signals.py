"""heli_common.node_main.watch_stop_signals: a process whose main thread never comes back from a blocking
call still stops within the grace time of a SIGINT, saying where it was stuck."""

import signal
import subprocess
import sys
import time

PROGRAM = '''
import threading
from heli_common.node_main import watch_stop_signals
stop = []
watch_stop_signals('probe', stop, ['a blocking call'], grace_s=0.5)
print('ready', flush=True)
threading.Event().wait()        # the main thread never returns to the spin loop
'''


def test_a_stuck_main_thread_exits_within_the_grace_time_of_sigint():
    proc = subprocess.Popen([sys.executable, '-c', PROGRAM], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True)
    try:
        assert proc.stdout.readline().strip() == 'ready'
        sent = time.monotonic()
        proc.send_signal(signal.SIGINT)
        status = proc.wait(timeout=10)
        took = time.monotonic() - sent
    finally:
        proc.kill()
    err = proc.stderr.read()
    assert status == 0, err
    assert 0.4 <= took < 5.0, took
    assert 'probe: still in a blocking call 0.5 s after the stop signal; exiting' in err, err
    assert 'Traceback' not in err, err
