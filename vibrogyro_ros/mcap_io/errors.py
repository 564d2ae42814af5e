"""The errors of the recording layer, each a one-line message the command line prints as is.

Like the ``mcap`` package's own ``exceptions.py``: a base class per concern and the few
subclasses a caller tells apart. Every message names the file (or the message) and the
byte offset of the problem and holds no newline.
"""

from __future__ import annotations


class McapError(ValueError):
    """The file is not a readable recording; the message says why in one line."""


class TruncatedError(McapError):
    """The file ends before its footer (interrupted recording)."""


class LimitError(McapError):
    """A record or a decompressed chunk is larger than :class:`~.reader.Limits` allow."""


class CdrError(ValueError):
    """A serialized message does not decode as the expected type."""
