"""A full file system for the tests of "a full disk is one line": a 64 KiB tmpfs mounted in a
temporary folder and filled to the last byte (skipped where this process cannot mount one)."""

import contextlib
import os
import subprocess
from pathlib import Path

import pytest


@contextlib.contextmanager
def full_tmpfs(tmp_path: Path, fill: bool = True):
    """Yield a folder on a 64 KiB tmpfs, with no free byte left when ``fill``; unmount it
    afterwards."""
    full = tmp_path / "full"
    full.mkdir()
    mounted = subprocess.run(["mount", "-t", "tmpfs", "-o", "size=64k", "tmpfs", str(full)],
                             capture_output=True)
    if mounted.returncode != 0:
        pytest.skip(f"cannot mount a tmpfs here: {mounted.stderr.decode()[:200]}")
    try:
        with open(full / "ballast" if fill else os.devnull, "wb", buffering=0) as f:
            for size in (4096, 1) if fill else ():  # pages, then the last bytes
                try:
                    while True:
                        f.write(b"\0" * size)
                except OSError:
                    pass
        yield full
    finally:
        subprocess.run(["umount", str(full)], check=False)


def last_line(text: str) -> str:
    """The last non-empty line of a command's output (progress bars' carriage returns split)."""
    lines = [x for x in text.replace("\r", "\n").splitlines() if x.strip()]
    return lines[-1] if lines else ""
