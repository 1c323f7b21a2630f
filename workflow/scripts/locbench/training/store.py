"""Byte-reproducible .npz files (the trained model is a Snakemake file target).

``numpy.savez`` stamps every zip member with the current time, so two identical trainings
would give different bytes. Here every member gets the fixed zip epoch (1980-01-01 00:00),
fixed permissions, no compression, and the members are written in sorted name order: equal
arrays give equal bytes. ``numpy.load`` reads the files as usual.
"""
from __future__ import annotations

import io
import os
import zipfile

import numpy as np

from ..io_utils import atomic_path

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


def read_npz(path: str | os.PathLike, what: str) -> dict[str, np.ndarray]:
    """Every array of an .npz; FileNotFoundError / ValueError naming ``path`` and ``what``."""
    if not os.path.isfile(path):
        raise FileNotFoundError(f"{path}: {what} not found")
    try:
        with np.load(path, allow_pickle=False) as data:
            return {k: data[k] for k in data.files}
    except (OSError, ValueError, zipfile.BadZipFile, EOFError) as error:
        raise ValueError(f"{path}: not a readable {what} (.npz): {error}") from error
