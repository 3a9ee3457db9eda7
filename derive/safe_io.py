"""Bounded handling of untrusted input: reads, numbers and lists in messages.

Every user file the toolchain reads (arm files, URDFs, `[arm] urdf`, campaign manifests,
CSV logs) goes through `read_bytes` (or `read_lines`): it must be a regular file (a device
such as /dev/zero, a FIFO, a folder, or a symbolic link to one of them is refused before
anything is read) of at most a size cap, checked again while reading:

    TACHI_MAX_FILE_MB   arm files, URDFs, manifests   (default 16 MiB)
    TACHI_MAX_LOG_MB    CSV logs                      (default 256 MiB)

Both are environment variables (a positive number of MiB). Failures raise InputFileError,
an OSError whose strerror says what is wrong, so the callers' "cannot read file: ..."
handlers report it on one line.

`xsd_double` reads a number with the XML Schema grammar URDF uses (ASCII digits only, no
underscores, no other Unicode digits, no "infinity"); `capped` formats a list for a message
as its first few items and "and M more".
"""
from __future__ import annotations

import errno
import os
import re
import stat

MIB = 1 << 20
DEFAULT_FILE_MB = 16          # arm files, URDFs, manifests
DEFAULT_LOG_MB = 256          # CSV logs
FILE_LIMIT_ENV = "TACHI_MAX_FILE_MB"
LOG_LIMIT_ENV = "TACHI_MAX_LOG_MB"
LIST_ITEMS = 10               # items a message lists before "and M more"


class InputFileError(OSError):
    """An input that is not a bounded regular file (strerror says why)."""


def limit_bytes(kind: str = "file") -> int:
    """The size cap in bytes for `kind` "file" or "log" (environment override, MiB)."""
    env, default = (LOG_LIMIT_ENV, DEFAULT_LOG_MB) if kind == "log" else \
        (FILE_LIMIT_ENV, DEFAULT_FILE_MB)
    text = os.environ.get(env, "").strip()
    mb = default
    if text:
        try:
            mb = float(text)
        except ValueError:
            mb = default
        if not (mb > 0 and mb < 1 << 40):
            mb = default
    return int(mb * MIB)


def _too_big(limit: int, kind: str) -> InputFileError:
    env = LOG_LIMIT_ENV if kind == "log" else FILE_LIMIT_ENV
    return InputFileError(errno.EFBIG, f"larger than the {limit / MIB:g} MiB limit for "
                                       f"input files (set {env}=<MiB> to raise it)")


def _kind_of(mode: int) -> str:
    if stat.S_ISDIR(mode):
        return "a folder"
    if stat.S_ISCHR(mode) or stat.S_ISBLK(mode):
        return "a device"
    if stat.S_ISFIFO(mode):
        return "a pipe (FIFO)"
    if stat.S_ISSOCK(mode):
        return "a socket"
    return "not a regular file"


def open_regular(path, kind: str = "file"):
    """(binary file object, size cap) for a regular file of at most the cap for `kind`.
    Refuses a path with a NUL byte, and anything but a regular file (checked on the open
    descriptor, so a file swapped for a device after the check is refused too)."""
    p = os.fspath(path)
    if "\0" in (p if isinstance(p, str) else p.decode("latin-1")):
        raise InputFileError(errno.EINVAL, "the path contains a NUL byte")
    limit = limit_bytes(kind)
    st = os.stat(p)                       # follows symbolic links: the target counts
    if not stat.S_ISREG(st.st_mode):
        target = " (through a symbolic link)" if os.path.islink(p) else ""
        raise InputFileError(errno.EINVAL, f"{_kind_of(st.st_mode)}{target}, not a regular "
                                           "file; give the file itself")
    if st.st_size > limit:
        raise _too_big(limit, kind)
    fd = os.open(p, os.O_RDONLY | getattr(os, "O_NONBLOCK", 0) | getattr(os, "O_CLOEXEC", 0))
    try:
        st = os.fstat(fd)
        if not stat.S_ISREG(st.st_mode):
            raise InputFileError(errno.EINVAL, f"{_kind_of(st.st_mode)}, not a regular file")
        return os.fdopen(fd, "rb"), limit
    except BaseException:
        os.close(fd)
        raise


def read_bytes(path, kind: str = "file") -> bytes:
    """The whole file, refused (InputFileError) unless it is a regular file within the cap."""
    f, limit = open_regular(path, kind)
    with f:
        blob = f.read(limit + 1)
    if len(blob) > limit:                 # it grew after the stat
        raise _too_big(limit, kind)
    return blob


def read_lines(path, kind: str = "log"):
    """Yield the file's lines (bytes, with their newline) without holding the whole file,
    refusing it as read_bytes does (also when it grows past the cap while read)."""
    f, limit = open_regular(path, kind)
    total = 0
    with f:
        for line in f:
            total += len(line)
            if total > limit:
                raise _too_big(limit, kind)
            yield line


def same_file(a, b) -> bool:
    """a and b name the same file (also through symbolic links, `..` or a hard link)."""
    try:
        if os.path.realpath(a) == os.path.realpath(b):
            return True
        return os.path.exists(a) and os.path.exists(b) and os.path.samefile(a, b)
    except (OSError, ValueError):
        return False


# ---------------------------------------------------------------- numbers
#: xs:double / xs:decimal as URDF writes them: ASCII digits, optional sign, fraction and
#: exponent; no underscores, no other digits, no hexadecimal, no "inf"/"nan" words.
_XSD_DOUBLE = re.compile(r"[+-]?(?:[0-9]+(?:\.[0-9]*)?|\.[0-9]+)(?:[eE][+-]?[0-9]+)?",
                         re.ASCII)
_XML_SPACE = re.compile(r"[ \t\r\n]+")


def xsd_double(text: str) -> float | None:
    """float(text) when text is a number in the XML Schema grammar (surrounding XML
    whitespace allowed), else None. `1_5`, `\u0663`, `1e5_0`, `0x10`, `inf` and `nan` are
    not numbers here (Python's float() takes most of them)."""
    if not isinstance(text, str):
        return None
    s = text.strip(" \t\r\n")
    if not _XSD_DOUBLE.fullmatch(s):
        return None
    try:
        return float(s)
    except (ValueError, OverflowError):
        return None


def xsd_doubles(text: str) -> list[float] | None:
    """A whitespace-separated list of xsd_double values (XML whitespace only), or None if
    any item is not a number."""
    s = text.strip(" \t\r\n") if isinstance(text, str) else ""
    if not s:
        return []
    out = []
    for item in _XML_SPACE.split(s):
        x = xsd_double(item)
        if x is None:
            return None
        out.append(x)
    return out


# ---------------------------------------------------------------- messages
def capped(items, n: int = LIST_ITEMS, sep: str = ", ", fmt=str) -> str:
    """The first `n` items joined by `sep`, then "and M more" (a message stays short however
    many links, columns or problems a file has)."""
    items = list(items)
    head = sep.join(fmt(x) for x in items[:n])
    if len(items) > n:
        head += f"{sep}and {len(items) - n} more"
    return head


def capped_lines(lines, n: int = 50) -> list:
    """The first `n` problem lines, then one "... and M more problems" line."""
    lines = list(lines)
    if len(lines) <= n:
        return lines
    return lines[:n] + [f"... and {len(lines) - n} more problems"]
