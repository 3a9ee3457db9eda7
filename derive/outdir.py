"""The output folder <out>/<module>/: what the generator may replace, one writer at a time.

The generator replaces generated/<module>/ whole (derive.generate.write_atomically). It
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
