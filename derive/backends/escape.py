"""Escaping of free text (the arm file's description, file paths) for every generated file.

Nothing but identifiers, numbers and the strings below reaches generated code, and each
string goes through the filter of the place it lands in:

* `py_docstring(s)`: the body of a Python `\"\"\"...\"\"\"` string whose value is exactly s
  (backslashes and quotes escaped, so no `\"\"\"` can close it early and `C:\\Users` is no
  unicode escape; characters that are not printable, line breaks other than `\\n`
  included, as `\\x..`/`\\u..` escapes);
* `py_comment(s)`: text for one `#` comment line (every non-printable character,
  `\\n` and `\\r` included, escaped, so it cannot end the comment);
* `c_comment(s)`: text for a C `/* ... */` block comment (`*/`, `/*` and trigraph `??`
  broken up with a space, non-printable characters escaped, so neither -Wall's
  -Wcomment/-Wtrigraphs nor gcc's -Wbidi-chars fire; newlines continue with ` * `);
* `xml_comment(s)`: text for an XML `<!-- ... -->` comment (no `--`, no trailing `-`,
  no character XML 1.0 forbids);
* `shell_word(s)`: s as one POSIX shell word (for the "Regenerate with:" lines).

The escapes are deterministic, and text made of printable characters without the
sequences above passes unchanged.
"""
from __future__ import annotations

import re
import shlex


def _escape_char(ch: str) -> str:
    o = ord(ch)
    if ch == "\t":
        return "\\t"
    if ch == "\r":
        return "\\r"
    if ch == "\n":
        return "\\n"
    if o < 0x100:
        return f"\\x{o:02x}"
    if o < 0x10000:
        return f"\\u{o:04x}"
    return f"\\U{o:08x}"


def _visible(s: str, keep_newline: bool) -> str:
    """s with every character that is not printable (str.isprintable: controls, line and
    paragraph separators, bidi overrides, surrogates, ...) as a Python-style escape."""
    return "".join(ch if ch.isprintable() or (keep_newline and ch == "\n") else _escape_char(ch)
                   for ch in str(s))


def py_docstring(s: str) -> str:
    out = []
    for ch in str(s):
        if ch == "\\":
            out.append("\\\\")
        elif ch == '"':
            out.append('\\"')
        elif ch == "\n" or ch.isprintable():
            out.append(ch)
        else:
            out.append(_escape_char(ch))
    return "".join(out)


def py_comment(s: str) -> str:
    return _visible(s, keep_newline=False)


def c_comment(s: str, continuation: str = "\n * ") -> str:
    t = _visible(s, keep_newline=True)
    t = re.sub(r"\*(?=/)", "* ", t)
    t = re.sub(r"/(?=\*)", "/ ", t)
    t = re.sub(r"\?(?=\?)", "? ", t)
    return t.replace("\n", continuation)


def xml_comment(s: str) -> str:
    t = _visible(s, keep_newline=False)
    t = re.sub(r"-(?=-)", "- ", t)
    return t + " " if t.endswith("-") else t


def shell_word(s: str) -> str:
    return shlex.quote(str(s))


FILTERS = {"py_docstring": py_docstring, "py_comment": py_comment, "c_comment": c_comment,
           "xml_comment": xml_comment, "shell_word": shell_word}
