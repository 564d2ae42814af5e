"""Faults of files, outputs, the middleware and the runner (issue 18, findings 6-11).

Each test reproduces one finding against the real thing (commands in fresh interpreters,
nodes in their own processes over DDS, real file systems mounted for the test) and fails on
the code before the fix:

6. a FIFO or ``/dev/zero`` as a file input: one line and exit 2 at once, a refused
   parameter in profile_node (it hung, or filled the memory);
7. a failed publish (a stopped reader filled a reliable writer's history) is counted and the
   node goes on, losing no knot (profile_node died of ``RCLError``);
8. a full disk: one line naming the file and the cause, the recording recoverable; an
   unwritable ``--out``: one line, exit 2, before any node starts (tracebacks);
9. the runner's monitor keeps flat memory over a long run (it kept every message);
10. every socket of every process of a run is on 127.0.0.1 (rmw's LOCALHOST transport bound
    0.0.0.0 and the external interface);
11. the security posture is documented, and what the docs say about SROS2 matches the
    installed middleware.
"""

from __future__ import annotations

import itertools
import os
import re
import signal
import subprocess
import sys
import threading
import time
import tracemalloc
from collections.abc import Iterator
from pathlib import Path

import pytest

from vibrogyro_ros import contract as ct

ROOT = Path(__file__).resolve().parents[2]
DATA = ROOT / "test" / "data"

pytestmark = pytest.mark.timeout(300)


def _cli(*args: str, timeout: float = 60.0) -> tuple[subprocess.CompletedProcess[str], float]:
    """``vibrogyro ARGS`` in a fresh interpreter: the result and its wall time (s)."""
    t0 = time.monotonic()
    proc = subprocess.run(
        [sys.executable, "-m", "vibrogyro_ros.cli.main", *args],
        capture_output=True,
        text=True,
        timeout=timeout,
        check=False,
    )
    return proc, time.monotonic() - t0


def _one_line(proc: subprocess.CompletedProcess[str], code: int, pattern: str) -> str:
    """Exit ``code``, exactly one line on stderr matching ``pattern``, no traceback."""
    assert proc.returncode == code, proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in proc.stderr, proc.stderr
    assert re.search(pattern, lines[0]), lines[0]
    return lines[0]


@pytest.fixture
def fifo(tmp_path: Path) -> Path:
    p = tmp_path / "pipe"
    os.mkfifo(p)
    return p


# -- 6. file inputs ----------------------------------------------------------------------


def test_validator_refuses_what_is_not_a_regular_file_under_its_cap(
    tmp_path: Path, fifo: Path
) -> None:
    from vibrogyro_ros.core.files import FileInputError, check_input, read_input

    big = tmp_path / "big.csv"
    with big.open("wb") as f:
        f.truncate(2048)  # sparse: the size is what counts
    ok = tmp_path / "ok.csv"
    ok.write_text("0, 1\n")
    cases = {
        fifo: "is a FIFO",
        Path("/dev/zero"): "is a character device",
        tmp_path: "is a directory",
        tmp_path / "none": "no such file",
        big: "2048 bytes, more than the 1024 bytes",
    }
    results: dict[Path, str] = {}

    def check_all() -> None:
        for path in cases:
            try:
                check_input(path, what="table_file", cap=1024)
                results[path] = "accepted"
            except FileInputError as exc:
                results[path] = str(exc)

    # in a thread: the old code blocked in open() on the FIFO for ever
    t0 = time.monotonic()
    worker = threading.Thread(target=check_all, daemon=True)
    worker.start()
    worker.join(timeout=5.0)
    assert not worker.is_alive(), "a check blocked"
    assert time.monotonic() - t0 < 1.0
    for path, reason in cases.items():
        assert results[path].startswith(f"table_file: {path}: "), results[path]
        assert reason in results[path], results[path]
    assert read_input(ok, what="table_file", cap=1024) == b"0, 1\n"


