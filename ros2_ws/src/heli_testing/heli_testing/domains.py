"""DDS domain ids for tests and benchmarks, one holder each. No ROS import.

Ids are claimed with an exclusive lock file per id (/tmp/heli-ros-domains/<id>.lock) held for as long as
the holder keeps the returned file open, so two test sessions on one machine, or a test and a benchmark,
never share a domain.
"""

import fcntl
import os
from pathlib import Path

# Fast DDS maps a domain id to UDP ports 7400 + 250 * id: ids above 232 overflow the port range. Id 0 (the
# default of every ROS tool) is left to people.
DOMAIN_IDS = range(1, 233)
LOCK_DIR = Path('/tmp/heli-ros-domains')
_next = [os.getpid() % len(DOMAIN_IDS)]


def claim_domain():
    """(domain id, open lock file) of a domain no other holder has claimed."""
    LOCK_DIR.mkdir(parents=True, exist_ok=True)
    for _ in range(len(DOMAIN_IDS)):
        domain = DOMAIN_IDS[_next[0] % len(DOMAIN_IDS)]
        _next[0] += 1
        handle = open(LOCK_DIR / f'{domain}.lock', 'w')
        try:
            fcntl.flock(handle, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            handle.close()
            continue
        return domain, handle
    raise RuntimeError(f'no free ROS domain id: all of {DOMAIN_IDS.start}..{DOMAIN_IDS.stop - 1} are claimed '
                       f'(lock files in {LOCK_DIR})')
