"""Reading the text inputs (YAML configs and fit files, CSV data) with limits and encodings named.

Configs (:func:`read_text`): UTF-8, with or without the byte-order mark that spreadsheet
programs write; data exports (:func:`read_data_text`) also UTF-16 with its BOM, GBK and latin-1
/ Windows-1252, as instruments write them (or the one ``experiment.encoding`` names). Refused
with one line naming the file and what is expected: UTF-16/UTF-32 (by their byte-order mark),
other encodings such as latin-1 (the first byte that is not UTF-8, with its line), NUL bytes (a
binary file), files over a size limit, and anything but a regular file: folders, FIFOs (named
pipes, which would block forever), devices (/dev/zero), sockets and symlink loops, each named
for what it is (checked with ``stat`` before the file is opened).
"""

from __future__ import annotations

import codecs
import re
from pathlib import Path

from rheosim.paths import check_regular  # also part of this module's API

_BOMS = ((codecs.BOM_UTF32_LE, "UTF-32"), (codecs.BOM_UTF32_BE, "UTF-32"),
         (codecs.BOM_UTF16_LE, "UTF-16"), (codecs.BOM_UTF16_BE, "UTF-16"))


def short(value: object, limit: int = 60) -> str:
    """``repr``-like text of ``value`` cut to ``limit`` characters (for one-line messages).

    Bounded work: a large or deeply nested value (an expanded YAML alias) is abbreviated by
    :mod:`reprlib` before it is cut, never written out in full first.
    """
    import reprlib

    if isinstance(value, str):
        text, length = value[: 2 * limit], len(value)
    else:
        r = reprlib.Repr()
        r.maxlevel, r.maxlist, r.maxtuple, r.maxdict = 3, 6, 6, 6
        r.maxstring = r.maxother = limit
        text = r.repr(value).replace("\n", "\\n").replace("\r", "\\r")
        return text if len(text) <= limit else text[: limit - 1] + "…"
    text = text.replace("\n", "\\n").replace("\r", "\\r")
    if len(text) <= limit and length <= 2 * limit:
        return text
    return text[: limit - 1] + f"… ({length} characters)"


def read_text(path: Path, error: type[Exception], what: str, limit: int) -> str:
    """The text of ``path`` (UTF-8, BOM removed); ``error`` (one line) on any problem.

    Parameters
    ----------
    path : the file. error : the exception type to raise (ConfigError, DataError).
    what : what the file is, for messages ("config", "force"). limit : maximum size in bytes.
    """
    data = _read_bytes(path, error, what, limit)
    for bom, name in _BOMS:
        if data.startswith(bom):
            raise error(f"{path}: is {name} encoded; expected UTF-8 text (save it as UTF-8)")
    _refuse_nul(data, path, error, "UTF-8 text")
    try:
        return data.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        line = data[: exc.start].count(b"\n") + 1
        raise error(f"{path}:{line}: byte 0x{data[exc.start]:02x} is not UTF-8 (latin-1 or "
                    "Windows-1252?); expected UTF-8 text (save it as UTF-8)") from None


def _refuse_nul(data: bytes, path: Path, error: type[Exception], expected: str) -> None:
    """``error`` naming the line of the first NUL byte (a binary file, or UTF-16 without BOM)."""
    nul = data.find(b"\0")
    if nul >= 0:
        line = data[:nul].count(b"\n") + 1
        raise error(f"{path}:{line}: contains NUL bytes (a binary file, or UTF-16 without a "
                    f"byte-order mark?); expected {expected}")


def _read_bytes(path: Path, error: type[Exception], what: str, limit: int) -> bytes:
    """At most ``limit`` bytes of ``path`` (``error`` naming the file on any problem; FIFOs,
    devices, folders and symlink loops refused before opening: a FIFO would block)."""
    check_regular(path, error, what)
    try:
        with open(path, "rb") as handle:
            data = handle.read(limit + 1)
    except FileNotFoundError:
        raise error(f"{path}: {what} file not found") from None
    except IsADirectoryError:
        raise error(f"{path}: is a folder; expected a {what} file") from None
    except OSError as exc:
        raise error(f"{path}: cannot read the {what} file ({exc.strerror or exc})") from None
    if len(data) > limit:
        raise error(f"{path}: larger than {limit / 2**20:g} MB, the limit of a {what} file; "
                    f"expected a {what} file (not a device or a huge export)")
    return data


#: experiment.encoding's names and the codecs that read them
ENCODINGS = {"utf-8": "utf-8-sig", "utf-16": "utf-16", "windows-1252": "cp1252",
             "latin-1": "latin-1", "gbk": "gb18030", "shift-jis": "cp932"}
