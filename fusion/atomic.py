"""Atomic file writes: the one way every part of sonarsift writes a file.

A file is written to a temporary file in the destination folder, flushed and
synced, given the permissions an ordinary ``open()`` would give it
(``0o666`` minus the process umask, so 0644 under the usual umask 022), and
then ``os.replace``'d over the target: atomic on POSIX and Windows, so a
crash or an error leaves the old file or the new one, never half of one, and
never a temporary file.
"""

from __future__ import annotations

import contextlib
import os
import tempfile
from collections.abc import Iterator, Sequence
from pathlib import Path
from typing import IO

__all__ = ["atomic_file", "atomic_write", "atomic_write_many", "file_mode"]


def _umask() -> int:
    """Return the process umask, read without changing it where the system allows."""
    try:  # Linux >= 4.7 reports it; reading it there changes nothing.
        with open("/proc/self/status", encoding="ascii") as fh:
            for line in fh:
                if line.startswith("Umask:"):
                    return int(line.split()[1], 8)
    except (OSError, ValueError):
        pass
    # Elsewhere the only portable read is set-and-restore (a moment, at write time).
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


def file_mode() -> int:
    """Permission bits a finished file gets: ``0o666 & ~umask`` (0644 under umask 022)."""
    return 0o666 & ~_umask()


def _check_folder(path: Path) -> None:
    if not path.parent.is_dir():
        raise ValueError(f"cannot write {path}: folder {path.parent} does not exist")


def _temp_in(path: Path) -> tuple[int, Path]:
    # In the destination folder, so os.replace is a rename within one file
    # system (atomic), never a copy.
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    return fd, Path(tmp)


@contextlib.contextmanager
def atomic_file(path: str | os.PathLike) -> Iterator[IO[bytes]]:
    """Yield a binary file that replaces ``path`` only if the ``with`` block succeeds.

    Raises
    ------
    ValueError
        If the destination folder does not exist.
    """
    path = Path(path)
    _check_folder(path)
    fd, tmp = _temp_in(path)
    try:
        with os.fdopen(fd, "wb") as fh:
            yield fh
            fh.flush()
            os.fsync(fh.fileno())
        os.chmod(tmp, file_mode())
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(FileNotFoundError):
            tmp.unlink()
        raise


def atomic_write(path: str | os.PathLike, data: bytes | str) -> None:
    """Write ``data`` (``str`` as UTF-8) to ``path`` atomically."""
    with atomic_file(path) as fh:
        fh.write(data.encode("utf-8") if isinstance(data, str) else data)


def atomic_write_many(items: Sequence[tuple[str | os.PathLike, bytes]]) -> None:
    """Write several files so that an error leaves no temporary file and no new file.

    Every file is written to its temporary first; only then are they renamed
    into place, in order. If a rename fails, the files this call created
    (that did not exist before) are taken out again, so a pair such as a
    nav2 image and its YAML never appears half-written.
    """
    paths = [Path(p) for p, _ in items]
    for p in paths:
        _check_folder(p)
    existed = [p.exists() for p in paths]
    temps: list[Path] = []
    done = 0
    try:
        mode = file_mode()
        for path, (_, data) in zip(paths, items, strict=True):
            fd, tmp = _temp_in(path)
            temps.append(tmp)
            with os.fdopen(fd, "wb") as fh:
                fh.write(data)
                fh.flush()
                os.fsync(fh.fileno())
            os.chmod(tmp, mode)
        for tmp, path in zip(temps, paths, strict=True):
            os.replace(tmp, path)
            done += 1
    except BaseException:
        for path, was in zip(paths[:done], existed[:done], strict=True):
            if not was:
                with contextlib.suppress(FileNotFoundError):
                    path.unlink()
        raise
    finally:
        for tmp in temps:
            with contextlib.suppress(FileNotFoundError):
                tmp.unlink()
