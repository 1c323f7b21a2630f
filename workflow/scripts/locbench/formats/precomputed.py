"""Global descriptors computed by another tool: how DELG, MegaLoc, SALAD, BoQ ... plug in.

``read_precomputed_descriptors`` reads these layouts (``layout="auto"`` tells them apart):

- ``kapture``: kapture global features, a table ``global_features.txt`` (``name, dtype, dsize,
  metric_type``) and one raw little-endian ``<image_path>.gfeat`` (1 x dsize) per image, or
  those files in ``global_features.tar`` beside the table. ``path`` is the type folder itself,
  or a dataset folder with ``global_features/<type>/global_features/`` (kapture-localization's
  pipelines, kapture's dataset downloader: one folder for mapping and query images), or a
  kapture holding ``reconstruction/global_features/<type>/`` (e.g. map_plus_query), or a dataset
  folder whose ``mapping/`` and ``query/`` kaptures each hold theirs. ``feature_type`` names
  the type where there are several.
- ``locbench``: this workflow's HDF5 file (groups ``mapping`` and ``query`` with ``names`` and
  ``descriptors``).
- ``hloc``: hloc's global-features HDF5 file, one group per image name (nested where the name
  has '/') holding a ``global_descriptor`` dataset of size D (see locbench.formats.hloc).
  Mapping and query images may be in one file or, with ``query_path``, in two.
- ``vpr-methods-evaluation``: the folder where VPR-methods-evaluation's ``main.py
  --save_descriptors`` saved ``database_descriptors.npy`` and ``queries_descriptors.npy``
  (float32, one row per image). The files hold no names: rows follow the order in which that
  tool lists the images of its ``--database_folder`` and ``--queries_folder`` (the lines of
  ``<folder>_images_paths.txt`` if that file exists, else the sorted recursive glob of .jpg,
  .jpeg and .png files), so those two folders must be given (``vpr_database_folder``,
  ``vpr_queries_folder``); an image's name is its path relative to its folder.

Rows are L2-normalised on import (retrieval uses dot products).
"""
from __future__ import annotations

import glob
import os
from pathlib import Path

import h5py
import numpy as np

from .features_io import FeatureFileError, normalised_global_descriptors
from .hloc import read_hloc_global_descriptors
from .kapture_features import FeatureFolder, feature_types, find_feature_folder

LAYOUTS = ("auto", "kapture", "locbench", "hloc", "vpr-methods-evaluation")
VPR_FILES = ("database_descriptors.npy", "queries_descriptors.npy")
VPR_EXTENSIONS = (".jpg", ".jpeg", ".png")


# -- kapture ----------------------------------------------------------------------------------

def _read_global_folder(folder: FeatureFolder, names: list[str]) -> np.ndarray:
    """Rows of ``names`` from one kapture global-features folder (files or tar)."""
    dtype, dsize = folder.dtype_and_size()
    out = np.empty((len(names), dsize), np.float32)
    for i, name in enumerate(names):
        values = folder.read_array(name, dtype, dsize)
        if values is None:
            raise FeatureFileError(f"{folder.where}: no global feature for image {name!r} "
                                   f"(expected {name}.gfeat)")
        if values.shape[0] != 1:
            raise FeatureFileError(f"{folder.path_of(name + '.gfeat')}: {values.size} values, "
                                   f"expected dsize = {dsize}")
        out[i] = values[0]
    return out


def _kapture_folder(root: Path, feature_type: str | None) -> FeatureFolder | None:
    try:
        return find_feature_folder(root, "global_features", feature_type)
    except FeatureFileError as error:
        raise FeatureFileError(f"{error} with the descriptor's 'type' key") from error


