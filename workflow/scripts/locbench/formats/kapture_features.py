"""kapture feature files: keypoints, descriptors, global features and matches, in the layouts
of kapture 1.1 (inside a kapture) and of kapture-localization's pipelines and the downloader's
datasets (beside the kaptures). The dataset reader is ``locbench.formats.kapture``.
"""
from __future__ import annotations

import os
import tarfile
from pathlib import Path

import numpy as np

from .features_io import FeatureFileError, build_pair_matches, canonical_unique_pairs

# -- feature files (keypoints, descriptors, global features, matches) -----------------------
#
# kapture 1.1 keeps them inside a kapture, ``reconstruction/<kind>/<type>/``; kapture-localization's
# pipelines and the datasets of kapture's downloader keep one copy for mapping and query images
# alike beside the kaptures, which the pipelines then link into proxy kaptures:
#
#     <dataset>/local_features/<type>/keypoints/        = reconstruction/keypoints/<type>/
#     <dataset>/local_features/<type>/descriptors/      = reconstruction/descriptors/<type>/
#     <dataset>/local_features/<type>/<method>/matches/ = reconstruction/matches/<type>/
#     <dataset>/global_features/<type>/global_features/ = reconstruction/global_features/<type>/
#
# (<method> e.g. NN_no_gv, NN_colmap_gv). A type folder holds its table (``keypoints.txt``,
# ``descriptors.txt``, ``global_features.txt``; matches have none) and one file per image (per
# pair for matches) at the image's records_data path plus ``.kpt`` / ``.desc`` / ``.gfeat``
# (``<img1>.overlapping/<img2>.matches``), or those files inside ``<kind>.tar`` in the same
# folder. This project's earlier layout, ``reconstruction/<kind>/<type>.tar``, is read too.

FEATURE_KINDS = {
    # kind: (file suffix, table file)
    "keypoints": (".kpt", "keypoints.txt"),
    "descriptors": (".desc", "descriptors.txt"),
    "global_features": (".gfeat", "global_features.txt"),
    "matches": (".matches", None),
}
PAIR_SEPARATOR = ".overlapping"


def feature_dtype(name: str, where: str) -> np.dtype:
    """A kapture table's dtype (a numpy or Python type name), little-endian."""
    try:
        dtype = np.dtype(name)
    except TypeError as error:
        raise FeatureFileError(f"{where}: unknown dtype {name!r}") from error
    if dtype.kind not in "fiu":
        raise FeatureFileError(f"{where}: dtype {name!r} is not numeric")
    return dtype.newbyteorder("<")


def _member_name(name: str) -> str:
    name = name.replace("\\", "/")
    while name.startswith("./"):
        name = name[2:]
    return name.lstrip("/")


