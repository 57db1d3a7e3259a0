"""
ROS domains for the DDS tests: each claim is a domain no other test process is using.

A fixed ``ROS_DOMAIN_ID`` per test file isolates the files of one run from each other, but not
two runs at once (two worktrees, or the same suite started twice on a loaded machine): their
nodes would discover each other and answer each other's messages. ``claim_domain`` takes an
exclusive ``flock`` on ``/tmp/deepc_avoidance_ros_domain_<id>.lock`` for the first free id of
the pool (1-101, the ids whose DDS ports fit below the Linux ephemeral range) and holds it until
``release_domain`` or the end of the process (the kernel drops the lock with the file). Discovery
is limited to localhost by ``conftest.py`` for the whole session.
"""

import fcntl
import os
from typing import Dict

POOL = range(1, 102)
LOCK_DIR = os.environ.get('DEEPC_TEST_LOCK_DIR', '/tmp')
_held: Dict[int, int] = {}


def claim_domain() -> int:
    """Return a ROS domain id no other process of the suite holds; hold it."""
    for domain_id in POOL:
        if domain_id in _held:
            continue
        path = os.path.join(LOCK_DIR, f'deepc_avoidance_ros_domain_{domain_id}.lock')
        fd = os.open(path, os.O_CREAT | os.O_RDWR, 0o666)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            os.close(fd)
            continue
        _held[domain_id] = fd
        return domain_id
    raise RuntimeError(f'no free ROS domain in {POOL.start}-{POOL.stop - 1} (all claimed)')


def release_domain(domain_id: int) -> None:
    """Give a claimed domain back (no-op if not held)."""
    fd = _held.pop(domain_id, None)
    if fd is not None:
        os.close(fd)
