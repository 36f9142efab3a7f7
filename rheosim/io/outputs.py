"""Output files and folders written as one unit, protections kept, signals and stale temporaries.

Every output of a command is staged first — a file as a hidden temporary beside it
(``.NAME.PID.XXXX.tmp``), a folder as a hidden temporary folder beside it
(``.NAME.PID.XXXX.tmpdir``) — and committed only when all of them are complete
(:class:`OutputSet`): files by :func:`os.replace`, a folder by an atomic exchange with the old one
(Linux ``renameat2(RENAME_EXCHANGE)``; elsewhere two renames). So a folder is either the old or
the new one, and a failed or interrupted command leaves no new file and the old ones unchanged.

* An existing output that is read-only (no write bit, e.g. mode 0444) is refused
  (:func:`refuse_protected`), even for root, whose writes the mode does not stop.
* Files of an existing folder that the command does not write (notes beside a report) are
  carried into the new folder (hard links, so the same files, permissions and all).
* SIGTERM and SIGHUP are handled like SIGINT (:func:`handle_signals`); a signal during the commit
  is held until the commit is complete.
* Temporaries carry the writer's process id; those of the same output name whose process is
  gone (killed with SIGKILL) are removed by the next run (:func:`remove_stale`).
"""

from __future__ import annotations

import contextlib
import ctypes
import os
import re
import shutil
import signal
import stat
import tempfile
from collections.abc import Iterator
from pathlib import Path

from rheosim.errors import ConfigError

#: the signals that stop a command cleanly (staged outputs removed, exit 128 + signal number)
HANDLED_SIGNALS = tuple(getattr(signal, name) for name in ("SIGINT", "SIGTERM", "SIGHUP")
                        if hasattr(signal, name))
_COMMITTING = False
_PENDING: list[int] = []
#: the signals raised as Terminated in this block: one raised inside a weakref callback or a
#: __del__ is printed ("Exception ignored in ...") and lost, so the commit and the block's end
#: look here too (a SIGHUP inside a WeakValueDictionary callback let simulate run on and write
#: its output, exit 0)
_RECEIVED: list[int] = []


class Terminated(KeyboardInterrupt):
    """SIGINT, SIGTERM or SIGHUP arrived; ``signum`` says which (exit code 128 + signum)."""

    def __init__(self, signum: int, written: bool = False) -> None:
        super().__init__(signal.Signals(signum).name)
        self.signum = signum
        self.written = written  # arrived during a commit, raised once the outputs were in place


def _on_signal(signum: int, frame) -> None:  # noqa: ARG001 (signal handler signature)
    if _COMMITTING:
        _PENDING.append(signum)  # finish the renames first: old or new, never half
        return
    _RECEIVED.append(signum)
    raise Terminated(signum)


@contextlib.contextmanager
def handle_signals() -> Iterator[None]:
    """Turn SIGINT, SIGTERM and SIGHUP (the terminal closed, an ssh session dropped) into
    :class:`Terminated` (a KeyboardInterrupt) for the block.

    Only in the main thread (elsewhere Python cannot install handlers; the block runs as is).
    A SIGHUP that is ignored when the command starts (``nohup rheosim ...``) stays ignored.
    A signal whose Terminated was swallowed (raised where Python ignores exceptions: a weakref
    callback, a __del__) still stops the block: no output is committed after it
    (:meth:`OutputSet.commit`), and the block ends with it.
    """
    import threading

    if threading.current_thread() is not threading.main_thread():
        yield
        return
    import sys

    hup = getattr(signal, "SIGHUP", None)
    _RECEIVED.clear()
    old = {s: signal.signal(s, _on_signal) for s in HANDLED_SIGNALS
           if not (s == hup and signal.getsignal(s) == signal.SIG_IGN)}
    previous_hook = sys.unraisablehook

    def quiet(unraisable) -> None:  # a swallowed Terminated is in _RECEIVED: no traceback
        if not isinstance(unraisable.exc_value, Terminated):
            previous_hook(unraisable)

    sys.unraisablehook = quiet
    try:
        yield
        if _RECEIVED:
            raise Terminated(_RECEIVED[-1])
    finally:
        sys.unraisablehook = previous_hook
        for s, handler in old.items():
            signal.signal(s, handler)


# ----------------------------------------------------------------------------- protections
def is_protected(path: Path) -> bool:
    """True if ``path`` exists and may not be replaced: no write bit, or not writable for us."""
    try:
        mode = path.lstat().st_mode
    except FileNotFoundError:
        return False
    if stat.S_ISLNK(mode):
        return False
    no_bits = not mode & (stat.S_IWUSR | stat.S_IWGRP | stat.S_IWOTH)
    return no_bits or not os.access(path, os.W_OK)


