"""The swing-log CSV reader: `# key = value` header lines, a header row, rows of numbers.

Streamed (derive.safe_io.read_lines: a regular file of at most TACHI_MAX_LOG_MB, default
256 MiB) into an array of doubles, 8 bytes a value. Problems name lines and columns, never
the file's content: a file that is not a log (a key, a document) is not echoed.
"""
from __future__ import annotations

import re
import tomllib
from array import array
from pathlib import Path

import numpy as np

from ..safe_io import read_lines

_COLUMN_RE = re.compile(r"[A-Za-z_][A-Za-z0-9_ ()./\[\]-]{0,39}\Z")


def columns_text(cols) -> str:
    """The header's column names for a message, only when they look like column names:
    a file that is not a log (a key, a document) is never echoed into an error."""
    if cols and len(cols) <= 50 and all(_COLUMN_RE.match(c) for c in cols):
        return ", ".join(cols)
    return f"{len(cols)} field(s) that are not column names (is this a log file?)"


def time_problem(src: str, t):
    """The one message for a time column t (s) that does not strictly increase, or None:
    the first offending row (1 = the first data row), both times and how many such steps."""
    bad = np.flatnonzero(np.diff(t) <= 0)
    if not bad.size:
        return None
    k = int(bad[0])
    return (f"{src}: column t, row {k + 2}: time does not increase ({t[k]:.9g} then "
            f"{t[k + 1]:.9g} s; {bad.size} such step(s))")


def _number(x: str):
    """float(x) for an ASCII decimal number (float() alone also takes '1_5' and other
    scripts' digits); None otherwise."""
    if not x.isascii() or "_" in x:
        return None
    try:
        return float(x)
    except ValueError:
        return None


def read_csv(path: Path, digest=None) -> tuple[dict, list[str], np.ndarray, list[str]]:
    """(header metadata, column names, data rows as float array, problems).

    The file is streamed (derive.safe_io.read_lines: a regular file of at most
    TACHI_MAX_LOG_MB, default 256 MiB) into an array of doubles, 8 bytes a value; `digest`
    (a hashlib object) is updated with its bytes. Problems name lines and columns, never
    the file's content."""
    src = str(path)
    problems: list[str] = []
    meta_lines, cols, bad_rows = [], None, []
    values = array("d")
    last_nl = True
    lineno = 0
    try:
        for lineno, raw in enumerate(read_lines(path, "log"), 1):
            if digest is not None:
                digest.update(raw)
            last_nl = raw.endswith(b"\n")
            try:
                line = raw.decode("utf-8")
            except UnicodeDecodeError:
                return {}, [], np.zeros((0, 0)), [f"{src}: line {lineno}: not UTF-8 text"]
            if lineno == 1:
                line = line.removeprefix("\ufeff")    # Excel's "CSV UTF-8" writes a BOM
            s = line.strip()
            if not s:
                continue
            if s.startswith("#"):
                body = s[1:].strip()
                if "=" in body and cols is None:
                    meta_lines.append((lineno, body))
                continue
            if cols is None:
                cols = [c.strip() for c in s.split(",")]
                continue
            parts = s.split(",")
            if len(parts) != len(cols):
                if len(bad_rows) < 6:
                    bad_rows.append(f"{src}: line {lineno}: {len(parts)} fields, header has "
                                    f"{len(cols)}")
                else:
                    bad_rows.append("")
                continue
            row = [_number(x) for x in parts]
            if None in row:
                if len(bad_rows) < 6:
                    k = row.index(None)
                    bad_rows.append(f"{src}: line {lineno}: column {k + 1} "
                                    f"({cols[k] if _COLUMN_RE.match(cols[k]) else '?'}) is "
                                    "not a number")
                else:
                    bad_rows.append("")
                continue
            values.extend(row)
    except OSError as e:
        return {}, [], np.zeros((0, 0)), [f"{src}: cannot read file: {e.strerror or e}"]
    except ValueError as e:                     # a path with a NUL byte, say
        return {}, [], np.zeros((0, 0)), [f"{src}: cannot read file: {e}"]
    if lineno and not last_nl:
        problems.append(f"{src}: line {lineno}: the file ends without a newline: the log "
                        "looks truncated (a partial last row would bias the fit); complete "
                        "or remove that row")
        return {}, [], np.zeros((0, 0)), problems
    problems += bad_rows[:5]
    if len(bad_rows) > 5:
        problems.append(f"{src}: ... and {len(bad_rows) - 5} more bad lines")
    meta = {}
    for lineno, body in meta_lines:
        try:
            meta.update(tomllib.loads(body))
        except tomllib.TOMLDecodeError as e:
            problems.append(f"{src}: line {lineno}: header is not 'key = TOML value': {e}")
        except RecursionError:
            problems.append(f"{src}: line {lineno}: header value nested too deeply to read")
    if cols is None:
        problems.append(f"{src}: no header row and no data (need columns t and q or counts)")
        return meta, [], np.zeros((0, 0)), problems
    data = np.frombuffer(values, float).reshape(-1, len(cols)).copy() if values \
        else np.zeros((0, len(cols)))
    return meta, cols, data, problems
