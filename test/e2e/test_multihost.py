"""Nodes on two hosts, joined by a link that loses 2 % of the frames and delays them 20 ms.

sim_node and profile_node run in one network namespace; estimator_node, recorder_node and
the runner in another; DDS uses the LAN profile (:mod:`vibrogyro_ros.bench.link`).

The same run on loopback is the reference: reliable DDS must repair every loss, so the two
recordings hold the same messages byte for byte (every sample, every estimate). ``/clock``
is the exception by design: the recorder reads it best effort, as clock followers do, so a
lost ``/clock`` frame stays lost; what arrives is the loopback's. Only addresses inside the
namespaces the test makes are used; they are deleted afterwards, also when it fails.
"""

from __future__ import annotations

import subprocess
from collections.abc import Iterator
from pathlib import Path

import pytest
from rosbags.typesys import Stores, get_typestore

from vibrogyro_ros.bench.link import (
    INTERFACE,
    PREFIX,
    TwoHosts,
    can_make_namespaces,
    recorded,
    run_one,
)
from vibrogyro_ros.runner.lan import write_lan_profile

pytestmark = [pytest.mark.e2e, pytest.mark.slow, pytest.mark.timeout(300)]

DURATION = 2.0  # simulated s: 21 sample blocks, 200 Imu


def _namespaces(tag: str) -> list[str]:
    out = subprocess.run(["ip", "netns", "list"], capture_output=True, text=True, check=False)
    return [ln.split()[0] for ln in out.stdout.splitlines() if ln.startswith(PREFIX) and tag in ln]


@pytest.fixture
def hosts() -> Iterator[TwoHosts]:
    why = can_make_namespaces()
    if why is not None:
        pytest.skip(why)
    h = TwoHosts(loss=0.02, delay=0.02, seed=1)
    try:
        h.__enter__()
    except RuntimeError as exc:
        if "Operation not permitted" in str(exc):
            pytest.skip(f"cannot create network namespaces here: {exc}")
        raise
    try:
        yield h
    finally:
        h.close()
        assert _namespaces(h.tag) == []


def test_two_hosts_over_a_lossy_link_record_what_loopback_records(
    hosts: TwoHosts, tmp_path: Path
) -> None:
    profile = write_lan_profile(INTERFACE, tmp_path / "fastdds_lan.xml")
    link = run_one(
        mode="rate", duration=DURATION, out=tmp_path / "link.mcap", hosts=hosts, profile=profile
    )
    local = run_one(mode="rate", duration=DURATION, out=tmp_path / "loopback.mcap")
    hosts.close()
    # the link was lossy: the wire dropped about 2 % of the frames it carried
    counts = hosts.wire_counts
    assert counts["frames"] > 500 and 0 < counts["dropped"] < 0.05 * counts["frames"], counts

    for s in (link, local):
        assert s["samples"] == s["samples_expected"] == round(DURATION / s["dt"]) + 1
        assert s["dropped_batches"] == 0 and s["missing_samples"] == 0
        assert s["imu_messages"] == s["matched"] > 0
    a, b = recorded(tmp_path / "loopback.mcap"), recorded(tmp_path / "link.mcap")
    assert set(a) == set(b)
    for topic in sorted(set(a) - {"/clock"}):
        assert b[topic] == a[topic], topic  # estimates, samples and truth: byte for byte
    assert set(b["/clock"]) <= set(a["/clock"]) and len(b["/clock"]) >= 0.8 * len(a["/clock"])

    # the recording across the link is complete: every sample of the run is in its blocks
    store = get_typestore(Stores.ROS2_KILTED)
    rows = [
        store.deserialize_cdr(raw, "std_msgs/msg/Float64MultiArray").layout.dim[0].size
        for _, raw in b["/mass_state_batch"]
    ]
    assert sum(rows) == link["samples"]
