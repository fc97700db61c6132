"""Who may touch a file in a recordings folder: its creator while it lives, anyone else only after.

A recorder's ``<id>.mcap.partial`` and a relabel's ``<id>.mcap.relabel`` are work in progress. Their
creator holds an exclusive ``flock`` on them from the instant they appear under their name until
they are renamed into place or unlinked, and only then lets go. Anyone else who wants to act on such
a file (recovering it, removing it, reporting it) first ``claim``\\ s it: a non-blocking try-lock that
fails while the creator lives. The kernel drops a killed process's locks, so a crashed recorder's
partial becomes claimable at once, with no timeouts and no pid files.

Two races make the details matter. A file created with plain ``open`` exists, unlocked, for the
instant before its ``flock``; ``create_locked`` locks a file under a hidden temporary name and only
then links it under its real name, so it is never visible there unlocked. And a claimer may open a
path just before its creator renames or unlinks it and get the lock on the inode after the creator
let go; ``claim`` therefore checks that the path still names the inode it locked.
"""

from __future__ import annotations

import contextlib
import fcntl
import os
import secrets
from collections.abc import Iterator
from pathlib import Path
from typing import BinaryIO


def create_locked(path: Path) -> BinaryIO:
    """A new file at ``path`` (FileExistsError if there is one), locked before anyone can see it.

    A hidden, unique temporary name is created and locked, hard-linked to ``path`` (atomic, and it
    refuses to replace a file) and removed. A process killed between the first and the last step
    leaves an empty hidden file that nothing reads.
    """
    tmp = path.with_name(f".{path.name}.{os.getpid()}.{secrets.token_hex(4)}")
    fh = open(tmp, "xb")  # noqa: SIM115 -- returned to the caller, who closes it
    try:
        fcntl.flock(fh.fileno(), fcntl.LOCK_EX | fcntl.LOCK_NB)
        os.link(tmp, path)
    except FileExistsError:
        fh.close()
        raise FileExistsError(f"{path} already exists") from None
    except BaseException:
        fh.close()
        raise
    finally:
        tmp.unlink()
    return fh


@contextlib.contextmanager
def claim(path: Path) -> Iterator[BinaryIO | None]:
    """Hold ``path``'s lock for the ``with`` block and yield its open file, or yield None when a live
    process holds it or the path no longer names the file we opened (renamed, unlinked, replaced)."""
    try:
        fh = open(path, "rb")  # noqa: SIM115 -- closed below
    except FileNotFoundError:
        yield None
        return
    with fh:
        try:
            fcntl.flock(fh.fileno(), fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            yield None
            return
        yield fh if _same_file(fh, path) else None


def _same_file(fh: BinaryIO, path: Path) -> bool:
    try:
        now = os.stat(path, follow_symlinks=False)
    except FileNotFoundError:
        return False
    mine = os.fstat(fh.fileno())
    return (now.st_dev, now.st_ino) == (mine.st_dev, mine.st_ino)
