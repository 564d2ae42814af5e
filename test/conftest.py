"""Session-wide test set-up: DDS confined to loopback and a fresh ROS domain per session.

Set before any rclpy Context exists, so both in-process nodes and the node processes that
end-to-end tests start inherit it.
"""

from __future__ import annotations

import os
import random
import sys
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest

ROOT = Path(__file__).resolve().parents[1]
PROFILE = ROOT / "vibrogyro_ros" / "config" / "fastdds_localhost.xml"

os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "SYSTEM_DEFAULT"  # the profile alone
os.environ["FASTDDS_DEFAULT_PROFILES_FILE"] = str(PROFILE)
# A fresh domain each session: parallel sessions on one machine must not cross-talk.
# VIBROGYRO_TEST_DOMAIN pins it, for parallel work trees that each take their own id.
os.environ["ROS_DOMAIN_ID"] = os.environ.get(
    "VIBROGYRO_TEST_DOMAIN", str(random.SystemRandom().randint(1, 100))
)
os.environ.setdefault("AMENT_PREFIX_PATH", sys.prefix)


@pytest.fixture
def ctx() -> Iterator[Any]:
    """An rclpy Context of the test's own, initialised and shut down around it."""
    import rclpy
    from rclpy.context import Context

    c = Context()
    rclpy.init(context=c, args=[])
    yield c
    c.try_shutdown()


def pytest_sessionfinish() -> None:
    """Free the shared memory of the nodes fault tests killed (32 MiB each)."""
    from vibrogyro_ros.runner.shm import remove_dead_segments

    remove_dead_segments()


# Property tests draw a fixed, reproducible sequence of examples: a CI run must not pass or
# fail by the luck of the draw (run with --hypothesis-profile=explore to search afresh).
from hypothesis import settings  # noqa: E402

settings.register_profile("deterministic", derandomize=True, deadline=None, print_blob=True)
settings.register_profile("explore", deadline=None, print_blob=True)
settings.load_profile(os.environ.get("HYPOTHESIS_PROFILE", "deterministic"))
