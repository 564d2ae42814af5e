"""MCAP recording in the rosbag2 layout, bounded streaming reading and recovery.

Modules: :mod:`~.errors` (the one-line :class:`~.errors.McapError` family and
:class:`~.errors.CdrError`), :mod:`~.schema` (ros2msg schema text, QoS metadata),
:mod:`~.topics` (the recorder's topic specs), :mod:`~.cdr` (rosbags decoding of the
messages the offline tools read), :mod:`~.writer` (:class:`~.writer.RecordingWriter`),
:mod:`~.reader` (:class:`~.reader.McapStream`: the ``mcap`` package's records under our
size limits), :mod:`~.recover`, :mod:`~.runconfig` (the run configuration stored in a
recording). The ``mass_state_batch`` codec is :mod:`vibrogyro_ros.batch_codec`; the replay,
which runs the estimator node's mapping, is :mod:`vibrogyro_ros.replay`; the benchmarks are
under :mod:`vibrogyro_ros.bench`. Nothing here imports the nodes, the analysis, the runner or
the command line.
"""

from __future__ import annotations
