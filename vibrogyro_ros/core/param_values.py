"""A parameter value as its table row's type: what users type, read as the declared type.

ROS 2 types a value by how it is written, not by the parameter it goes to: ``ros2 param set
/profile_node amplitude 1`` sends an integer, ``5e6`` a string (YAML 1.1 needs a dot in a
float), ``[]`` a bool array, ``[0, 0]`` an integer array, and ``step_values: []`` in a file
no value at all. The nodes
declare every parameter with its table type (:mod:`vibrogyro_ros.core.parameters`) and pass
what arrives through :func:`typed_value` first, so a double stays a double and the number a
user meant is taken. Values that are not of the type (a word for a number, a number for a
name) are refused here, by the parameter's name. Ranges are checked elsewhere
(:func:`vibrogyro_ros.core.params.check_ranges`).
"""

from __future__ import annotations

from typing import Any

from vibrogyro_ros.core.parameters import Parameter
from vibrogyro_ros.core.params import is_real


def _number(name: str, v: object) -> float:
    """A double from a real number or a numeric string (``'5e7'``, ``'1'``)."""
    if is_real(v):
        return float(v)  # type: ignore[arg-type]  # (is_real: int or float)
    if isinstance(v, str):
        try:
            return float(v.strip())
        except ValueError:
            pass
    raise ValueError(f"{name}: must be a number, got {v!r}")


def _integer(name: str, v: object) -> int:
    """An integer from an int, a float without fraction or a string of digits."""
    if isinstance(v, bool):
        raise ValueError(f"{name}: must be an integer, got {v!r}")
    if isinstance(v, int):
        return v
    if isinstance(v, float) and v.is_integer():
        return int(v)
    if isinstance(v, str):
        try:
            return int(v.strip())
        except ValueError:
            pass
    raise ValueError(f"{name}: must be an integer, got {v!r}")


def _bool(name: str, v: object) -> bool:
    if not isinstance(v, bool):
        raise ValueError(f"{name}: must be true or false, got {v!r}")
    return v


def _string(name: str, v: object) -> str:
    if not isinstance(v, str):
        raise ValueError(f"{name}: must be a string, got {v!r}")
    return v


#: The reader of each scalar table type (:attr:`Parameter.type_name`).
_SCALARS = {"bool": _bool, "integer": _integer, "double": _number, "string": _string}


def typed_value(spec: Parameter, value: Any) -> Any:
    """``value`` as ``spec``'s type: bool, int, float, str, or a tuple of floats or strings.

    ``None`` (a parameter file's empty array or ``null``: rcl gives no value for ``[]``) is
    the default. Raises ValueError naming the parameter for anything else of another type.
    """
    name, kind = spec.name, spec.type_name
    if value is None:
        return spec.default
    if kind in _SCALARS:
        return _SCALARS[kind](name, value)
    if hasattr(value, "tolist"):
        value = value.tolist()  # the parameter service hands arrays as array.array
    if not isinstance(value, list | tuple):
        raise ValueError(f"{name}: must be a list, got {value!r}")
    if kind == "double[]":
        # numbers only: a file's or the command line's array elements come typed
        if not all(is_real(v) for v in value):
            raise ValueError(f"{name}: must be a list of numbers, got {value!r}")
        return tuple(float(v) for v in value)
    if not all(isinstance(v, str) for v in value):
        raise ValueError(f"{name}: must be a list of strings, got {value!r}")
    return tuple(value)