@pytest.mark.parametrize(
    "argv",
    [
        ("analyze", "{f}"),
        ("replay", "{f}", "--out", "{out}"),
        ("mcap", "info", "{f}"),
        ("mcap", "recover", "{f}", "{out}"),
        ("replay", str(DATA / "rate.mcap"), "--out", "{out}", "--params-file", "{f}"),
        ("run", "--params-file", "{f}"),
    ],
    ids=["analyze", "replay", "mcap-info", "mcap-recover", "replay-params", "run-params"],
)
def test_commands_refuse_a_fifo_at_once(argv: tuple[str, ...], fifo: Path, tmp_path: Path) -> None:
    args = [a.format(f=fifo, out=tmp_path / "out.mcap") for a in argv]
    proc, wall = _cli(*args, timeout=30.0)  # the old code hung here
    _one_line(proc, 2, rf"{re.escape(str(fifo))}: is a FIFO, not a regular file")
    assert not (tmp_path / "out.mcap").exists()
    # an interpreter's start-up and imports included; the check itself takes microseconds
    assert wall < 15.0


@pytest.mark.parametrize("argv", [("analyze", "/dev/zero"), ("run", "--params-file", "/dev/zero")])
def test_commands_refuse_a_device(argv: tuple[str, ...]) -> None:
    proc, _ = _cli(*argv, timeout=30.0)
    _one_line(proc, 2, r"/dev/zero: is a character device, not a regular file")


def test_profile_node_refuses_a_fifo_or_device_table_and_keeps_answering(fifo: Path) -> None:
    import rclpy
    from rclpy.context import Context
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.parameter import Parameter
    from rclpy.parameter_client import AsyncParameterClient

    from vibrogyro_ros.nodes.profile_node import ProfileNode

    ctx = Context()
    rclpy.init(context=ctx, args=[])
    unblocked = threading.Event()

    def unblock() -> None:
        # the old node blocked in open() on the FIFO inside the parameter callback: a writer
        # that opens and closes it ends that (with an empty table), so the test can fail
        if not unblocked.wait(timeout=10.0):
            with open(fifo, "wb"):
                pass

    try:
        node = ProfileNode(context=ctx)
        client_node = rclpy.create_node("fault_param_client", context=ctx)
        client = AsyncParameterClient(client_node, "profile_node")
        ex = SingleThreadedExecutor(context=ctx)
        ex.add_node(node)
        ex.add_node(client_node)
        deadline = time.monotonic() + 30.0
        while not client.services_are_ready():
            assert time.monotonic() < deadline, "parameter services not discovered"
            ex.spin_once(timeout_sec=0.05)
        threading.Thread(target=unblock, daemon=True).start()
        for path, reason in ((fifo, "is a FIFO"), (Path("/dev/zero"), "is a character device")):
            t0 = time.monotonic()
            future = client.set_parameters_atomically(
                [Parameter("profile", value="table"), Parameter("table_file", value=str(path))]
            )
            while not future.done():
                assert time.monotonic() - t0 < 20.0, "no reply from the parameter service"
                ex.spin_once(timeout_sec=0.05)
            unblocked.set()
            elapsed = time.monotonic() - t0
            result = future.result().result
            assert not result.successful
            text = result.reason
            assert f"table_file: {path}: {reason}" in text, text
            assert elapsed < 5.0  # a reply at once, not after the FIFO was unblocked
        # still answering, and still on its old profile
        assert node.get_parameter("profile").value != "table"
    finally:
        unblocked.set()
        ctx.try_shutdown()


def test_profile_node_with_a_device_table_exits_2_at_start(tmp_path: Path) -> None:
    import resource

    def limit() -> None:
        # the old node read /dev/zero until the memory ran out: cap it at 2 GiB
        resource.setrlimit(resource.RLIMIT_AS, (2 << 30, 2 << 30))

    proc = subprocess.run(
        [
            sys.executable,
            "-m",
            "vibrogyro_ros.nodes.profile_node",
            "--ros-args",
            "-p",
            "profile:=table",
            "-p",
            "table_file:=/dev/zero",
        ],
        capture_output=True,
        text=True,
        timeout=60,
        check=False,
        preexec_fn=limit,
    )
    _one_line(proc, 2, r": error: table_file: /dev/zero: is a character device, not a regular")


# -- 7. a failed publish -----------------------------------------------------------------

