"""Parameter values as their table type: what users type, read as the declared type."""

from __future__ import annotations

import array
from typing import Any

import pytest

from vibrogyro_ros.core.param_values import typed_value
from vibrogyro_ros.core.parameters import parameter

AMPLITUDE = parameter("profile_node", "amplitude")  # double
DECIMATION = parameter("sim_node", "decimation")  # integer
STEPS = parameter("profile_node", "step_values")  # double[], default ()
TOPICS = parameter("recorder_node", "topics")  # string[]
FRAME = parameter("sim_node", "frame_id")  # string
CLOCK = parameter("sim_node", "publish_clock")  # bool


@pytest.mark.parametrize(
    ("spec", "given", "expected"),
    [
        (AMPLITUDE, 1, 1.0),
        (AMPLITUDE, "5e6", 5e6),
        (AMPLITUDE, " 2.5 ", 2.5),
        (AMPLITUDE, None, 1.0),
        (DECIMATION, 32.0, 32),
        (DECIMATION, "16", 16),
        (STEPS, None, ()),
        (STEPS, [], ()),
        (STEPS, [1, 2], (1.0, 2.0)),
        (STEPS, array.array("d", [0.5]), (0.5,)),
        (TOPICS, ["imu"], ("imu",)),
        (FRAME, "base", "base"),
        (CLOCK, False, False),
    ],
)
def test_values_read_as_the_declared_type(spec: Any, given: Any, expected: Any) -> None:
    got = typed_value(spec, given)
    assert got == expected and type(got) is type(expected)


@pytest.mark.parametrize(
    ("spec", "given", "message"),
    [
        (AMPLITUDE, "fast", "amplitude: must be a number, got 'fast'"),
        (AMPLITUDE, True, "amplitude: must be a number, got True"),
        (DECIMATION, 2.5, "decimation: must be an integer, got 2.5"),
        (DECIMATION, True, "decimation: must be an integer, got True"),
        (STEPS, ["1", "2"], "step_values: must be a list of numbers, got ['1', '2']"),
        (STEPS, 3.0, "step_values: must be a list, got 3.0"),
        (TOPICS, [1], "topics: must be a list of strings, got [1]"),
        (FRAME, 5, "frame_id: must be a string, got 5"),
        (CLOCK, "yes", "publish_clock: must be true or false, got 'yes'"),
    ],
)
def test_other_types_are_refused_by_name(spec: Any, given: Any, message: str) -> None:
    with pytest.raises(ValueError) as err:
        typed_value(spec, given)
    assert str(err.value) == message
