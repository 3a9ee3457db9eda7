"""The output folder <out>/<module>/: what the generator may replace, one writer at a time,
and the atomic replacement itself (the generator's filesystem I/O).

The generator replaces generated/<module>/ whole (write_atomically). It
refuses, before any work, a folder it must not replace:

* a symbolic link (replacing it would drop the link and leave its target stale);
* a plain file, or anything that is not a folder;
* a folder holding files it did not write (not listed in its manifest.json, or no
  manifest.json at all): they would be deleted by the replacement. The message lists
  them (capped); move them out, or pass another --out.

`lock(out_root)` holds an exclusive advisory lock (flock) on the output root folder itself
while a writer checks and replaces <module>/: simultaneous first-time writers take turns
instead of racing each other's rename (ENOTEMPTY). No lock file is left behind.
"""
from __future__ import annotations

import contextlib
import json
import os
import shutil
import sys
import tempfile
from pathlib import Path

from .safe_io import capped


def replace_problem(out_dir: Path, *owned: str) -> str | None:
    """Why out_dir must not be replaced by a freshly generated folder, or None. `owned`: the
    names besides the manifest's files that the toolchain itself keeps there (the
    fingerprint stamp, the C backend's uncommitted build folder)."""
    p = Path(out_dir)
    if p.is_symlink():
        return (f"{p} is a symbolic link (to {os.readlink(p)}); the generator replaces "
                "the folder whole and does not follow or replace links: remove the link, or "
                "pass --out <the folder the link points into>")
    if not p.exists():
        return None
    if not p.is_dir():
        return (f"{p} is a file, not a generated folder; move it away (the generator writes "
                "a folder of that name)")
    names = sorted(os.listdir(p))
    if not names:
        return None
    try:
        known = set(json.loads((p / "manifest.json").read_text(encoding="utf-8"))["files"])
    except (OSError, ValueError, KeyError, TypeError):
        return (f"{p} is not a generated folder (no readable manifest.json) and holds "
                f"{capped(names)}; regeneration would delete them: move them out, or pass "
                "another --out")
    extra = [n for n in names if n not in known and n not in (*owned, "manifest.json")]
    if extra:
        return (f"{p} holds file(s) the generator did not write: {capped(extra)}; "
                "regeneration replaces the folder whole and would delete them: move them "
                "out first")
    return None


@contextlib.contextmanager
def lock(out_root: Path):
    """An exclusive flock on the folder out_root (created if missing) for the block.
    Where folders cannot be locked (not POSIX), the block runs unlocked."""
    Path(out_root).mkdir(parents=True, exist_ok=True)
    try:
        import fcntl
    except ImportError:              # not POSIX
        yield
        return
    fd = os.open(out_root, os.O_RDONLY | getattr(os, "O_DIRECTORY", 0))
    try:
        try:
            fcntl.flock(fd, fcntl.LOCK_EX)
        except OSError:              # a filesystem without flock: unlocked
            pass
        yield
    finally:
        os.close(fd)                 # releases the lock


class OverwriteError(Exception):
    """The output folder must not be replaced (see replace_problem)."""


_RENAME_EXCHANGE = 2      # linux/fs.h
_AT_FDCWD = -100
_renameat2 = None         # the libc function, False when this system has none


def exchange(a: Path, b: Path) -> bool:
    """Atomically swap the directory entries a and b (Linux renameat2 RENAME_EXCHANGE):
    every lookup of either path sees one of the two complete folders, never none.
    Returns False, having done nothing, where the exchange is not available (not Linux,
    glibc < 2.28, kernel < 3.15, or a filesystem without it); raises OSError otherwise."""
    global _renameat2
    if _renameat2 is None:
        _renameat2 = False
        if sys.platform.startswith("linux"):
            import ctypes
            try:
                fn = ctypes.CDLL(None, use_errno=True).renameat2
                fn.argtypes = [ctypes.c_int, ctypes.c_char_p, ctypes.c_int, ctypes.c_char_p,
                               ctypes.c_uint]
                fn.restype = ctypes.c_int
                _renameat2 = fn
            except (AttributeError, OSError):
                pass
    if not _renameat2:
        return False
    import ctypes
    import errno
    if _renameat2(_AT_FDCWD, os.fsencode(a), _AT_FDCWD, os.fsencode(b), _RENAME_EXCHANGE) == 0:
        return True
    err = ctypes.get_errno()
    if err in (errno.ENOSYS, errno.EINVAL, errno.ENOTSUP, errno.EOPNOTSUPP):
        return False
    raise OSError(err, os.strerror(err), str(b))


def write_atomically(out_dir: Path, files: dict) -> None:
    """Replace out_dir by a directory holding exactly `files`, atomically.

    The files are written to a new folder beside out_dir, which then takes out_dir's
    place: by one rename when out_dir does not exist yet, else by one atomic exchange
    (renameat2 RENAME_EXCHANGE), after which the old folder is removed. A reader polling
    out_dir/<file> always finds the complete old or the complete new file. Where the
    exchange is not available, two renames (out_dir aside, the new one in) leave a gap of
    microseconds in which out_dir is missing."""
    out_dir.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{out_dir.name}.new-", dir=out_dir.parent))
    os.chmod(tmp, 0o755)
    try:
        for name, text in files.items():
            with open(tmp / name, "w", encoding="utf-8", newline="\n") as fh:
                fh.write(text)
        if not os.path.lexists(out_dir):
            os.rename(tmp, out_dir)               # nothing to replace: one rename
            return
        if out_dir.is_dir() and not out_dir.is_symlink() and exchange(tmp, out_dir):
            shutil.rmtree(tmp, ignore_errors=True)  # tmp now holds the old folder
            return
        old = Path(tempfile.mkdtemp(prefix=f".{out_dir.name}.old-", dir=out_dir.parent))
        old.rmdir()
        os.replace(out_dir, old)
        try:
            os.replace(tmp, out_dir)
        except BaseException:                     # also Ctrl-C: put the old folder back
            os.replace(old, out_dir)
            raise
        shutil.rmtree(old, ignore_errors=True)
    finally:
        if tmp.exists():
            shutil.rmtree(tmp, ignore_errors=True)


def write_output(out_dir: Path, files: dict, owned: tuple = ()) -> None:
    """write_atomically under the output root's lock: simultaneous writers, first-time
    ones too, take turns; the folder is checked again under the lock (replace_problem, with
    `owned`: the names besides the manifest's files the toolchain keeps there)."""
    with lock(out_dir.parent):
        why = replace_problem(out_dir, *owned)
        if why:
            raise OverwriteError(why)
        write_atomically(out_dir, files)