class FeatureFolder:
    """One type folder of kapture features: loose files and / or its ``<kind>.tar``.

    ``read(relative)`` returns a file's bytes or None. Files are looked up in the tar first (as
    kapture does once a tar exists), then as loose files.
    """

    def __init__(self, folder: Path, kind: str, legacy_tar: Path | None = None):
        if kind not in FEATURE_KINDS:
            raise ValueError(f"unknown feature kind {kind!r}; known: {', '.join(FEATURE_KINDS)}")
        self.dir = Path(folder)
        self.kind = kind
        self.suffix, self.table = FEATURE_KINDS[kind]
        self.tar_path = None
        for candidate in (self.dir / f"{kind}.tar", legacy_tar):
            if candidate is not None and candidate.is_file():
                self.tar_path = candidate
                break
        self.where = str(self.tar_path if self.tar_path is not None and not self.dir.is_dir()
                         else self.dir)
        self._tar = None
        self._members: dict[str, tarfile.TarInfo] = {}
        if self.tar_path is not None:
            self._open_tar()

    def _open_tar(self):
        try:
            self._tar = tarfile.open(self.tar_path, "r")
            members = self._tar.getmembers()
        except (OSError, tarfile.TarError) as error:
            raise FeatureFileError(f"{self.tar_path}: not a readable tar archive: "
                                   f"{error}") from error
        prefix = self.dir.name + "/"
        for member in members:
            if not member.isfile():
                continue
            name = _member_name(member.name)
            # A later copy of a name wins (kapture appends updated files to the tar).
            self._members[name] = member
            # The earlier layout's archives may hold the type folder itself.
            if self.tar_path.parent != self.dir and name.startswith(prefix):
                self._members.setdefault(name[len(prefix):], member)

    @staticmethod
    def exists_at(folder: Path, kind: str, legacy_tar: Path | None = None) -> bool:
        suffix, table = FEATURE_KINDS[kind]
        if (folder / f"{kind}.tar").is_file() or (legacy_tar is not None and legacy_tar.is_file()):
            return True
        if table is not None:
            return (folder / table).is_file()
        return folder.is_dir() and any(folder.rglob(f"*{suffix}"))

    def read(self, relative: str) -> bytes | None:
        member = self._members.get(relative)
        if member is not None:
            return self._tar.extractfile(member).read()
        path = self.dir / relative
        return path.read_bytes() if path.is_file() else None

    def path_of(self, relative: str) -> str:
        """Where a file is (for messages): ``folder/relative`` or ``archive.tar:relative``."""
        if relative in self._members:
            return f"{self.tar_path}:{relative}"
        return str(self.dir / relative)

    def names(self) -> list[str]:
        """Relative paths of every feature file (without the suffix), tar and folder together."""
        found = {n[:-len(self.suffix)] for n in self._members if n.endswith(self.suffix)}
        if self.dir.is_dir():
            found.update(p.relative_to(self.dir).as_posix()[:-len(self.suffix)]
                         for p in self.dir.rglob(f"*{self.suffix}") if p.is_file())
        return sorted(found)

    def header(self) -> list[str]:
        """The first row of the table (``name, dtype, dsize, ...``)."""
        raw = self.read(self.table)
        if raw is None:
            raise FeatureFileError(f"{self.dir / self.table}: missing; a {self.kind} folder needs "
                                   "its table")
        for line in raw.decode("utf-8").splitlines():
            line = line.strip()
            if line and not line.startswith("#"):
                return [field.strip() for field in line.split(",")]
        raise FeatureFileError(f"{self.dir / self.table}: no 'name, dtype, dsize' row")

    def dtype_and_size(self) -> tuple[np.dtype, int]:
        header = self.header()
        where = str(self.dir / self.table)
        if len(header) < 3:
            raise FeatureFileError(f"{where}: expected 'name, dtype, dsize, ...', got {header}")
        dtype = feature_dtype(header[1], where)
        try:
            size = int(header[2])
        except ValueError as error:
            raise FeatureFileError(f"{where}: dsize {header[2]!r} is not an integer") from error
        if size < 1:
            raise FeatureFileError(f"{where}: dsize must be positive, got {size}")
        return dtype, size

    def read_array(self, name: str, dtype: np.dtype, size: int) -> np.ndarray | None:
        """The (N, size) array of image ``name`` (a pair path for matches), or None if absent."""
        relative = name + self.suffix
        raw = self.read(relative)
        if raw is None:
            return None
        item = dtype.itemsize * size
        if len(raw) % item:
            raise FeatureFileError(f"{self.path_of(relative)}: {len(raw)} bytes is not a whole "
                                   f"number of rows of {size} x {dtype.name}")
        return np.frombuffer(raw, dtype=dtype).reshape(-1, size)

    def close(self):
        if self._tar is not None:
            self._tar.close()
            self._tar = None

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


def _subfolders(folder: Path) -> list[str]:
    return sorted(p.name for p in folder.iterdir() if p.is_dir()) if folder.is_dir() else []


def _candidates(root: Path, kind: str, type_name: str, method: str | None):
    """(folder, legacy tar, method): where ``kind`` features of ``type_name`` may be in ``root``."""
    recon = root / "reconstruction" / kind
    yield recon / type_name, recon / f"{type_name}.tar", None
    if kind == "matches":
        base = root / "local_features" / type_name
        for m in ([method] if method else _subfolders(base)):
            yield base / m / "matches", None, m
    elif kind == "global_features":
        yield root / "global_features" / type_name / "global_features", None, None
    else:
        yield root / "local_features" / type_name / kind, None, None


def feature_types(root: str | os.PathLike, kind: str) -> list[str]:
    """Feature types of ``kind`` found under ``root`` in any of the layouts above."""
    root = Path(root)
    types = set(_subfolders(root / "reconstruction" / kind))
    types.update(p.name[:-4] for p in (root / "reconstruction" / kind).glob("*.tar"))
    group = root / ("global_features" if kind == "global_features" else "local_features")
    for t in _subfolders(group):
        if kind == "matches":
            if any((group / t / m / "matches").is_dir() for m in _subfolders(group / t)):
                types.add(t)
        elif (group / t / kind).is_dir():
            types.add(t)
    return sorted(types)


