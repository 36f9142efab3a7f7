"""Input paths checked before they are opened: regular files only, each other kind named.

Used by every layer that reads a user's file (config, CSV, mesh, results); no dependencies.
"""

from __future__ import annotations

import errno
import os
import stat
from pathlib import Path

_KINDS = ((stat.S_ISDIR, "a folder"), (stat.S_ISFIFO, "a FIFO (named pipe)"),
          (stat.S_ISCHR, "a character device"), (stat.S_ISBLK, "a block device"),
          (stat.S_ISSOCK, "a socket"))


def check_regular(path: Path, error: type[Exception], what: str) -> None:
    """``error`` (one line, what the path is) unless ``path`` is a regular file (or a link to
    one). Uses ``stat``, never ``open``: opening a FIFO blocks until a writer comes."""
    try:
        mode = os.stat(path).st_mode
    except FileNotFoundError:
        if os.path.islink(path):
            raise error(f"{path}: is a broken symbolic link (to {os.readlink(path)}); expected "
                        f"a {what} file") from None
        raise error(f"{path}: {what} file not found") from None
    except OSError as exc:
        if exc.errno == errno.ELOOP:
            raise error(f"{path}: is a symbolic link loop; expected a {what} file") from None
        if exc.errno == errno.ENAMETOOLONG:
            raise error(f"{str(path)[:60]}…: file name too long; expected a {what} "
                        "file") from None
        raise error(f"{path}: cannot read the {what} file ({exc.strerror or exc})") from None
    if not stat.S_ISREG(mode):
        kind = next((name for test, name in _KINDS if test(mode)), "not a regular file")
        raise error(f"{path}: is {kind}; expected a {what} file")
