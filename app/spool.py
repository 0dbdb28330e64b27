"""A private directory through which large bodies and results pass between processes.

Copying tens or hundreds of megabytes into or out of a Python object holds the GIL, and with it
the event loop, for 50-150 ms; handing over a file path costs nothing, and ``os.read`` of a whole
file into a new ``bytes`` runs with the GIL released.
"""

from __future__ import annotations

import itertools
import os
import shutil
import tempfile
from pathlib import Path

__all__ = ["Spool", "read_whole_file"]


class Spool:
    """Creates its directory on construction; ``close`` removes it with everything left in it."""

    def __init__(self) -> None:
        self.root = Path(tempfile.mkdtemp(prefix="gyrodrift-spool-"))
        self._names = itertools.count()

    def new_path(self, suffix: str) -> Path:
        return self.root / f"{os.getpid()}-{next(self._names)}{suffix}"

    @staticmethod
    def remove(*paths: Path | str | None) -> None:
        for path in paths:
            if path is not None:
                Path(path).unlink(missing_ok=True)

    def close(self) -> None:
        shutil.rmtree(self.root, ignore_errors=True)


def read_whole_file(path: str, size: int) -> bytes:
    """The file's ``size`` bytes (run it in a thread: the kernel copies with the GIL released)."""
    fd = os.open(path, os.O_RDONLY)
    try:
        data = os.read(fd, size)
        if len(data) == size:
            return data
        parts = [data]
        got = len(data)
        while got < size:
            part = os.read(fd, size - got)
            if not part:
                raise OSError(f"{path}: {got} of {size} bytes")
            parts.append(part)
            got += len(part)
        return b"".join(parts)
    finally:
        os.close(fd)
