"""The batched interval loop compiled with numba: the same math as ``batch`` + ``Controller``.

With one update per period the closed loop's cost is the count of Python-level operations
per update (:mod:`~vibrogyro_ros.core.control.batch`: 10–13 µs an update in numpy, more than
the 3 M samples/s target's budget of 10.7). When numba is installed (an optional
dependency) the same loop, interval solve, demodulated amplitudes, the loops' update and
new forces, and the interval's samples (with a ``MeasuredController``'s pick-off errors
demodulated into the amplitudes), runs as one compiled function
(:mod:`~vibrogyro_ros.core.control.compiled_loop`) over the controller's state packed into a
float array (its ``pack`` and ``unpack``): ~1.3 µs an update. Without
numba, with ``VIBROGYRO_NUMBA=0`` in the environment, or :data:`ENABLED` False, the caller
keeps the numpy path.

It is the second implementation of the controller's math (:mod:`loops`, :mod:`drive_loop`,
:mod:`rebalance`, :mod:`whole_angle`, :class:`Controller`): each compiled function names
the method it mirrors, operation for operation, and ``test/core/control/test_kernel.py``
holds the two paths together to 1e-12 of each quantity's scale, in each mode, with thermal
noise and with saturated loops. :func:`~vibrogyro_ros.core.control.whole_angle.pattern` is
compiled from its one source.

The compiled code is cached on disk (numba's ``cache=True``, beside the module or in the
user's cache directory): the JIT's cost (~7–14 s on a loaded 2-core machine) is paid once
per installation, later processes load it in well under a second.
"""

from __future__ import annotations

import functools
import importlib
import os
from types import ModuleType

#: Whether the compiled loop is used when numba is there (tests switch it off to compare).
ENABLED = os.environ.get("VIBROGYRO_NUMBA", "1") != "0"


@functools.cache
def compiled() -> ModuleType | None:
    """:mod:`~vibrogyro_ros.core.control.compiled_loop`, or None without numba (cached).

    Its functions compile on first call (or load from numba's cache).
    """
    try:
        return importlib.import_module("vibrogyro_ros.core.control.compiled_loop")
    except ImportError:
        return None


def available() -> bool:
    """Whether the compiled loop is used: numba is there and :data:`ENABLED`."""
    return ENABLED and compiled() is not None