def _read_kapture(path: Path, mapping_names, query_names, feature_type):
    folder = _kapture_folder(path, feature_type)
    if folder is not None:
        # One folder for mapping and query images alike.
        with folder:
            return _read_global_folder(folder, mapping_names), \
                _read_global_folder(folder, query_names)
    rows = []
    for role, names in (("mapping", mapping_names), ("query", query_names)):
        kapture_root = path / role
        role_folder = _kapture_folder(kapture_root, feature_type) if kapture_root.is_dir() else None
        if role_folder is None:
            types = sorted(set(feature_types(path, "global_features"))
                           | set(feature_types(kapture_root, "global_features")))
            raise FeatureFileError(
                f"{path}: no kapture global features"
                f"{f' of type {feature_type!r}' if feature_type else ''} for the {role} images "
                f"(looked for global_features.txt there, in global_features/<type>/"
                f"global_features/, reconstruction/global_features/<type>/ and "
                f"{role}/reconstruction/global_features/<type>/; types found: "
                f"{', '.join(types) or 'none'})")
        with role_folder:
            rows.append(_read_global_folder(role_folder, names))
    return rows[0], rows[1]


# -- HDF5 -------------------------------------------------------------------------------------

def _h5_layout(path: Path) -> str:
    try:
        with h5py.File(path, "r") as h5:
            if all(role in h5 and isinstance(h5[role], h5py.Group) and "names" in h5[role]
                   and "descriptors" in h5[role] for role in ("mapping", "query")):
                return "locbench"
            found = []

            def visit(name, obj):
                if isinstance(obj, h5py.Dataset) and name.split("/")[-1] == "global_descriptor":
                    found.append(name)
                    return True  # one is enough
                return None

            h5.visititems(visit)
            if found:
                return "hloc"
    except OSError as error:
        raise FeatureFileError(f"{path}: not a readable HDF5 file: {error}") from error
    raise FeatureFileError(f"{path}: neither this workflow's global descriptor layout (groups "
                           "mapping and query with names and descriptors) nor hloc's (a group per "
                           "image with a global_descriptor dataset)")


def _read_locbench(path: Path, role: str, names: list[str]) -> np.ndarray:
    with h5py.File(path, "r") as h5:
        if role not in h5 or "names" not in h5[role]:
            raise FeatureFileError(f"{path}: no group {role!r} with names and descriptors")
        stored = [n.decode() if isinstance(n, bytes) else n for n in h5[role]["names"][()]]
        index = {n: i for i, n in enumerate(stored)}
        desc = h5[role]["descriptors"][()]
        missing = [n for n in names if n not in index]
        if missing:
            raise FeatureFileError(f"{path}: no global descriptor for {role} image "
                                   f"{missing[0]!r} ({len(missing)} missing)")
        return desc[[index[n] for n in names]].reshape(len(names), -1)


# -- VPR-methods-evaluation -------------------------------------------------------------------

def vpr_methods_image_names(folder: str | os.PathLike) -> list[str]:
    """Image names (relative to ``folder``) in the row order of VPR-methods-evaluation's files.

    That tool (test_dataset.read_images_paths) takes the lines of ``<folder>_images_paths.txt``
    when that file exists, else ``sorted(glob(folder + "/**/*", recursive=True))`` keeping files
    whose extension, lower-cased, is .jpg, .jpeg or .png.
    """
    folder = str(folder).rstrip("/")
    if not os.path.isdir(folder):
        raise FeatureFileError(f"{folder}: image folder not found (the --database_folder or "
                               "--queries_folder given to VPR-methods-evaluation)")
    listing = folder + "_images_paths.txt"
    if os.path.exists(listing):
        with open(listing, encoding="utf-8") as f:
            return [line for line in f.read().splitlines()]
    paths = sorted(glob.glob(f"{glob.escape(folder)}/**/*", recursive=True))
    return [os.path.relpath(p, folder).replace(os.sep, "/") for p in paths
            if os.path.isfile(p) and os.path.splitext(p)[1].lower() in VPR_EXTENSIONS]


