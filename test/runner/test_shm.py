"""Dead Fast DDS segments are freed, live ones kept: with files, then with real participants."""

from __future__ import annotations

import fcntl
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from vibrogyro_ros.runner.shm import SHM_DIR, remove_dead_segments

PARTICIPANT = """
import sys, rclpy
from std_msgs.msg import String
rclpy.init()
node = rclpy.create_node("shm_probe")
node.create_publisher(String, "shm_probe", 1)
print("up", flush=True)
sys.stdin.read()  # until the test closes stdin, or kills us
"""


def _segment(directory: Path, ident: str, size: int = 4096) -> tuple[Path, Path]:
    seg = directory / f"fastdds_{ident}"
    seg.write_bytes(b"\0" * size)
    lock = directory / f"fastdds_{ident}_el"
    lock.touch()
    return seg, lock


def test_a_segment_whose_lock_is_free_is_removed_and_a_held_one_kept(tmp_path: Path) -> None:
    dead = _segment(tmp_path, "00000000000000aa", 8192)
    live = _segment(tmp_path, "00000000000000bb")
    other = tmp_path / "fastdds_port7000"
    other.touch()
    fd = os.open(live[1], os.O_RDONLY)
    fcntl.flock(fd, fcntl.LOCK_EX)  # as the owning participant holds it
    try:
        done = remove_dead_segments(tmp_path, min_age=0)
    finally:
        os.close(fd)
    assert (done.segments, done.bytes, done.live) == (1, 8192, 1)
    assert not dead[0].exists() and not dead[1].exists()
    assert live[0].exists() and live[1].exists() and other.exists()


def test_a_fresh_lock_file_is_left_to_its_participant(tmp_path: Path) -> None:
    seg, lock = _segment(tmp_path, "00000000000000cc")
    assert remove_dead_segments(tmp_path).segments == 0  # created just now: maybe not locked yet
    old = time.time() - 60
    os.utime(lock, (old, old))
    assert remove_dead_segments(tmp_path).segments == 1 and not seg.exists()


def test_a_missing_directory_is_nothing_to_do(tmp_path: Path) -> None:
    assert remove_dead_segments(tmp_path / "absent").segments == 0


def _locks() -> list[Path]:
    """The participants' segment lock files (a port's, ``fastdds_port<N>_el``, is not one)."""
    return [p for p in SHM_DIR.glob("fastdds_*_el") if not p.name.startswith("fastdds_port")]


def _segments() -> set[str]:
    return {p.name for p in _locks()}


def _held_by(pid: int) -> set[str]:
    """The segment lock files ``pid`` holds (other sessions may start participants too)."""
    inodes = set()
    for line in Path("/proc/locks").read_text().splitlines():
        fields = line.split()
        if "FLOCK" in fields and fields[4] == str(pid):
            inodes.add(int(fields[5].rsplit(":", 1)[1]))
    return {p.name for p in _locks() if p.stat().st_ino in inodes}


def _start() -> subprocess.Popen[str]:
    proc = subprocess.Popen(
        [sys.executable, "-c", PARTICIPANT],
        stdin=subprocess.PIPE,
        stdout=subprocess.PIPE,
        text=True,
    )
    assert proc.stdout is not None and proc.stdout.readline().strip() == "up"
    return proc


@pytest.mark.skipif(not SHM_DIR.is_dir(), reason="no /dev/shm")
def test_a_killed_participant_leaves_its_segment_until_cleaned() -> None:
    killed = _start()
    alive = _start()
    mine, theirs = _held_by(killed.pid), _held_by(alive.pid)
    try:
        assert len(mine) == 1 and len(theirs) == 1  # one segment each, SHM in use
        killed.send_signal(signal.SIGKILL)
        killed.wait(timeout=10)
        assert mine <= _segments()  # left behind: what this module is for
        remove_dead_segments(min_age=0)
        left = _segments()
        assert not (mine & left)
        assert not (SHM_DIR / next(iter(mine))[: -len("_el")]).exists()
        assert theirs <= left  # the live participant's segment is untouched
    finally:
        assert alive.stdin is not None
        alive.stdin.close()
        alive.wait(timeout=20)
    deadline = time.monotonic() + 10
    while theirs & _segments() and time.monotonic() < deadline:
        time.sleep(0.05)  # a normal exit removes its own segment
    assert not theirs & _segments()
