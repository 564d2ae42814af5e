"""The interface the nodes, the runner and the recordings share: modes, nodes, topics, QoS.

Pure data, no rclpy: the nodes build their ``QoSProfile`` objects from these specs
(:func:`vibrogyro_ros.nodes.common.qos_profile`), the recorder writes the same specs as the
``offered_qos_profiles`` of its channels, and the offline tools look types up here. This
module is the bottom layer of the package: everything may import it, it imports nothing of
the project.
"""

from __future__ import annotations

from dataclasses import dataclass

#: Operating modes (sim_node's and estimator_node's ``mode`` parameter).
MODES = ("rate", "angle", "forced", "identify", "ftr", "whole_angle")
#: The closed-loop modes: the controller runs in sim_node, the Imu comes from its loop states.
CLOSED_LOOP_MODES = ("ftr", "whole_angle")

#: Columns of a ``mass_state_batch`` row: time (s), position (m), velocity (m/s) and the
#: drive force per unit mass (m/s^2) in the case frame.
BATCH_FIELDS = ("t", "x", "y", "vx", "vy", "fx", "fy")
#: Label of the batch's second dimension (``MultiArrayDimension.label``).
BATCH_LABEL = ",".join(BATCH_FIELDS)
#: Label of the batch's first dimension.
BATCH_ROWS_LABEL = "samples"


@dataclass(frozen=True, kw_only=True)
class QosSpec:
    """The QoS a publisher offers, in rosbag2's terms (as recorded in MCAP metadata).

    Durations are ``(sec, nsec)``; ``(0, 0)`` is the rmw "default/unspecified" value.
    """

    history: str = "keep_last"
    depth: int = 10
    reliability: str = "reliable"
    durability: str = "volatile"
    deadline: tuple[int, int] = (0, 0)
    lifespan: tuple[int, int] = (0, 0)
    liveliness: str = "automatic"
    liveliness_lease_duration: tuple[int, int] = (0, 0)
    avoid_ros_namespace_conventions: bool = False

    def __post_init__(self) -> None:
        allowed = {
            "history": ("keep_last", "keep_all", "system_default", "unknown"),
            "reliability": ("reliable", "best_effort", "system_default", "unknown"),
            "durability": ("volatile", "transient_local", "system_default", "unknown"),
            "liveliness": ("automatic", "manual_by_topic", "system_default", "unknown"),
        }
        for name, values in allowed.items():
            if getattr(self, name) not in values:
                raise ValueError(f"{name}: must be one of {values}, got {getattr(self, name)!r}")
        if self.depth < 0:
            raise ValueError(f"depth: must be >= 0, got {self.depth!r}")


#: Full-rate streams: every sample must arrive, so the publisher blocks rather than drops
#: when a reader lags (depth: rclpy's default, which KEEP_ALL does not bound).
STREAM = QosSpec(history="keep_all", depth=10)
#: Decimated outputs: a reader that keeps up loses nothing, a slow one (a viewer) never
#: stalls the pipeline.
OUTPUT = QosSpec(depth=10000)
#: Results that late joiners must still get.
LATCHED = QosSpec(depth=10, durability="transient_local")
#: A status of which only the latest matters, latched for a late reader.
STATUS = QosSpec(depth=1, durability="transient_local")
#: Back-pressure from a recorder: the most messages of one topic sim_node lets be
#: published and not yet written by a recorder that reports its progress (its
#: ``count:<topic>`` keys on ``recorder_status``). Half of :data:`OUTPUT`'s depth, so that
#: neither the publisher's history nor the recorder's queue can evict an unwritten message.
RECORDER_BACKLOG = OUTPUT.depth // 2
#: ``/clock`` as sim_node publishes it: deep enough for the ticks of the batches a stalled
#: recorder may owe (a KEEP_LAST writer drops unacknowledged samples beyond its depth).
CLOCK = QosSpec(depth=100)
#: How the nodes that follow ``/clock`` subscribe to it (as rclpy's own time source does).
CLOCK_FOLLOWER = QosSpec(depth=10, reliability="best_effort")


@dataclass(frozen=True, kw_only=True)
class Topic:
    """A topic of the contract: its relative name, message type and offered QoS."""

    name: str
    type_name: str
    qos: QosSpec


