"""The one check of every file the package reads: a regular file, under a size cap.

A FIFO blocks ``open()`` until a writer comes (a node stops answering its parameter
services, a command hangs); ``/dev/zero`` or ``/dev/urandom`` never end (a reader fills the
memory). Recordings, profile tables and parameter files are therefore opened here, without
blocking (``O_NONBLOCK``) and then checked on the open descriptor (``fstat``), so a path
swapped for something else between a check and the open cannot get through either.

Every error is a :class:`FileInputError` (a ValueError): one line that names the input and
the path, which a command prints with exit code 2 and a node returns as a refused parameter.
"""

from __future__ import annotations

import os
import stat
from pathlib import Path
from typing import BinaryIO

#: Largest recording read (bytes): far above any run's, below a file system's nonsense.
MAX_RECORDING_BYTES = 1 << 40
#: Largest Ωz(t) table (bytes): a CSV of about a million knots, parsed within a second.
MAX_TABLE_BYTES = 32 << 20
#: Largest ROS 2 parameter file (bytes): real ones are a few kB; YAML parsing is slow.
MAX_PARAMS_BYTES = 1 << 20

_KINDS = (
    (stat.S_ISDIR, "is a directory"),
    (stat.S_ISFIFO, "is a FIFO"),
    (stat.S_ISCHR, "is a character device"),
    (stat.S_ISBLK, "is a block device"),
    (stat.S_ISSOCK, "is a socket"),
)


class FileInputError(ValueError):
    """A file input is missing, unreadable, not a regular file or over its size cap."""


def _kind(mode: int) -> str:
    for test, name in _KINDS:
        if test(mode):
            return name
    return "is of an unknown kind"


def check_stat(st: os.stat_result, path: str | os.PathLike[str], *, what: str, cap: int) -> int:
    """The file's size if ``st`` is a regular file of at most ``cap`` bytes, else raise.

    Pure: it looks at the stat result only (the callers take it from the open descriptor).
    """
    if not stat.S_ISREG(st.st_mode):
        raise FileInputError(f"{what}: {path}: {_kind(st.st_mode)}, not a regular file")
    if st.st_size > cap:
        raise FileInputError(
            f"{what}: {path}: {st.st_size} bytes, more than the {cap} bytes accepted"
        )
    return int(st.st_size)


def open_input(path: str | os.PathLike[str], *, what: str, cap: int) -> tuple[BinaryIO, int]:
    """Open a regular file of at most ``cap`` bytes for reading; ``(file, size)``.

    ``what`` names the input in the error (``table_file``, ``params-file``, ``IN``).
    """
    p = Path(path)
    try:
        # O_NONBLOCK: opening a FIFO returns at once instead of waiting for a writer
        fd = os.open(p, os.O_RDONLY | os.O_NONBLOCK | os.O_CLOEXEC)
    except FileNotFoundError:
        raise FileInputError(f"{what}: {p}: no such file") from None
    except IsADirectoryError:
        raise FileInputError(f"{what}: {p}: is a directory, not a regular file") from None
    except OSError as exc:
        raise FileInputError(f"{what}: {p}: cannot open: {exc.strerror}") from None
    try:
        size = check_stat(os.fstat(fd), p, what=what, cap=cap)
        os.set_blocking(fd, True)
        f = os.fdopen(fd, "rb")
    except BaseException:
        os.close(fd)
        raise
    return f, size


def read_input(path: str | os.PathLike[str], *, what: str, cap: int) -> bytes:
    """The whole content of a regular file of at most ``cap`` bytes (:func:`open_input`).

    Reads at most ``cap + 1`` bytes, so a file that grows after the check is refused too.
    """
    f, _ = open_input(path, what=what, cap=cap)
    with f:
        data = f.read(cap + 1)
    if len(data) > cap:
        raise FileInputError(f"{what}: {path}: more than the {cap} bytes accepted")
    return data


def read_text(path: str | os.PathLike[str], *, what: str, cap: int) -> str:
    """:func:`read_input` decoded as UTF-8 (FileInputError naming the input otherwise)."""
    try:
        return read_input(path, what=what, cap=cap).decode("utf-8")
    except UnicodeDecodeError:
        raise FileInputError(f"{what}: {path} is not UTF-8 text") from None


def check_input(path: str | os.PathLike[str], *, what: str, cap: int) -> int:
    """Check (open, fstat, close) that ``path`` is a readable regular file within ``cap``."""
    f, size = open_input(path, what=what, cap=cap)
    f.close()
    return size


def check_output(path: str | os.PathLike[str], *, what: str) -> None:
    """Refuse an output path that cannot be written, before anything else starts.

    Its directory must exist and take a new file (a probe file is created and removed: a
    read-only file system, a missing permission or a missing directory all show up here),
    and the path itself must not be a directory or other non-regular file.
    """
    p = Path(path)
    parent = p.parent
    if not parent.is_dir():
        raise FileInputError(f"{what}: {p}: directory {parent} does not exist")
    if p.exists() and not p.is_file():
        st = p.stat()
        raise FileInputError(f"{what}: {p}: {_kind(st.st_mode)}, not an output file")
    probe = parent / f".{p.name}.{os.getpid()}.probe"
    try:
        fd = os.open(probe, os.O_WRONLY | os.O_CREAT | os.O_EXCL | os.O_CLOEXEC, 0o600)
    except OSError as exc:
        raise FileInputError(f"{what}: {p}: cannot write in {parent}: {exc.strerror}") from None
    os.close(fd)
    os.unlink(probe)