def find_feature_folder(root: str | os.PathLike, kind: str, type_name: str | None = None,
                        method: str | None = None) -> FeatureFolder | None:
    """The folder of ``kind`` features of ``type_name`` under ``root``, or None if there is none.

    ``root`` is a kapture (``reconstruction/<kind>/<type>``), a dataset folder in
    kapture-localization's layout (``local_features/<type>/...``, ``global_features/<type>/
    global_features``), one ``local_features/<type>`` or ``global_features/<type>`` folder, or
    the type folder itself. ``type_name`` may be left out when ``root`` holds exactly one type.
    For matches, ``method`` names the ``local_features/<type>/<method>/matches`` folder
    (NN_no_gv, NN_colmap_gv ...); it may be left out when there is only one.
    """
    root = Path(root)
    if kind not in FEATURE_KINDS:
        raise ValueError(f"unknown feature kind {kind!r}; known: {', '.join(FEATURE_KINDS)}")
    # The type folder itself, or local_features/<type> / global_features/<type>.
    if kind == "matches":
        direct = [(root, None, None)] if root.name == "matches" else []
        if root.parent.name == "local_features":  # root is local_features/<type>
            direct += [(root / m / "matches", None, m)
                       for m in ([method] if method else _subfolders(root))]
    else:
        direct = [(root, None, None), (root / kind, None, None)]
    found = [c for c in direct if FeatureFolder.exists_at(c[0], kind)]
    if type_name is None and not found:
        types = feature_types(root, kind)
        if not types:
            return None
        if len(types) > 1:
            raise FeatureFileError(f"{root}: holds {kind} of types {', '.join(types)}; name one")
        type_name = types[0]
    if type_name is not None:
        found += [c for c in _candidates(root, kind, type_name, method)
                  if FeatureFolder.exists_at(c[0], kind, c[1])]
    if not found:
        return None
    folder, legacy, found_method = found[0]
    if kind == "matches" and method is None and found_method is not None:
        methods = sorted({c[2] for c in found if c[2] is not None})
        if len(methods) > 1:
            raise FeatureFileError(f"{folder.parent.parent}: holds matches of several methods "
                                   f"({', '.join(methods)}); name one (e.g. NN_no_gv)")
    return FeatureFolder(folder, kind, legacy)


def read_kapture_matches(roots, keypoints_type: str | None, pairs, method: str | None = None,
                         allow_missing: bool = False, verified: bool = False,
                         num_keypoints=None):
    """kapture matches of ``pairs`` as the project's PairMatches (each pair once, name0 < name1).

    ``roots``: kaptures or dataset folders searched in order (see ``find_feature_folder``).
    A pair's file is ``<img1>.overlapping/<img2>.matches`` with img1 < img2 (string order), float64
    rows ``[keypoint index in img1, keypoint index in img2, score]``; the other order is read
    too. A missing pair is an error unless ``allow_missing`` (then it is left out and
    ``PairMatches.get`` raises KeyError for it). ``verified``: the files hold geometrically
    verified matches (NN_colmap_gv), so every match is marked as an inlier. ``num_keypoints``
    (image name -> keypoint count, a mapping or a function such as
    ``PrecomputedFeatures.num_keypoints``) checks the indices.
    """
    if isinstance(roots, (str, os.PathLike)):
        roots = [roots]
    count = None
    if num_keypoints is not None:
        count = num_keypoints if callable(num_keypoints) else num_keypoints.__getitem__
    folders = [f for f in (find_feature_folder(r, "matches", keypoints_type, method)
                           for r in roots) if f is not None]
    if not folders:
        raise FeatureFileError(
            f"no kapture matches of keypoints type {keypoints_type!r}"
            f"{f' (method {method!r})' if method else ''} in {', '.join(map(str, roots))}")
    try:
        pairs = canonical_unique_pairs(pairs)
        found, per_pair, scores = [], [], []
        for a, b in pairs:
            array, where = None, None
            for folder in folders:
                for first, second, swap in ((a, b, False), (b, a, True)):
                    relative = f"{first}{PAIR_SEPARATOR}/{second}"
                    array = folder.read_array(relative, np.dtype("<f8"), 3)
                    if array is not None:
                        where = folder.path_of(relative + folder.suffix)
                        break
                if array is not None:
                    break
            if array is None:
                if allow_missing:
                    continue
                raise FeatureFileError(
                    f"no kapture matches for the pair ({a!r}, {b!r}): "
                    f"{a}{PAIR_SEPARATOR}/{b}.matches is in none of "
                    f"{', '.join(f.where for f in folders)}")
            index = array[:, :2]
            if not np.all(np.isfinite(index)) or np.any(index < 0) or \
                    np.any(index != np.round(index)):
                raise FeatureFileError(f"{where}: keypoint indices must be non-negative "
                                       "integers")
            index = index.astype(np.int64)
            if swap:
                index = index[:, ::-1]
            if count is not None:
                for column, name in ((0, a), (1, b)):
                    n = int(count(name))
                    if len(index) and index[:, column].max() >= n:
                        raise FeatureFileError(
                            f"{where}: keypoint index {int(index[:, column].max())} of image "
                            f"{name!r}, which has {n} keypoints")
            found.append((a, b))
            per_pair.append(index)
            scores.append(array[:, 2].astype(np.float32))
    finally:
        for folder in folders:
            folder.close()
    inlier = [np.ones(len(m), bool) for m in per_pair] if verified else None
    return build_pair_matches(found, per_pair, scores, inlier)
