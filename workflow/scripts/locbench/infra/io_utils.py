"""Atomic file output: a killed job never leaves a complete-looking partial file; byte-reproducible
.npz files.

Every writer in the library writes to a temporary file in the destination folder and renames it
into place (``os.replace`` is atomic on POSIX within one file system).
"""
from __future__ import annotations

import contextlib
import io
import os
import tempfile
import zipfile
from pathlib import Path

import numpy as np


@contextlib.contextmanager
def atomic_path(path: str | os.PathLike):
    """Yield a temporary path beside ``path``; rename it to ``path`` only if the block succeeds."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".part", dir=path.parent)
    os.close(fd)
    # mkstemp creates the file 0600; give it the mode an ordinary open() would (0666 - umask).
    umask = os.umask(0)
    os.umask(umask)
    os.chmod(tmp, 0o666 & ~umask)
    try:
        yield Path(tmp)
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(FileNotFoundError):
            os.remove(tmp)
        raise


def atomic_write_text(path: str | os.PathLike, text: str) -> None:
    with atomic_path(path) as tmp:
        tmp.write_text(text)


def replace_directory(tmp: str | os.PathLike, folder: str | os.PathLike) -> None:
    """Move a fully written folder ``tmp`` to ``folder``, replacing an existing one.

    A folder cannot be renamed over a non-empty one: the old folder is moved aside first and
    deleted after, so that ``folder`` is at every moment either the old or the new version.
    """
    import shutil

    tmp, folder = Path(tmp), Path(folder)
    if folder.exists():
        old = Path(tempfile.mkdtemp(prefix=f".{folder.name}.", suffix=".old", dir=folder.parent))
        os.replace(folder, old / folder.name)
        os.replace(tmp, folder)
        shutil.rmtree(old, ignore_errors=True)
    else:
        os.replace(tmp, folder)


# Byte-reproducible .npz files: ``numpy.savez`` stamps every zip member with the current time,
# so two identical fits or trainings would give different bytes. Here every member gets the
# fixed zip epoch (1980-01-01 00:00), fixed permissions, no compression, and the members are
# written in sorted name order: equal arrays give equal bytes.
_EPOCH = (1980, 1, 1, 0, 0, 0)


def write_npz(path: str | os.PathLike, arrays: dict[str, np.ndarray]) -> None:
    """Write ``arrays`` (no object arrays) to ``path`` atomically, deterministically."""
    with atomic_path(path) as tmp, zipfile.ZipFile(tmp, "w", zipfile.ZIP_STORED,
                                                   allowZip64=True) as archive:
        for name in sorted(arrays):
            array = np.asarray(arrays[name])
            if array.dtype == object:
                raise ValueError(f"{path}: array {name!r} has dtype object; store strings as "
                                 "numpy unicode arrays")
            buffer = io.BytesIO()
            # (not ascontiguousarray: it turns a 0-d array into a 1-d one)
            np.lib.format.write_array(buffer, np.array(array, order="C", copy=True),
                                      allow_pickle=False)
            info = zipfile.ZipInfo(f"{name}.npy", date_time=_EPOCH)
            info.compress_type = zipfile.ZIP_STORED
            info.external_attr = 0o644 << 16
            info.create_system = 3  # "Unix", whatever the host, for identical headers
            archive.writestr(info, buffer.getvalue())
