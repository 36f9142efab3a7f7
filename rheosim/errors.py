"""rheosim's exception types.

User mistakes (bad config, bad data, impossible model) raise a subclass of ``RheosimError`` with a
message that names what is wrong and what is expected. The CLI maps these to exit code 2; any other
exception is an internal error (exit code 1).
"""


class RheosimError(Exception):
    """Base class of all errors caused by user input."""


class ModelError(RheosimError, ValueError):
    """An impossible or invalid rheological model (e.g. a non-positive modulus)."""


class MeshError(RheosimError, ValueError):
    """An invalid mesh: degenerate or inverted triangles, missing node sets, bad file."""


class PlateEdgeError(MeshError):
    """The plate edges miss the mesh's top nodes. ``fact`` is the finding and its remedy in mesh
    terms, without the Python-API hint (x_breaks) of the full message."""

    def __init__(self, message: str, fact: str) -> None:
        super().__init__(message)
        self.fact = fact


class ProtocolError(RheosimError, ValueError):
    """An invalid loading protocol: plate off the body, push deeper than the body, dt <= 0."""


class ConfigError(RheosimError):
    """An invalid configuration file (YAML syntax, unknown key, missing field, bad value)."""


class DataError(RheosimError):
    """An invalid experiment data file (missing column, NaN, unsorted times, marker outside)."""


class FitError(RheosimError):
    """A parameter estimation that cannot be carried out with the given data or options."""


class MarkerOutsideError(DataError):
    """A marker's initial position lies farther outside the body than the projection tolerance.

    Carries ``index`` (0-based marker), ``distance`` and ``tolerance`` (m) so that the edge layer
    can name the file row.
    """

    def __init__(self, message: str, index: int, distance: float, tolerance: float) -> None:
        super().__init__(message)
        self.index, self.distance, self.tolerance = int(index), float(distance), float(tolerance)


def _names_a_source(message: str) -> bool:
    """True if a message starts with its source: a path (``file:line:``) or an option."""
    import re
    from pathlib import Path

    head = message.split(": ", 1)[0].split(" (", 1)[0]
    head = head.rsplit(":", 1)[0] if head.rsplit(":", 1)[-1].isdigit() else head
    if head.startswith("-") or (bool(head) and Path(head).exists()):
        return True
    files = re.findall(r"[\w./~+-]+\.(?:h5|msh|yaml|yml|csv)\b", message)
    return any(Path(f).exists() for f in files)


def naming_the_config(fn):
    """Decorate a ``run_*(config, ...)`` function: an engine or fit error whose message does not
    start with its source gets the config (and so its experiment data) named in front."""
    import functools

    @functools.wraps(fn)
    def wrapper(config, *args, **kwargs):
        try:
            return fn(config, *args, **kwargs)
        except (DataError, FitError, ModelError, MeshError, ProtocolError) as exc:
            if _names_a_source(str(exc)):
                raise
            raise type(exc)(f"{config} (config and its experiment data): {exc}") from None

    return wrapper


#: errno of an output or input the machine refuses (not a bug): name, remedy
_MACHINE_ERRNO = {
    "ENOSPC": ("no space left on the device", "free some space or write elsewhere"),
    "EDQUOT": ("disk quota exceeded", "free some space or write elsewhere"),
    "EFBIG": ("file too large for the file system", "write elsewhere or a smaller run"),
    "ENAMETOOLONG": ("file name too long", "expected a shorter name (at most ~200 characters "
                                           "a name)"),
    "EACCES": ("permission denied", "expected a folder you may write (or chmod it)"),
    "EPERM": ("operation not permitted", "expected a file or folder you own"),
    "EROFS": ("read-only file system", "write to a writable folder"),
    "EIO": ("input/output error of the device", "check the disk or write elsewhere"),
    "EMFILE": ("too many open files", "raise ulimit -n"),
    "ENOTDIR": ("a part of the path is a file, not a folder", "expected a path of folders"),
    "ELOOP": ("too many levels of symbolic links (a symlink loop)", "expected a real path"),
}
#: words of libraries (HDF5) that report those errors in the text only
_MACHINE_TEXT = (("No space left", "ENOSPC"), ("errno = 28", "ENOSPC"),
                 ("Disk quota", "EDQUOT"), ("File name too long", "ENAMETOOLONG"),
                 ("errno = 36", "ENAMETOOLONG"), ("Permission denied", "EACCES"),
                 ("errno = 13", "EACCES"), ("Read-only file system", "EROFS"),
                 ("errno = 30", "EROFS"))


def machine_error(exc: BaseException) -> str | None:
    """One line for an error of the machine's state (disk full, name too long, no permission,
    out of memory), or None for any other exception (then it is a bug).

    The line names the file when the error carries it, says what happened and the remedy.
    """
    import errno as errnos

    if isinstance(exc, MemoryError):
        return ("out of memory; expected a smaller run (a coarser geometry.mesh, a longer "
                "solver.output_interval or solver.force_interval) or RHEOSIM_MAX_MEMORY_MB set "
                "to what this machine can give")
    if isinstance(exc, RuntimeError) and str(exc).startswith("Symlink loop from"):
        return f"{str(exc).removeprefix('Symlink loop from ')}: {_MACHINE_ERRNO['ELOOP'][0]}; " \
            f"{_MACHINE_ERRNO['ELOOP'][1]}"
    if not isinstance(exc, OSError):
        return None
    name = errnos.errorcode.get(exc.errno or -1)
    if name not in _MACHINE_ERRNO:
        text = str(exc)
        name = next((code for words, code in _MACHINE_TEXT if words in text), None)
    if name not in _MACHINE_ERRNO:
        return None
    what, remedy = _MACHINE_ERRNO[name]
    where = exc.filename if getattr(exc, "filename", None) else None
    if where is not None and len(str(where)) > 120:
        where = f"{str(where)[:60]}…{str(where)[-40:]} ({len(str(where))} characters)"
    return f"{where + ': ' if where else ''}{what} ({name}); {remedy}"