ANGULAR_RATE_PROFILE = Topic(
    name="angular_rate_profile", type_name="geometry_msgs/msg/Vector3Stamped", qos=STREAM
)
MASS_STATE = Topic(name="mass_state", type_name="sensor_msgs/msg/JointState", qos=OUTPUT)
MASS_STATE_BATCH = Topic(
    name="mass_state_batch", type_name="std_msgs/msg/Float64MultiArray", qos=STREAM
)
IMU_TRUTH = Topic(name="imu_truth", type_name="sensor_msgs/msg/Imu", qos=OUTPUT)
IMU = Topic(name="imu", type_name="sensor_msgs/msg/Imu", qos=OUTPUT)
IDENTIFICATION = Topic(
    name="identification", type_name="diagnostic_msgs/msg/DiagnosticArray", qos=LATCHED
)
#: The identification's solution alone, the latest kept (a late reader gets it first).
IDENTIFICATION_SOLUTION = Topic(
    name="identification_solution", type_name="diagnostic_msgs/msg/DiagnosticArray", qos=STATUS
)
CLOCK_TOPIC = Topic(name="/clock", type_name="rosgraph_msgs/msg/Clock", qos=CLOCK)
ESTIMATOR_STATUS = Topic(
    name="estimator_status", type_name="diagnostic_msgs/msg/DiagnosticArray", qos=LATCHED
)
#: The controller's loop states, one row per control update (closed-loop modes); layout:
#: :data:`vibrogyro_ros.core.closed_loop_sim.LOOP_FIELDS`.
LOOP_STATE = Topic(name="loop_state", type_name="std_msgs/msg/Float64MultiArray", qos=STREAM)
RECORDER_STATUS = Topic(
    name="recorder_status", type_name="diagnostic_msgs/msg/DiagnosticArray", qos=STATUS
)
#: sim_node's counts: simulation time, samples, knots accepted and refused per reason.
SIM_STATUS = Topic(name="sim_status", type_name="diagnostic_msgs/msg/DiagnosticArray", qos=STATUS)

#: The topics a recording holds by default, in this order.
RECORDED: tuple[Topic, ...] = (
    ANGULAR_RATE_PROFILE,
    MASS_STATE,
    MASS_STATE_BATCH,
    IMU_TRUTH,
    IMU,
    IDENTIFICATION,
    CLOCK_TOPIC,
    LOOP_STATE,
)
#: Every topic of the contract by name.
TOPICS: dict[str, Topic] = {
    t.name: t
    for t in (*RECORDED, ESTIMATOR_STATUS, RECORDER_STATUS, SIM_STATUS, IDENTIFICATION_SOLUTION)
}
#: Names of :data:`RECORDED` (the recorder's default ``topics``).
RECORD_TOPICS: tuple[str, ...] = tuple(t.name for t in RECORDED)
#: What a live view (``vibrogyro run --live``) serves: the recorded topics but the full-rate
#: batches, which no viewer plots (about 18 kB per sample block, one per block), and the
#: estimator's status.
LIVE_TOPICS: tuple[str, ...] = (
    *(t.name for t in RECORDED if t is not MASS_STATE_BATCH),
    ESTIMATOR_STATUS.name,
)
#: The one address a live view listens on: it is for this machine, as DDS is.
LIVE_HOST = "127.0.0.1"


def live_url(port: int) -> str:
    """Where a Foxglove app connects to the live view on ``port``."""
    return f"ws://{LIVE_HOST}:{port}"


#: What estimator_node publishes: replay recomputes these from the recorded batches.
ESTIMATOR_OUTPUTS: tuple[Topic, ...] = (IMU, IDENTIFICATION, ESTIMATOR_STATUS)


def contract_topic(topic: str) -> Topic | None:
    """The contract topic of ``topic``, also when namespaced (``/gyro/imu``), else ``None``."""
    if topic in TOPICS:
        return TOPICS[topic]
    if topic.endswith("/clock"):
        return CLOCK_TOPIC
    return TOPICS.get(topic.rsplit("/", 1)[-1])


@dataclass(frozen=True, kw_only=True)
class NodeSpec:
    """One node of a mode: executable (= module under ``vibrogyro_ros.nodes``) and name."""

    executable: str
    name: str

    @property
    def module(self) -> str:
        """Python module run by ``python -m`` in the standalone runner."""
        return f"vibrogyro_ros.nodes.{self.executable}"


PROFILE_NODE = NodeSpec(executable="profile_node", name="profile_node")
SIM_NODE = NodeSpec(executable="sim_node", name="sim_node")
ESTIMATOR_NODE = NodeSpec(executable="estimator_node", name="estimator_node")
RECORDER_NODE = NodeSpec(executable="recorder_node", name="recorder_node")
LIVE_BRIDGE = NodeSpec(executable="live_bridge", name="live_bridge")

#: Nodes per mode, in start order (consumers first, the rate source last). identify has no
#: profile: the base is at rest during the identification forcing (27)/(28).
MODE_NODES: dict[str, tuple[NodeSpec, ...]] = {
    "rate": (ESTIMATOR_NODE, SIM_NODE, PROFILE_NODE),
    "angle": (ESTIMATOR_NODE, SIM_NODE, PROFILE_NODE),
    "forced": (ESTIMATOR_NODE, SIM_NODE, PROFILE_NODE),
    "identify": (ESTIMATOR_NODE, SIM_NODE),
    "ftr": (ESTIMATOR_NODE, SIM_NODE, PROFILE_NODE),
    "whole_angle": (ESTIMATOR_NODE, SIM_NODE, PROFILE_NODE),
}


def check_mode(mode: object) -> str:
    """Return ``mode`` if it is one of :data:`MODES`, else raise ``ValueError`` naming it."""
    if mode not in MODES:
        raise ValueError(f"mode: must be one of {', '.join(MODES)}, got {mode!r}")
    return str(mode)


def params_file_name(mode: str) -> str:
    """File name of a mode's parameter file under the package's ``config`` directory."""
    return f"{check_mode(mode)}.yaml"