_STOPPED_READER = """
import rclpy
from geometry_msgs.msg import Vector3Stamped
from vibrogyro_ros import contract as ct
from vibrogyro_ros.nodes.common import qos_profile
rclpy.init()
n = rclpy.create_node("fault_stopped_reader")
n.create_subscription(Vector3Stamped, ct.ANGULAR_RATE_PROFILE.name, lambda m: None,
                      qos_profile(ct.ANGULAR_RATE_PROFILE.qos))
print("ready", flush=True)
try:
    rclpy.spin(n)
except BaseException:
    pass
"""


def test_a_failed_publish_is_counted_and_profile_node_goes_on(tmp_path: Path) -> None:
    import rclpy
    from geometry_msgs.msg import Vector3Stamped
    from rclpy.context import Context
    from rclpy.executors import SingleThreadedExecutor
    from rosgraph_msgs.msg import Clock

    from vibrogyro_ros import conversions as cv
    from vibrogyro_ros.nodes.common import qos_profile

    spacing = 1e-3
    reader = subprocess.Popen(
        [sys.executable, "-c", _STOPPED_READER], stdout=subprocess.PIPE, text=True
    )
    log = tmp_path / "profile_node.log"
    profile = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "vibrogyro_ros.nodes.profile_node",
            "--ros-args",
            "-p",
            f"knot_spacing:={spacing}",
            "-p",
            "lookahead:=1.0",
            "-p",
            "wait_for_subscribers:=2",
        ],
        stdout=log.open("wb"),
        stderr=subprocess.STDOUT,
    )
    ctx = Context()
    rclpy.init(context=ctx, args=[])
    stamps: list[float] = []
    try:
        assert reader.stdout is not None and reader.stdout.readline().strip() == "ready"
        node = rclpy.create_node("fault_clock_driver", context=ctx)
        clock = node.create_publisher(Clock, ct.CLOCK_TOPIC.name, qos_profile(ct.CLOCK_TOPIC.qos))
        node.create_subscription(
            Vector3Stamped,
            ct.ANGULAR_RATE_PROFILE.name,
            lambda m: stamps.append(cv.stamp_seconds(m.header.stamp)),
            qos_profile(ct.ANGULAR_RATE_PROFILE.qos),
        )
        ex = SingleThreadedExecutor(context=ctx)
        ex.add_node(node)

        def spin(pred: object, timeout: float, what: str) -> None:
            deadline = time.monotonic() + timeout
            while not pred():  # type: ignore[operator]
                assert profile.poll() is None, log.read_text()
                assert time.monotonic() < deadline, what
                ex.spin_once(timeout_sec=0.05)

        # the first lookahead's knots reach both readers: then the other one stops
        spin(lambda: len(stamps) >= 1000 and clock.get_subscription_count() >= 1, 60, "knots")
        os.kill(reader.pid, signal.SIGSTOP)
        t = 0.0
        deadline = time.monotonic() + 60.0
        while "publish failed" not in log.read_text(errors="replace"):
            assert time.monotonic() < deadline, "no publish failed (reader not stopped?)"
            t += 5.0  # each tick asks for 5000 more knots: the stopped reader's history fills
            clock.publish(cv.clock_msg(t))
            t1 = time.monotonic()
            while time.monotonic() - t1 < 0.5:
                ex.spin_once(timeout_sec=0.05)
            assert profile.poll() is None, log.read_text()  # the old node died here
        held = len(stamps)
        os.kill(reader.pid, signal.SIGCONT)
        # the reader is back: every knot up to the last clock's horizon arrives, in order
        want = round((t + 1.0) / spacing) + 1
        spin(lambda: len(stamps) >= want, 120, f"{want} knots (got {len(stamps)})")
        assert profile.poll() is None
        assert len(stamps) > held
        gaps = [b - a for a, b in itertools.pairwise(stamps)]
        assert all(abs(g - spacing) < 1e-9 for g in gaps), "knots lost or reordered"
        text = log.read_text(errors="replace")
        assert "Traceback" not in text and "RCLError" not in text
        assert re.search(r"/angular_rate_profile: publish failed \(\d+ so far\)", text), text
    finally:
        for p in (profile, reader):
            if p.poll() is None:
                os.kill(p.pid, signal.SIGCONT)
                p.send_signal(signal.SIGINT)
            try:
                p.wait(timeout=15)
            except subprocess.TimeoutExpired:
                p.kill()
                p.wait()
        ctx.try_shutdown()


