"""YAML of a ROS 2 parameter file, with its scalars typed as ROS 2 types them.

The one reader of parameter files (``--params-file``, device presets, recorded run
configurations); :mod:`vibrogyro_ros.mcap_io.runconfig` looks nodes' parameters up in what
it returns.
"""

from __future__ import annotations

import re
from typing import Any

import yaml


class _ParamLoader(yaml.SafeLoader):  # type: ignore[misc]  # (PyYAML ships no types)
    """YAML as ROS 2 reads a parameter file.

    rcl's parser turns a scalar that ``strtod`` reads into a double, so ``mass: 1e-9`` is
    a number to sim_node; YAML 1.1's float needs a dot, and PyYAML read it as the string
    ``'1e-9'``. Exponent forms without a dot are floats here too.
    """


_ParamLoader.add_implicit_resolver(
    "tag:yaml.org,2002:float",
    re.compile(r"^[-+]?(?:[0-9][0-9_]*(?:\.[0-9_]*)?|\.[0-9_]+)[eE][-+]?[0-9]+$"),
    list("-+0123456789."),
)


def load_yaml(text: str) -> Any:
    """Parse parameter-file YAML the way ROS 2 types its scalars (:class:`_ParamLoader`)."""
    return yaml.load(text, Loader=_ParamLoader)