def refuse_protected(path: Path | str, option: str) -> None:
    """Raise ConfigError if ``path`` (a file, or a folder or any file in it) is read-only."""
    path = Path(path)
    if is_protected(path):
        mode = stat.S_IMODE(path.lstat().st_mode)
        raise ConfigError(f"{option} {path}: is read-only (mode {mode:04o}); expected a writable "
                          "output (protected results are never replaced: chmod u+w it or choose "
                          "another name)")


def refuse_special(path: Path | str, option: str) -> None:
    """Raise ConfigError if ``path`` exists and is neither a regular file nor a folder (a
    device such as /dev/full, a FIFO, a socket): an output would replace it by a file."""
    path = Path(path)
    try:
        mode = path.stat().st_mode
    except OSError:
        return  # missing (or a broken link: replaced like a missing file)
    if not (stat.S_ISREG(mode) or stat.S_ISDIR(mode)):
        kind = ("a character device" if stat.S_ISCHR(mode) else "a block device"
                if stat.S_ISBLK(mode) else "a FIFO (named pipe)" if stat.S_ISFIFO(mode)
                else "a socket" if stat.S_ISSOCK(mode) else "not a regular file")
        raise ConfigError(f"{option} {path}: is {kind}; expected a file name for the output "
                          "(outputs are written as new files, never into devices or pipes)")


def _umask_mode(bits: int) -> int:
    umask = os.umask(0)
    os.umask(umask)
    return bits & ~umask


# ------------------------------------------------------------------------ stale temporaries
def _stale_pattern(name: str) -> re.Pattern:
    return re.compile(rf"^\.+{re.escape(name)}\.(\d+)\.[A-Za-z0-9_]+\.(tmp|tmpdir|old)\b")


_ANY_TEMP = re.compile(r"^\..+\.\d+\.[A-Za-z0-9_]+\.(tmp|tmpdir|old)\b")


def _alive(pid: int) -> bool:
    if pid == os.getpid():
        return True
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def remove_stale(path: Path | str) -> list[Path]:
    """Remove temporaries of ``path`` left by a killed rheosim process; return what was removed.

    Only names of the form ``.NAME.PID.XXXX.tmp`` (``.tmpdir``, ``.old``) whose process no longer
    exists: a concurrent writer's temporaries are left alone.
    """
    path = Path(path)
    parent = path.parent if str(path.parent) else Path(".")
    if not parent.is_dir():
        return []
    pattern = _stale_pattern(path.name)
    removed = []
    for entry in parent.iterdir():
        m = pattern.match(entry.name)
        if m is None or _alive(int(m.group(1))):
            continue
        if entry.is_dir() and not entry.is_symlink():
            shutil.rmtree(entry, ignore_errors=True)
        else:
            entry.unlink(missing_ok=True)
        removed.append(entry)
    return removed


def temp_file(path: Path, suffix: str = ".tmp") -> Path:
    """A new empty hidden temporary beside ``path`` named after it and this process."""
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.{os.getpid()}.", suffix=suffix,
                               dir=path.parent)
    os.close(fd)
    return Path(tmp)


@contextlib.contextmanager
def _creatable(path: Path, option: str) -> Iterator[None]:
    """An existing folder in which no file can be created although its permissions allow it
    (/proc, a pseudo file system: ENOENT) is the user's choice of output, not a bug."""
    try:
        yield
    except FileNotFoundError:
        if not path.parent.is_dir():
            raise
        raise ConfigError(f"{option} {path}: the folder {path.parent} takes no new files (a "
                          "pseudo file system such as /proc?); expected a folder on a disk"
                          ) from None


# ------------------------------------------------------------------------------ exchanging
_RENAME_EXCHANGE = 2
_AT_FDCWD = -100


def _exchange(a: Path, b: Path) -> bool:
    """Atomically swap two existing paths (Linux renameat2); False where unsupported."""
    try:
        libc = ctypes.CDLL(None, use_errno=True)
        fn = libc.renameat2
    except (OSError, AttributeError):
        return False
    fn.argtypes = [ctypes.c_int, ctypes.c_char_p, ctypes.c_int, ctypes.c_char_p, ctypes.c_uint]
    rc = fn(_AT_FDCWD, os.fsencode(a), _AT_FDCWD, os.fsencode(b), _RENAME_EXCHANGE)
    return rc == 0


def _carry_over(old: Path, new: Path) -> None:
    """Entries of the old folder that the new one does not have, hard-linked (or copied) in."""
    for entry in old.iterdir():
        target = new / entry.name
        if target.exists() or target.is_symlink() or _ANY_TEMP.match(entry.name):
            continue
        if entry.is_symlink():
            os.symlink(os.readlink(entry), target)
        elif entry.is_dir():
            shutil.copytree(entry, target, symlinks=True, copy_function=_link_or_copy)
        else:
            _link_or_copy(entry, target)