# -- 8. output faults --------------------------------------------------------------------


@pytest.fixture
def mount_tmpfs(tmp_path: Path) -> Iterator[Path]:
    """A 1 MB tmpfs at a fresh directory, unmounted afterwards (root only)."""
    if os.geteuid() != 0:
        pytest.skip("mounting a small file system needs root")
    mnt = tmp_path / "small"
    mnt.mkdir()
    done = subprocess.run(
        ["mount", "-t", "tmpfs", "-o", "size=1m", "tmpfs", str(mnt)],
        capture_output=True,
        text=True,
        check=False,
    )
    if done.returncode != 0:
        pytest.skip(f"cannot mount a tmpfs here: {done.stderr.strip()}")
    try:
        yield mnt
    finally:
        if subprocess.run(["umount", str(mnt)], check=False).returncode != 0:
            subprocess.run(["umount", "-l", str(mnt)], check=False)


def test_a_full_disk_is_one_line_and_the_recording_is_recoverable(
    mount_tmpfs: Path, tmp_path: Path
) -> None:
    out = mount_tmpfs / "run.mcap"
    proc, _ = _cli("run", "--mode", "rate", "--duration", "20", "--out", str(out), timeout=240)
    line = _one_line(proc, 1, r"recorder_node exited \(3\)")
    assert f"writing {out}: No space left on device [ENOSPC]" in line
    assert "vibrogyro mcap recover" in line
    rec, _ = _cli("mcap", "recover", str(out), str(tmp_path / "recovered.mcap"))
    assert rec.returncode == 0, rec.stderr
    import json

    report = json.loads(rec.stdout)
    assert report["messages"] > 100 and report["chunks_read"] >= 1


def test_an_unwritable_out_is_refused_before_any_node_starts(
    mount_tmpfs: Path, tmp_path: Path
) -> None:
    ro = subprocess.run(["mount", "-o", "remount,ro", str(mount_tmpfs)], check=False)
    assert ro.returncode == 0
    before = set(Path(os.environ.get("TMPDIR", "/tmp")).glob("vibrogyro-rate-*"))
    for out, reason in (
        (mount_tmpfs / "run.mcap", "Read-only file system"),
        (tmp_path / "missing" / "run.mcap", "does not exist"),
    ):
        proc, wall = _cli("run", "--mode", "rate", "--duration", "1", "--out", str(out))
        line = _one_line(proc, 2, rf"^vibrogyro run: error: out: {re.escape(str(out))}: ")
        assert reason in line
        assert wall < 15.0
    # no run started: the runner makes its log directory before the first node
    assert set(Path(os.environ.get("TMPDIR", "/tmp")).glob("vibrogyro-rate-*")) == before


# -- 9. the runner's memory --------------------------------------------------------------


def test_the_monitor_keeps_flat_memory_over_a_long_run() -> None:
    from rosgraph_msgs.msg import Clock
    from sensor_msgs.msg import Imu

    from vibrogyro_ros import conversions as cv
    from vibrogyro_ros.runner.monitor import Monitor

    mon = Monitor()
    imu, truth, tick = Imu(), Imu(), Clock()
    imu.orientation.w = truth.orientation.w = 1.0

    def feed(k0: int, k1: int) -> None:
        for k in range(k0, k1):
            t = 1e-3 * k
            tick.clock = cv.time_msg(t)
            mon.on_clock(tick)
            truth.header.stamp = imu.header.stamp = cv.time_msg(t)
            truth.angular_velocity.z = 1.0
            imu.angular_velocity.z = 1.0 + 1e-9 * (k % 7)
            mon.on_truth(truth)
            mon.on_imu(imu)

    feed(0, 8192)  # past the first drains
    tracemalloc.start()
    try:
        feed(8192, 16384)
        first, _ = tracemalloc.get_traced_memory()
        feed(16384, 65536)  # six times more messages
        last, _ = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    # the old monitor kept ~0.4 kB per message triple: +20 MB here
    assert last - first < 512 * 1024, f"grew {(last - first) / 1e6:.2f} MB"
    assert mon.imu_count == mon.truth_count == mon.clock_count == 65536
    cmp = mon.comparison()
    assert cmp.totals.rate.n == 65536
    assert cmp.totals.rate.mx == pytest.approx(6e-9, rel=1e-6)


