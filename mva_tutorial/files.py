"""The package's one way of writing a file: atomically (a temporary file in the same folder,
then ``os.replace``), with the umask's mode, and with a full disk named as such
(:class:`DiskFullError`, one line: ``no space left on MOUNT while writing PATH``). Every
writer of the package (the dataset, checkpoints, results, notebooks, the site) goes through
:func:`atomic_write` or :func:`atomic_write_text`.
"""

from __future__ import annotations

import contextlib
import errno
import os
import shutil
import tempfile
from collections.abc import Callable
from pathlib import Path


def umask_mode() -> int:
    """The mode a new file gets under the process's umask (``0o666 & ~umask``), e.g. 0o644.

    ``tempfile.mkstemp`` makes 0600 files; a dataset cache, a checkpoint or a student's notebook
    shared by a course's users must be readable by them, so every atomic write applies this.
    """
    mask = os.umask(0)
    os.umask(mask)
    return 0o666 & ~mask


class DiskFullError(OSError):
    """No space left on the file system that holds ``filename``: its message is the one line
    every command prints, ``no space left on MOUNT while writing PATH``."""

    def __init__(self, path: str | os.PathLike):
        path = Path(path)
        super().__init__(errno.ENOSPC, "No space left on device", str(path))

    def __str__(self) -> str:
        return f"no space left on {mount_point(self.filename)} while writing {self.filename}"


def mount_point(path: str | os.PathLike) -> str:
    """The mount point of the file system that holds ``path`` (or would: the nearest existing
    parent is asked)."""
    p = Path(path).absolute()
    while not p.exists() and p != p.parent:
        p = p.parent
    while not os.path.ismount(p) and p != p.parent:
        p = p.parent
    return str(p)


def disk_full(path: str | os.PathLike, error: BaseException) -> bool:
    """Whether ``error`` (raised while writing ``path``) means a full file system: ENOSPC
    (or EDQUOT), or a write error of a library that drops the errno (torch's "unexpected pos")
    on a file system with less than 1 MiB free."""
    if isinstance(error, OSError) and error.errno in (errno.ENOSPC, errno.EDQUOT):
        return True
    if isinstance(error, (OSError, RuntimeError)):
        try:
            return shutil.disk_usage(mount_point(path)).free < 2 ** 20
        except OSError:
            return False
    return False


@contextlib.contextmanager
def name_disk_full(path: str | os.PathLike):
    """Turn a full file system while writing ``path`` into :class:`DiskFullError`."""
    try:
        yield
    except DiskFullError:
        raise
    except (OSError, RuntimeError) as e:
        if disk_full(path, e):
            raise DiskFullError(path) from e
        raise


def atomic_write(path: str | os.PathLike, write: Callable[[str], None], suffix: str = ".tmp"
                 ) -> Path:
    """Write ``path`` through ``write(tmp_path)`` on a temporary file in the same folder, then
    ``os.replace``: an interrupted or failed write never leaves a truncated ``path`` (the old
    file, if any, stays whole) and never leaves the temporary file behind. The new file gets
    the umask's mode (:func:`umask_mode`), not mkstemp's 0600.

    ``suffix`` is the temporary file's ending (``np.savez`` appends ``.npz`` unless the name
    already ends so). Returns ``Path(path)``.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    with name_disk_full(path):
        fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=suffix)
    os.close(fd)
    try:
        with name_disk_full(path):
            write(tmp)
        os.chmod(tmp, umask_mode())
        os.replace(tmp, path)
    finally:
        if os.path.exists(tmp):
            os.remove(tmp)
    return path


def atomic_write_text(path: str | os.PathLike, text: str) -> Path:
    """:func:`atomic_write` of a UTF-8 text file (newlines written as given)."""
    def write(tmp: str) -> None:
        with open(tmp, "w", encoding="utf-8", newline="") as f:
            f.write(text)
    return atomic_write(path, write)
