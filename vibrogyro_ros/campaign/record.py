"""The full record of a chosen campaign run as MCAP, with the project's recording writer.

A run is a pure function of the spec and its index, so a chosen run (``keep.mcap``, or
``vibrogyro sweep --mcap`` after looking at the report) is run again here, in this process,
through the same job (:func:`vibrogyro_ros.campaign.job.run_whole`), and what the nodes
would have published is written as ``vibrogyro run --out`` records it: ``mass_state_batch``,
``mass_state`` and ``imu_truth`` at the decimated samples, ``imu`` and ``identification``
by estimator_node's own mapping, and the run's configuration in the ``vibrogyro`` metadata
record, so ``vibrogyro analyze`` and Foxglove open it like any recording. The row the
rerun gives is returned: it is the campaign's row of that run (tested).

Messages are serialized with rclpy (imported here only: the campaign's workers never need it).
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

from vibrogyro_ros import batch_codec
from vibrogyro_ros import contract as ct
from vibrogyro_ros.campaign import job
from vibrogyro_ros.campaign.plan import InvalidRun, Planner
from vibrogyro_ros.core.estimator_stream import EstimatorStep
from vibrogyro_ros.core.sim_stream import SimBlock, output_indices
from vibrogyro_ros.mcap_io import cdr
from vibrogyro_ros.mcap_io.writer import RecordingWriter

#: What a campaign record holds, as recorder_node names them.
TOPICS = (ct.MASS_STATE_BATCH, ct.MASS_STATE, ct.IMU_TRUTH, ct.IMU, ct.IDENTIFICATION)


def record_run(planner: Planner, index: int, path: str | os.PathLike[str]) -> dict[str, Any]:
    """Run ``index`` of the planner's spec again and write its record to ``path``; its row."""
    from rclpy.serialization import serialize_message

    from vibrogyro_ros import conversions as cv
    from vibrogyro_ros.nodes.estimator_node import estimator_outputs

    setup = planner.setup(index)
    if isinstance(setup, InvalidRun):
        raise ValueError(f"keep.mcap: run {index} has invalid parameters: {setup.error}")
    Path(path).parent.mkdir(parents=True, exist_ok=True)
    writer = RecordingWriter(path, config=planner.run_config(index), atomic=True)
    names = {t.name: "/" + t.name for t in TOPICS}
    for t in TOPICS:
        writer.add_channel(names[t.name], t.type_name, qos=t.qos)

    def put(topic: str, msg: Any, stamp: int | None = None) -> None:
        type_name = writer.channel_type(names[topic])
        raw = cdr.zero_padding(bytes(serialize_message(msg)), type_name)
        writer.write(names[topic], raw, log_time=stamp)

    def observe(blk: SimBlock, step: EstimatorStep, st: job.RunState) -> None:
        # sim_node's publications of the block, then estimator_node's of its step
        writer.write(names["mass_state_batch"], batch_codec.encode(blk.t, blk.state, blk.force))
        k0 = st.sim.samples - blk.t.size
        for i in output_indices(k0=k0, n=blk.t.size, decimation=setup.decimation):
            t = float(blk.t[i])
            put(
                "mass_state",
                cv.joint_state_msg(t, blk.state[i], blk.force[i], frame_id=setup.frame_id),
            )
            put(
                "imu_truth",
                cv.imu_truth_msg(
                    t=t, omega=blk.omega[i], phi=float(blk.phi[i]), frame_id=setup.frame_id
                ),
            )
        for topic, msg, stamp in estimator_outputs(
            step,
            frame_id=setup.estimator_frame_id,
            hardware_id=ct.ESTIMATOR_NODE.name,
            last_t=st.est.last_t,
        ):
            put(topic, msg, stamp)

    try:
        row = job.run_whole(setup, observe)
        writer.close()
    except BaseException:
        writer.abort()
        raise
    return row


def keep_records(planner: Planner, out: str | os.PathLike[str], runs: list[int]) -> list[str]:
    """Write the records of ``runs`` not yet written into ``out/mcap``; their paths."""
    from vibrogyro_ros.campaign.results import mcap_path

    written = []
    for i in sorted(set(runs)):
        if not 0 <= i < planner.spec.runs:
            raise ValueError(f"mcap: run {i} is not in 0 .. {planner.spec.runs - 1}")
        p = mcap_path(out, i)
        if not p.exists():
            record_run(planner, i, p)
        written.append(str(p))
    return written