def _read_vpr(path: Path, role: str, names: list[str], folder) -> np.ndarray:
    file = path / VPR_FILES[0 if role == "mapping" else 1]
    option = "vpr_database_folder" if role == "mapping" else "vpr_queries_folder"
    if folder is None:
        raise FeatureFileError(f"{file}: VPR-methods-evaluation saves no image names; give the "
                               f"folder whose images it described ({option}) to know its row "
                               "order")
    try:
        values = np.load(file, allow_pickle=False)
    except (OSError, ValueError) as error:
        raise FeatureFileError(f"{file}: not a readable .npy array: {error}") from error
    order = vpr_methods_image_names(folder)
    if values.ndim != 2 or len(values) != len(order):
        raise FeatureFileError(f"{file}: shape {values.shape}, but {folder} lists {len(order)} "
                               "images; expected one row per image")
    index = {n: i for i, n in enumerate(order)}
    missing = [n for n in names if n not in index]
    if missing:
        raise FeatureFileError(f"{file}: no global descriptor for {role} image {missing[0]!r}: "
                               f"{folder} has no such image ({len(missing)} missing)")
    return values[[index[n] for n in names]]


# -- entry point ------------------------------------------------------------------------------

def detect_layout(path: str | os.PathLike) -> str:
    """'locbench', 'hloc', 'vpr-methods-evaluation' or 'kapture' for an existing path."""
    path = Path(path)
    if path.is_file():
        return _h5_layout(path)
    if all((path / f).is_file() for f in VPR_FILES):
        return "vpr-methods-evaluation"
    return "kapture"


def read_precomputed_descriptors(path: str | os.PathLike, mapping_names: list[str],
                                 query_names: list[str], feature_type: str | None = None,
                                 layout: str = "auto", query_path: str | os.PathLike | None = None,
                                 vpr_database_folder: str | os.PathLike | None = None,
                                 vpr_queries_folder: str | os.PathLike | None = None
                                 ) -> tuple[np.ndarray, np.ndarray]:
    """(mapping (N, D), query (Q, D)) L2-normalised float32, in the order of the names given.

    ``query_path``: a second file or folder for the query images (hloc runs that wrote the
    database and the queries apart); its layout is detected on its own.
    """
    path = Path(path)
    if layout not in LAYOUTS:
        raise FeatureFileError(f"{path}: unknown layout {layout!r}; known: {', '.join(LAYOUTS)}")
    if not path.exists():
        raise FeatureFileError(f"{path}: precomputed global descriptors not found")
    if query_path is not None:
        mapping = _read_one(path, layout, "mapping", mapping_names, feature_type,
                            vpr_database_folder, vpr_queries_folder)
        query_path = Path(query_path)
        if not query_path.exists():
            raise FeatureFileError(f"{query_path}: precomputed query descriptors not found")
        query = _read_one(query_path, layout, "query", query_names, feature_type,
                          vpr_database_folder, vpr_queries_folder)
    else:
        kind = detect_layout(path) if layout == "auto" else layout
        if kind == "kapture":
            mapping, query = _read_kapture(path, mapping_names, query_names, feature_type)
        else:
            mapping = _read_one(path, kind, "mapping", mapping_names, feature_type,
                                vpr_database_folder, vpr_queries_folder)
            query = _read_one(path, kind, "query", query_names, feature_type,
                              vpr_database_folder, vpr_queries_folder)
    return normalised_global_descriptors(mapping, query, str(path),
                                         str(query_path) if query_path is not None else None)


def _read_one(path: Path, layout: str, role: str, names: list[str], feature_type,
              vpr_database_folder, vpr_queries_folder) -> np.ndarray:
    kind = detect_layout(path) if layout == "auto" else layout
    if kind == "locbench":
        return _read_locbench(path, role, names)
    if kind == "hloc":
        return read_hloc_global_descriptors(path, names)
    if kind == "vpr-methods-evaluation":
        return _read_vpr(path, role, names,
                         vpr_database_folder if role == "mapping" else vpr_queries_folder)
    folder = _kapture_folder(path, feature_type)
    if folder is None:
        raise FeatureFileError(f"{path}: no kapture global features"
                               f"{f' of type {feature_type!r}' if feature_type else ''}")
    with folder:
        return _read_global_folder(folder, names)
