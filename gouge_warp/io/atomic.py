"""Atomic file writes: a reader (or a restarted run) sees the old file or the new one, never half.

The recipe: write to a temporary file in the *same folder* (os.replace is atomic only within
one file system), flush and fsync it, os.replace it over the target, then fsync the folder so
that the rename itself survives a power cut. A writer killed at any point leaves the previous
file untouched and, at worst, a stray temporary file whose name starts with ``.tmp-``
(ignored by every reader of the run folder, removed by :func:`remove_stale_temporaries`).
"""

from __future__ import annotations

import os
import tempfile
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

TMP_PREFIX = ".tmp-"


def _umask() -> int:
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


def fsync_path(path: str | os.PathLike) -> None:
    """Flush a file's (or a folder's) data to disk."""
    flags = os.O_RDONLY | getattr(os, "O_DIRECTORY", 0) if os.path.isdir(path) else os.O_RDONLY
    fd = os.open(path, flags)
    try:
        os.fsync(fd)
    except OSError:
        pass  # some file systems refuse fsync on folders; the rename is still atomic
    finally:
        os.close(fd)


@contextmanager
def atomic_path(path: str | os.PathLike) -> Iterator[Path]:
    """Yield a temporary path next to ``path``; on a clean exit it replaces ``path`` atomically.

    The temporary path keeps the target's suffix, so writers that pick a format from the file
    extension (pyvista, h5py) work unchanged. On an exception the temporary file is removed and
    ``path`` is left as it was.
    """
    target = Path(path)
    target.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=TMP_PREFIX + target.stem + "-", suffix=target.suffix, dir=target.parent)
    os.close(fd)
    tmp_path = Path(tmp)
    os.chmod(tmp_path, 0o666 & ~_umask())  # mkstemp's 0600 would make run files private
    try:
        yield tmp_path
        fsync_path(tmp_path)
        os.replace(tmp_path, target)
    except BaseException:
        tmp_path.unlink(missing_ok=True)
        raise
    fsync_path(target.parent)


def atomic_write_bytes(path: str | os.PathLike, data: bytes) -> None:
    """Write ``data`` to ``path`` atomically."""
    with atomic_path(path) as tmp:
        with open(tmp, "wb") as f:
            f.write(data)


def atomic_write_text(path: str | os.PathLike, text: str) -> None:
    """Write UTF-8 ``text`` to ``path`` atomically."""
    atomic_write_bytes(path, text.encode("utf-8"))


def atomic_write_csv(path: str | os.PathLike, rows) -> None:
    """Write ``rows`` (sequences of cells, the header first) as a CSV file, atomically: the whole
    table is formatted before the file is touched, so a failure in any row leaves the old one."""
    import csv
    import io

    buf = io.StringIO(newline="")
    w = csv.writer(buf)
    for row in rows:
        w.writerow(row)
    atomic_write_text(path, buf.getvalue())


def remove_stale_temporaries(folder: str | os.PathLike) -> list[Path]:
    """Delete temporary files left in ``folder`` by a writer that was killed; return them."""
    gone = []
    for p in Path(folder).glob(TMP_PREFIX + "*"):
        if p.is_file():
            p.unlink(missing_ok=True)
            gone.append(p)
    return gone