def _link_or_copy(src, dst) -> None:
    try:
        os.link(src, dst)
    except OSError:
        shutil.copy2(src, dst)


class OutputSet:
    """The outputs of one command, staged and then committed together.

    ``file(path)`` and ``folder(path)`` return where to write; ``commit()`` puts everything in
    place; ``abort()`` (or an exception in ``with OutputSet() as out:``) removes the staging
    and leaves every existing output untouched. A file whose folder is also an output of the
    set is staged inside that folder's staging and arrives with it.
    """

    def __init__(self) -> None:
        self._files: list[tuple[Path, Path]] = []  # (temporary, target)
        self._folders: list[tuple[Path, Path]] = []
        self._made: list[Path] = []  # parent folders created for the outputs (gone on abort)
        self._done = False

    def __enter__(self) -> OutputSet:
        return self

    def __exit__(self, kind, exc, tb) -> None:
        if kind is None:
            self.commit()
        else:
            self.abort()

    def folder(self, path: Path | str, option: str = "--output") -> Path:
        """A staging folder for the folder ``path`` (created; mode as the old one or 0777−umask)."""
        path = Path(path)
        path = path.resolve() if path.is_symlink() else path  # swap the folder, not the link
        refuse_protected(path, option)
        remove_stale(path)
        self._mkdir(path.parent)
        with _creatable(path, option):
            staging = Path(tempfile.mkdtemp(prefix=f".{path.name}.{os.getpid()}.",
                                            suffix=".tmpdir", dir=path.parent))
        mode = stat.S_IMODE(path.stat().st_mode) if path.is_dir() else _umask_mode(0o777)
        os.chmod(staging, mode)
        self._folders.append((staging, path))
        return staging

    def file(self, path: Path | str, option: str = "--output") -> Path:
        """A temporary file for ``path`` (the usual mode 0666−umask once committed)."""
        path = Path(path)
        refuse_special(path, option)
        refuse_protected(path, option)
        for staging, folder in self._folders:
            if path.parent.resolve() == folder.resolve():
                old = folder / path.name
                refuse_protected(old, option)
                tmp = temp_file(staging / path.name)
                self._files.append((tmp, staging / path.name))
                return tmp
        remove_stale(path)
        self._mkdir(path.parent)
        with _creatable(path, option):
            tmp = temp_file(path)
        self._files.append((tmp, path))
        return tmp

    def _mkdir(self, folder: Path) -> None:
        missing = []
        while not folder.exists() and folder != folder.parent:
            missing.append(folder)
            folder = folder.parent
        for d in reversed(missing):
            d.mkdir(exist_ok=True)
            self._made.append(d)

    def commit(self) -> None:
        """Rename every staged file and swap every staged folder into place."""
        global _COMMITTING
        if self._done:
            return
        _COMMITTING = True
        try:
            if _RECEIVED:  # a signal whose Terminated was swallowed: nothing is committed
                raise Terminated(_RECEIVED[-1])
            mode = _umask_mode(0o666)
            for tmp, _ in self._files:
                os.chmod(tmp, mode)
            inside = [(t, p) for t, p in self._files if any(p.parent == s for s, _ in
                                                            self._folders)]
            for tmp, target in inside:
                os.replace(tmp, target)
            for staging, folder in self._folders:
                self._check_folder(staging, folder)
            for staging, folder in self._folders:
                self._swap(staging, folder)
            for tmp, target in self._files:
                if (tmp, target) not in inside:
                    os.replace(tmp, target)
            self._done = True
        except BaseException:
            self.abort()
            raise
        finally:
            _COMMITTING = False
        if _PENDING:
            raise Terminated(_PENDING.pop(), written=True)

    @staticmethod
    def _check_folder(staging: Path, folder: Path) -> None:
        if not folder.is_dir():
            return
        for entry in staging.iterdir():
            refuse_protected(folder / entry.name, "--output")

    @staticmethod
    def _swap(staging: Path, folder: Path) -> None:
        if not folder.exists():
            os.replace(staging, folder)
            return
        _carry_over(folder, staging)
        if _exchange(staging, folder):
            shutil.rmtree(staging, ignore_errors=True)  # now the old folder
            return
        old = Path(tempfile.mkdtemp(prefix=f".{folder.name}.{os.getpid()}.", suffix=".old",
                                    dir=folder.parent))
        os.rmdir(old)
        os.replace(folder, old)
        os.replace(staging, folder)
        shutil.rmtree(old, ignore_errors=True)

    def abort(self) -> None:
        """Remove every staged file and folder; existing outputs are untouched."""
        if self._done:
            return
        for tmp, _ in self._files:
            tmp.unlink(missing_ok=True)
        for staging, _ in self._folders:
            shutil.rmtree(staging, ignore_errors=True)
        for d in reversed(self._made):
            with contextlib.suppress(OSError):
                d.rmdir()  # only if still empty
        self._done = True
