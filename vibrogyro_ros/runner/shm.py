"""Fast DDS shared-memory segments left behind by participants that died.

Every participant of the project's profile maps a 32 MiB SHM segment, ``fastdds_<id>`` in
``/dev/shm``, beside a lock file ``fastdds_<id>_el`` that it holds with ``flock`` for its
whole life. A participant that exits normally removes both; one that is killed (a crash, a
SIGKILL, a fault test) leaves them, and the memory stays taken until reboot. A segment is
dead when its lock can be taken: :func:`remove_dead_segments` removes those and leaves every
live one, as Fast DDS's own ``fastdds shm clean`` does in a full ROS 2 install. The runner
calls it before a run starts its nodes, and the test session before and after.
"""

from __future__ import annotations

import contextlib
import fcntl
import os
import re
import time
from dataclasses import dataclass
from pathlib import Path

#: Where Linux keeps POSIX shared memory.
SHM_DIR = Path("/dev/shm")
#: A participant's segment lock file (not the per-port ones, which Fast DDS reclaims itself).
_LOCK = re.compile(r"^fastdds_[0-9a-f]{16}_el$")


@dataclass(frozen=True)
class Cleaned:
    """What :func:`remove_dead_segments` did."""

    segments: int
    bytes: int
    live: int


def remove_dead_segments(directory: Path = SHM_DIR, *, min_age: float = 5.0) -> Cleaned:
    """Remove the segments in ``directory`` whose owner is gone; keep the live ones.

    A lock file younger than ``min_age`` seconds is left alone: its participant may have
    created it and not yet taken the lock. Never raises for a vanished or unreadable file:
    another process may clean at once.
    """
    now = time.time()
    removed = freed = live = 0
    try:
        names = os.listdir(directory)
    except OSError:
        return Cleaned(0, 0, 0)
    for name in names:
        if not _LOCK.match(name):
            continue
        lock = directory / name
        segment = directory / name[: -len("_el")]
        try:
            if now - lock.stat().st_mtime < min_age:
                continue
            fd = os.open(lock, os.O_RDONLY | os.O_CLOEXEC)
        except OSError:
            continue
        try:
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except BlockingIOError:
                live += 1  # its participant holds the lock: in use
                continue
            except OSError:
                continue
            # ours now: the owner is dead, and nobody else attaches to a random name
            with contextlib.suppress(OSError):
                freed += segment.stat().st_size
                segment.unlink()
                removed += 1
            with contextlib.suppress(OSError):
                lock.unlink()
        finally:
            os.close(fd)
    return Cleaned(removed, freed, live)
