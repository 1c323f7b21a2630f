"""The training's .npz files: byte-reproducible writes (io_utils.write_npz: the trained model is
a Snakemake file target) and reads that name the file."""
from __future__ import annotations

import os
import zipfile

import numpy as np

from ...infra.io_utils import write_npz  # noqa: F401  (the training's model files)


def read_npz(path: str | os.PathLike, what: str) -> dict[str, np.ndarray]:
    """Every array of an .npz; FileNotFoundError / ValueError naming ``path`` and ``what``."""
    if not os.path.isfile(path):
        raise FileNotFoundError(f"{path}: {what} not found")
    try:
        with np.load(path, allow_pickle=False) as data:
            return {k: data[k] for k in data.files}
    except (OSError, ValueError, zipfile.BadZipFile, EOFError) as error:
        raise ValueError(f"{path}: not a readable {what} (.npz): {error}") from error
