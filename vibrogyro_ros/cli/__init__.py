"""The ``vibrogyro`` command line: one module per sub-command, dispatched by :mod:`.main`."""

from __future__ import annotations