_ENCODING_NAMES = {"utf-8": "UTF-8", "utf-16": "UTF-16", "windows-1252": "Windows-1252",
                   "latin-1": "latin-1", "gbk": "GBK", "shift-jis": "Shift-JIS"}


def read_data_text(path: Path, error: type[Exception], what: str, limit: int,
                   encoding: str | None = None) -> tuple[str, str]:
    """The text of a data export and the encoding it was read in (``error``: one line).

    Instruments write what their PC's locale gives: UTF-8 (with or without a byte-order mark),
    UTF-16 with its byte-order mark (Windows "Unicode"), GBK (a Chinese Windows: Bluehill's
    ``时间,位移,载荷``) or latin-1 / Windows-1252 (testXpert's German headers ``Prüfzeit``).
    Detected in that order: a BOM decides; else UTF-8 if the bytes are valid UTF-8; else GBK when
    the bytes look like it (:func:`_looks_gbk`); else Windows-1252 (latin-1 where a byte is
    undefined there). ``encoding`` (``experiment.encoding``, a key of ENCODINGS) reads the file
    in that one instead, strictly (a byte it cannot decode is named with its line). NUL bytes
    without a BOM (a binary file) and UTF-32 are refused.
    """
    data = _read_bytes(path, error, what, limit)
    for bom, name in _BOMS[:2]:
        if data.startswith(bom):
            raise error(f"{path}: is {name} encoded; expected UTF-8, UTF-16 or latin-1 text")
    if encoding is not None:
        return _decode_as(data, path, error, encoding), _ENCODING_NAMES[encoding]
    for bom, codec in ((codecs.BOM_UTF16_LE, "utf-16"), (codecs.BOM_UTF16_BE, "utf-16")):
        if data.startswith(bom):
            try:
                return data.decode(codec), "UTF-16"
            except UnicodeDecodeError:
                raise error(f"{path}: has a UTF-16 byte-order mark but is not valid UTF-16; "
                            "expected a text export") from None
    _refuse_nul(data, path, error, "a text export")
    try:
        return data.decode("utf-8-sig"), "UTF-8"
    except UnicodeDecodeError:
        pass
    if _looks_gbk(data):
        return data.decode("gb18030"), "GBK"
    try:
        return data.decode("cp1252"), "Windows-1252"
    except UnicodeDecodeError:
        return data.decode("latin-1"), "latin-1"


def _decode_as(data: bytes, path: Path, error: type[Exception], encoding: str) -> str:
    try:
        return data.decode(ENCODINGS[encoding])
    except UnicodeDecodeError as exc:
        line = data.count(b"\n", 0, exc.start) + 1
        raise error(f"{path}:{line}: byte 0x{data[exc.start]:02x} is not {encoding} text "
                    "(experiment.encoding); expected the encoding the file was written in, or "
                    "no experiment.encoding (detected)") from None
    except UnicodeError as exc:  # a UTF-16 file without its byte-order mark, cut short
        raise error(f"{path}: is not {encoding} text (experiment.encoding: {exc}); expected "
                    "the encoding the file was written in") from None


_HIGH_RUN = re.compile(rb"[\x80-\xff]+")


def _looks_gbk(data: bytes) -> bool:
    """Whether non-UTF-8 bytes are GBK (GB18030) text rather than Windows-1252: every run of
    bytes ≥ 0x80 has an even length within 0x81–0xFE (a Chinese character is two such bytes;
    German or French text has lone ones: ``Prüfzeit``, ``°C``, ``µm``), at least two runs,
    and the strict GB18030 decoding holds at least two CJK ideographs."""
    runs = _HIGH_RUN.findall(data[:1 << 20])
    if len(runs) < 2 or any(len(r) % 2 or min(r) < 0x81 or max(r) > 0xFE for r in runs):
        return False
    try:
        text = data.decode("gb18030")
    except UnicodeDecodeError:
        return False
    return sum(1 for ch in text[:200000] if "\u4e00" <= ch <= "\u9fff") >= 2

_COLUMN_NAME = re.compile(r"^[\w .,;:()\[\]/%°µ·²³+\-#\"'*&]{1,40}$")


def column_list(header: list[str], joiner: str = ",", limit: int = 20) -> str:
    """The header's column names for a message, or only what the first line is when it does not
    look like column names (a file that is no data file: its content is never echoed)."""
    names = [str(h).strip() for h in header]
    if 0 < len(names) <= limit and all(_COLUMN_NAME.match(n) for n in names if n):
        return joiner.join(names)
    size = sum(len(n) for n in names)
    return f"a first line of {size} characters that is not a list of column names"