# -- 10. sockets on loopback -------------------------------------------------------------


def _children(pid: int) -> set[int]:
    out: set[int] = set()
    for task in Path(f"/proc/{pid}/task").glob("*"):
        try:
            out |= {int(c) for c in (task / "children").read_text().split()}
        except OSError:
            continue
    return out


def _inet_sockets(pid: int) -> list[tuple[str, str]]:
    """``(protocol, local address)`` of every IP socket the process holds."""
    inodes = set()
    for fd in Path(f"/proc/{pid}/fd").glob("*"):
        try:
            link = os.readlink(fd)
        except OSError:
            continue
        if link.startswith("socket:["):
            inodes.add(link[8:-1])
    out = []
    for proto in ("udp", "udp6", "tcp", "tcp6", "raw", "raw6"):
        try:
            rows = Path(f"/proc/{pid}/net/{proto}").read_text().splitlines()[1:]
        except OSError:
            continue
        for row in rows:
            cols = row.split()
            if cols[9] in inodes:
                out.append((proto, _address(cols[1])))
    return out


def _address(hex_addr: str) -> str:
    host, port = hex_addr.split(":")
    raw = bytes.fromhex(host)
    if len(raw) == 4:
        return f"{'.'.join(str(b) for b in raw[::-1])}:{int(port, 16)}"
    words = [raw[i : i + 4][::-1] for i in range(0, 16, 4)]
    return f"[{b''.join(words).hex()}]:{int(port, 16)}"


@pytest.mark.e2e
def test_every_socket_of_a_run_is_on_loopback() -> None:
    run = subprocess.Popen(
        [sys.executable, "-m", "vibrogyro_ros.cli.main", "run", "--mode", "rate"]
        + ["--duration", "6"],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    seen: dict[int, set[tuple[str, str]]] = {}
    try:
        while run.poll() is None:
            for pid in {run.pid} | _children(run.pid):
                seen.setdefault(pid, set()).update(_inet_sockets(pid))
            time.sleep(0.2)
        _, err = run.communicate()
    finally:
        if run.poll() is None:
            run.kill()
            run.wait()
    assert run.returncode == 0, err
    holders = [pid for pid, socks in seen.items() if socks]
    assert len(holders) >= 4, seen  # the runner and its three nodes
    loopback = ("127.", "[00000000000000000000000000000001]")
    off = {(pid, s) for pid, socks in seen.items() for s in socks if not s[1].startswith(loopback)}
    assert not off, f"sockets off loopback: {sorted(off)}"


# -- 11. the security posture ------------------------------------------------------------


def _rmw_library() -> Path | None:
    prefixes = [sys.prefix, *os.environ.get("AMENT_PREFIX_PATH", "").split(os.pathsep)]
    for prefix in filter(None, prefixes):
        lib = Path(prefix) / "lib" / "librmw_fastrtps_shared_cpp.so"
        if lib.exists():
            return lib
    return None


def test_the_security_posture_is_documented_as_the_middleware_is() -> None:
    doc = ROOT / "docs" / "security.md"
    assert doc.is_file(), "docs/security.md is missing"
    text = doc.read_text()
    for needed in (
        "ROS_DOMAIN_ID",
        "SYSTEM_DEFAULT",
        "fastdds_localhost.xml",
        "127.0.0.1",
        "ROS_SECURITY_ENABLE",
        "ROS_SECURITY_KEYSTORE",
        "enclave",
        "angular_rate_profile",
    ):
        assert needed in text, needed
    assert "docs/security.md" in (ROOT / "README.md").read_text()
    lib = _rmw_library()
    if lib is None:
        pytest.skip("librmw_fastrtps_shared_cpp.so not found: the SROS2 claim is not checked")
    # what the docs say about the PyPI build matches the library installed here
    without = b"doesn't have the security libraries" in lib.read_bytes()
    assert without == ("built without the DDS Security plugins" in text)
