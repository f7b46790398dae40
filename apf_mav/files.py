"""Input files, looked at before they are opened.

Opening a FIFO for reading blocks until something writes to it, and reading ``/dev/zero``
or ``/dev/urandom`` never ends: a mission file, sweep spec or log given as one would hang
the command, or grow its memory until it is killed. :func:`regular_file` refuses anything
but a regular file (symbolic links followed) in one line, and a text input larger than it
can sensibly be.
"""

from __future__ import annotations

import os
import stat
from collections.abc import Callable
from pathlib import Path

__all__ = ["MAX_TEXT_BYTES", "regular_file"]

#: The largest mission file or sweep spec read (bytes): the biggest shipped mission is
#: ~3 KB, and a forest of 10,000 obstacles written out in full is ~1 MB.
MAX_TEXT_BYTES = 16 * 1024 * 1024

_KINDS = (
    (stat.S_ISDIR, "a directory"),
    (stat.S_ISFIFO, "a FIFO (named pipe)"),
    (stat.S_ISCHR, "a character device"),
    (stat.S_ISBLK, "a block device"),
    (stat.S_ISSOCK, "a socket"),
)


def regular_file(
    path: Path, what: str, fail: Callable[[str], Exception], *, max_bytes: int | None = None
) -> int:
    """The size (bytes) of ``path`` if it is a regular file, of at most ``max_bytes`` if
    given; else the error ``fail`` makes of the problem, in one line (``what`` the file
    should be, e.g. "a mission file")."""
    try:
        st = os.stat(path)
    except FileNotFoundError:
        raise fail("no such file") from None
    except PermissionError:
        raise fail("permission denied") from None
    except OSError as exc:
        raise fail(f"cannot read: {exc.strerror or exc}") from None
    for test, kind in _KINDS:
        if test(st.st_mode):
            raise fail(f"is {kind}, not {what}")
    if not stat.S_ISREG(st.st_mode):
        raise fail(f"is not a regular file, not {what}")
    if max_bytes is not None and st.st_size > max_bytes:
        raise fail(
            f"is {st.st_size:,} bytes: larger than {what} can be ({max_bytes:,} at most)"
        )
    return st.st_size
