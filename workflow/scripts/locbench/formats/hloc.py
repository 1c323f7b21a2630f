"""hloc (cvg/Hierarchical-Localization) interchange: its HDF5 files and pairs lists, both ways.

Layouts, as hloc's code writes and reads them (hloc/extract_features.py, match_features.py,
pairs_from_retrieval.py, utils/io.py, utils/parsers.py):

- Global features: one group per image name, relative to the image folder (a name with '/'
  makes nested groups, e.g. ``db/1.jpg``), holding ``global_descriptor`` of shape (D,).
- Local features: one group per image name with ``keypoints`` (N, 2) x, y, ``descriptors``
  **(D, N)** (transposed with respect to this project's (N, D)), ``scores`` (N,) and
  ``image_size`` (2,) = (width, height) of the original image. hloc's keypoints put the centre
  of the top-left pixel at (0, 0) (OpenCV): its extractor rescales them with
  ``(kp + 0.5) * scale - 0.5`` and its COLMAP import and localizer add 0.5 ("COLMAP origin").
  This project stores COLMAP's convention (centre of the top-left pixel at (0.5, 0.5)), so
  ``project = hloc + 0.5``. hloc writes float16 by default (``as_half``); any float is read.
- Matches: one group per pair, named ``names_to_pair(name0, name1)`` =
  ``name0.replace('/', '-') + '/' + name1.replace('/', '-')`` (nested groups; older files and
  hloc's README use '_' instead of '/'; readers try both, in both orders), with ``matches0``
  (N0,) integer: for each keypoint of name0 the index of its match in name1, or -1, and
  ``matching_scores0`` (N0,). hloc writes int16 / float16.
- Pairs lists: text, one ``name0 name1`` per line separated by whitespace (so names hold none).

Everything written here goes through an atomic temporary file: a failed conversion leaves no
half-written output.
"""
from __future__ import annotations

import os
from collections.abc import Callable, Mapping
from pathlib import Path

import h5py
import numpy as np

from .features_io import (FeatureFileError, LocalFeatureReader, LocalFeatures, PairMatches,
                          build_pair_matches, canonical_unique_pairs, normalised_global_descriptors,
                          read_global_descriptors, read_matches, write_global_descriptors,
                          write_local_features)
from ..infra.io_utils import atomic_path

# Add to hloc keypoints to get this project's (COLMAP) pixel convention; subtract to write.
HLOC_TO_COLMAP_OFFSET = 0.5


def pair_key(name0: str, name1: str, separator: str = "/") -> str:
    """hloc's group name of the pair (name0, name1) in a matches file."""
    return separator.join((name0.replace("/", "-"), name1.replace("/", "-")))


def _open(path, mode="r") -> h5py.File:
    try:
        return h5py.File(path, mode)
    except OSError as error:
        raise FeatureFileError(f"{path}: not a readable HDF5 file: {error}") from error


def _check_name(name: str, where: str) -> str:
    name = str(name)
    if not name or name.startswith("/") or any(part in ("", ".", "..") for part in name.split("/")):
        raise FeatureFileError(f"{where}: image name {name!r} cannot be an HDF5 group path")
    return name


def list_hloc_names(path: str | os.PathLike, dataset: str = "global_descriptor") -> list[str]:
    """Names of the images (groups, nested by '/') that hold ``dataset`` in an hloc file."""
    names = []

    def visit(name, obj):
        if isinstance(obj, h5py.Dataset) and name.rsplit("/", 1)[-1] == dataset and "/" in name:
            names.append(name.rsplit("/", 1)[0])

    with _open(path) as h5:
        h5.visititems(visit)
    return sorted(names)


# -- global descriptors -----------------------------------------------------------------------

def write_hloc_global_descriptors(path: str | os.PathLike, names: list[str], descriptors,
                                  as_half: bool = False) -> None:
    """hloc global-features file: ``<name>/global_descriptor`` (D,) for every image."""
    descriptors = np.asarray(descriptors)
    if descriptors.ndim != 2 or len(descriptors) != len(names):
        raise FeatureFileError(f"{path}: {len(names)} names but descriptors of shape "
                               f"{descriptors.shape}; expected (names, D)")
    dtype = np.float16 if as_half else np.float32
    with atomic_path(path) as tmp, h5py.File(tmp, "w") as h5:
        for name, row in zip(names, descriptors):
            group = h5.create_group(_check_name(name, str(path)))
            group.create_dataset("global_descriptor", data=row.astype(dtype))


def read_hloc_global_descriptors(path: str | os.PathLike, names: list[str]) -> np.ndarray:
    """(len(names), D) float32 rows of an hloc global-features file, in the order given."""
    rows = []
    with _open(path) as h5:
        for name in names:
            item = h5.get(name)
            if not isinstance(item, h5py.Group) or "global_descriptor" not in item:
                raise FeatureFileError(f"{path}: no global descriptor for image {name!r} "
                                       f"(no dataset {name}/global_descriptor)")
            rows.append(np.asarray(item["global_descriptor"][()], np.float32).reshape(-1))
    if not rows:
        return np.zeros((0, 0), np.float32)
    sizes = {len(r) for r in rows}
    if len(sizes) > 1:
        raise FeatureFileError(f"{path}: global descriptors of different sizes {sorted(sizes)}")
    return np.stack(rows)


def global_descriptors_to_hloc(src: str | os.PathLike, dst: str | os.PathLike,
                               as_half: bool = False) -> None:
    """This project's global descriptors file (mapping and query) -> one hloc file."""
    data = read_global_descriptors(src)
    names = data["mapping"][0] + data["query"][0]
    if len(set(names)) != len(names):
        raise FeatureFileError(f"{src}: an image name is both a mapping and a query name")
    write_hloc_global_descriptors(dst, names, np.concatenate([data["mapping"][1],
                                                              data["query"][1]]), as_half)


def hloc_to_global_descriptors(src: str | os.PathLike, dst: str | os.PathLike,
                               mapping_names: list[str], query_names: list[str],
                               attrs: dict | None = None) -> None:
    """hloc global-features file -> this project's file (rows L2-normalised, names in order)."""
    mapping, query = normalised_global_descriptors(read_hloc_global_descriptors(src, mapping_names),
                                                   read_hloc_global_descriptors(src, query_names),
                                                   str(src))
    write_global_descriptors(dst, mapping_names, mapping, query_names, query,
                             attrs={"kind": "precomputed", "source": str(src), **(attrs or {})})


# -- local features ---------------------------------------------------------------------------

def write_hloc_features(path: str | os.PathLike, features: Mapping[str, LocalFeatures],
                        image_sizes: Mapping[str, tuple[int, int]], as_half: bool = False) -> None:
    """hloc local-features file from this project's features.

    Keypoints are shifted to hloc's convention (-0.5), descriptors stored (D, N); ``image_sizes``
    gives each image's (width, height) (hloc's matchers read ``image_size``).
    """
    dtype = np.float16 if as_half else np.float32
    with atomic_path(path) as tmp, h5py.File(tmp, "w") as h5:
        for name, f in features.items():
            if name not in image_sizes:
                raise FeatureFileError(f"{path}: no image size for image {name!r}")
            keypoints = np.asarray(f.keypoints, np.float64).reshape(-1, 2)
            descriptors = np.asarray(f.descriptors)
            if descriptors.ndim != 2 or len(descriptors) != len(keypoints):
                raise FeatureFileError(f"{path}: image {name!r} has {len(keypoints)} keypoints "
                                       f"but descriptors of shape {descriptors.shape}")
            group = h5.create_group(_check_name(name, str(path)))
            group.create_dataset("keypoints", data=(keypoints - HLOC_TO_COLMAP_OFFSET)
                                 .astype(np.float32))
            group.create_dataset("descriptors", data=descriptors.T.astype(dtype))
            group.create_dataset("scores", data=np.asarray(f.scores).reshape(-1).astype(dtype))
            group.create_dataset("image_size", data=np.asarray(image_sizes[name], np.int64)
                                 .reshape(2))


class HlocFeatureReader:
    """Random access to an hloc local-features file, in this project's conventions."""

    def __init__(self, path: str | os.PathLike):
        self.path = Path(path)
        self.h5 = _open(self.path)

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    def close(self):
        self.h5.close()

    def names(self) -> list[str]:
        return list_hloc_names(self.path, "keypoints")

    def _group(self, name: str) -> h5py.Group:
        group = self.h5.get(name)
        if not isinstance(group, h5py.Group) or "keypoints" not in group:
            raise FeatureFileError(f"{self.path}: no local features for image {name!r} "
                                   f"(no dataset {name}/keypoints)")
        return group

    def num_keypoints(self, name: str) -> int:
        return int(self._group(name)["keypoints"].shape[0])

    def image_size(self, name: str) -> tuple[int, int] | None:
        group = self._group(name)
        if "image_size" not in group:
            return None
        w, h = np.asarray(group["image_size"][()]).reshape(-1)[:2]
        return int(w), int(h)

    def __getitem__(self, name: str) -> LocalFeatures:
        group = self._group(name)
        where = f"{self.path}: image {name!r}"
        keypoints = np.asarray(group["keypoints"][()], np.float64)
        if keypoints.ndim != 2 or keypoints.shape[1] < 2:
            raise FeatureFileError(f"{where}: keypoints of shape {keypoints.shape}, expected "
                                   "(N, 2)")
        n = len(keypoints)
        if "descriptors" not in group:
            raise FeatureFileError(f"{where}: no descriptors dataset")
        descriptors = np.asarray(group["descriptors"][()], np.float32)
        if descriptors.ndim != 2 or descriptors.shape[1] != n:
            hint = (" (stored (N, D); hloc stores (D, N))"
                    if descriptors.ndim == 2 and descriptors.shape[0] == n else "")
            raise FeatureFileError(f"{where}: descriptors of shape {descriptors.shape} for {n} "
                                   f"keypoints, expected (D, {n}){hint}")
        if "scores" in group:
            scores = np.asarray(group["scores"][()], np.float32).reshape(-1)
            if len(scores) != n:
                raise FeatureFileError(f"{where}: {len(scores)} scores for {n} keypoints")
        else:
            scores = np.ones(n, np.float32)
        xy = (keypoints[:, :2] + HLOC_TO_COLMAP_OFFSET).astype(np.float32)
        if not np.all(np.isfinite(xy)):
            raise FeatureFileError(f"{where}: non-finite keypoint coordinates")
        return LocalFeatures(xy, np.ascontiguousarray(descriptors.T), scores)


def read_hloc_features(path: str | os.PathLike, names: list[str] | None = None
                       ) -> dict[str, LocalFeatures]:
    """Every (or the named) image's features of an hloc file, in this project's conventions."""
    with HlocFeatureReader(path) as reader:
        return {name: reader[name] for name in (reader.names() if names is None else names)}


def local_features_to_hloc(src: str | os.PathLike, dst: str | os.PathLike,
                           image_sizes: Mapping[str, tuple[int, int]],
                           names: list[str] | None = None, as_half: bool = False) -> None:
    """This project's local features file -> hloc's (every image of ``image_sizes`` by default).

    ``image_sizes`` comes from the dataset: ``image_sizes_of(dataset)``.
    """
    names = list(image_sizes) if names is None else names
    with LocalFeatureReader(src, cache_size=1) as reader:
        missing = [n for n in names if n not in reader]
        if missing:
            raise FeatureFileError(f"{src}: no local features for image {missing[0]!r} "
                                   f"({len(missing)} missing)")
        features = _LazyFeatures(reader, names)
        write_hloc_features(dst, features, image_sizes, as_half)


class _LazyFeatures(Mapping):
    """A Mapping over a LocalFeatureReader that reads one image at a time."""

    def __init__(self, reader, names):
        self.reader, self.names = reader, list(names)

    def __getitem__(self, name):
        return self.reader[name]

    def __iter__(self):
        return iter(self.names)

    def __len__(self):
        return len(self.names)


def hloc_to_local_features(src: str | os.PathLike, dst: str | os.PathLike,
                           names: list[str] | None = None, attrs: dict | None = None) -> None:
    """hloc local-features file -> this project's (keypoints +0.5, descriptors (N, D))."""
    features = read_hloc_features(src, names)
    dims = {f.descriptors.shape[1] for f in features.values()}
    if len(dims) > 1:
        raise FeatureFileError(f"{src}: descriptors of different sizes {sorted(dims)}")
    write_local_features(dst, features, attrs={"kind": "hloc", "source": str(src),
                                               "descriptor_dim": dims.pop() if dims else 0,
                                               **(attrs or {})})


def image_sizes_of(dataset) -> dict[str, tuple[int, int]]:
    """(width, height) of every image of a locbench Dataset."""
    return {im.name: (dataset.camera_of(im).width, dataset.camera_of(im).height)
            for im in dataset.images}


# -- matches ----------------------------------------------------------------------------------

def _find_pair(h5: h5py.File, name0: str, name1: str) -> tuple[h5py.Group, bool] | None:
    for separator in ("/", "_"):
        for a, b, swapped in ((name0, name1, False), (name1, name0, True)):
            group = h5.get(pair_key(a, b, separator))
            if isinstance(group, h5py.Group) and "matches0" in group:
                return group, swapped
    return None


def write_hloc_matches(path: str | os.PathLike, matches: PairMatches,
                       num_keypoints: Mapping[str, int] | Callable[[str], int],
                       inliers_only: bool = False, as_half: bool = False) -> None:
    """hloc matches file from PairMatches (one group per pair, keyed by ``pair_key``).

    ``num_keypoints`` (name -> count, or a function) sizes ``matches0``. Matches must be
    one-to-one on the first image (mutual nearest neighbours are). ``inliers_only`` keeps the
    geometrically verified matches of verified PairMatches. ``matches0`` is int16 as hloc
    writes it when every index fits, else int32.
    """
    count = num_keypoints if callable(num_keypoints) else num_keypoints.__getitem__
    score_dtype = np.float16 if as_half else np.float32
    if inliers_only and not matches.verified:
        raise FeatureFileError(f"{path}: inliers_only needs verified matches, these have no "
                               "inlier flags")
    with atomic_path(path) as tmp, h5py.File(tmp, "w") as h5:
        keys: dict[str, tuple[str, str]] = {}
        for name0, name1 in zip(matches.names0, matches.names1):
            key = pair_key(name0, name1)
            if key in keys:
                raise FeatureFileError(f"{path}: pairs {keys[key]} and {(name0, name1)} have the "
                                       f"same hloc key {key!r} ('/' in names becomes '-')")
            keys[key] = (name0, name1)
            m = matches.get(name0, name1, inliers_only=inliers_only).astype(np.int64)
            p, _ = matches.pair_index(name0, name1)
            rows = slice(matches.offsets[p], matches.offsets[p + 1])
            s = matches.scores[rows]
            if inliers_only:
                s = s[matches.inlier[rows]]
            n0, n1 = int(count(name0)), int(count(name1))
            where = f"{path}: pair ({name0!r}, {name1!r})"
            if len(m) and (m.min() < 0 or m[:, 0].max() >= n0 or m[:, 1].max() >= n1):
                raise FeatureFileError(f"{where}: keypoint index out of range ({n0} and {n1} "
                                       "keypoints)")
            if len(np.unique(m[:, 0])) != len(m):
                raise FeatureFileError(f"{where}: a keypoint of {name0!r} is matched twice; "
                                       "hloc's matches0 holds one match per keypoint")
            index_dtype = np.int16 if max(n0, n1) <= np.iinfo(np.int16).max else np.int32
            matches0 = np.full(n0, -1, index_dtype)
            matches0[m[:, 0]] = m[:, 1]
            scores0 = np.zeros(n0, score_dtype)
            scores0[m[:, 0]] = s
            group = h5.create_group(key)
            group.create_dataset("matches0", data=matches0)
            group.create_dataset("matching_scores0", data=scores0)


def read_hloc_matches(path: str | os.PathLike, pairs, allow_missing: bool = False) -> PairMatches:
    """hloc matches of ``pairs`` as PairMatches (each pair once, name0 < name1).

    hloc's keys lose the '/' of image names, so the pairs to read must be given (e.g. from the
    pairs list hloc matched: ``read_hloc_pairs``). Scores are ``matching_scores0`` (NaN where
    the file has none). A pair the file lacks is an error unless ``allow_missing``.
    """
    pairs = canonical_unique_pairs(pairs)
    found, per_pair, scores = [], [], []
    with _open(path) as h5:
        for a, b in pairs:
            hit = _find_pair(h5, a, b)
            if hit is None:
                if allow_missing:
                    continue
                raise FeatureFileError(f"{path}: no matches for the pair ({a!r}, {b!r}) (no "
                                       f"group {pair_key(a, b)!r} nor {pair_key(b, a)!r})")
            group, swapped = hit
            matches0 = np.asarray(group["matches0"][()]).reshape(-1)
            if matches0.dtype.kind not in "iu":
                raise FeatureFileError(f"{path}: {group.name}/matches0 is {matches0.dtype}, not "
                                       "integer")
            idx = np.nonzero(matches0 != -1)[0]
            if np.any(matches0[idx] < 0):
                raise FeatureFileError(f"{path}: {group.name}/matches0 has negative indices "
                                       "other than -1")
            m = np.stack([idx, matches0[idx].astype(np.int64)], axis=1)
            if "matching_scores0" in group:
                s0 = np.asarray(group["matching_scores0"][()], np.float32).reshape(-1)
                if len(s0) != len(matches0):
                    raise FeatureFileError(f"{path}: {group.name} has {len(matches0)} matches0 "
                                           f"but {len(s0)} matching_scores0")
                s = s0[idx]
            else:
                s = np.full(len(idx), np.nan, np.float32)
            found.append((a, b))
            per_pair.append(m[:, ::-1] if swapped else m)
            scores.append(s)
    return build_pair_matches(found, per_pair, scores)


def pair_matches_to_hloc(matches_path: str | os.PathLike, features_path: str | os.PathLike,
                         dst: str | os.PathLike, inliers_only: bool = False) -> None:
    """This project's matches file (keypoint counts from its features file) -> hloc's."""
    matches = read_matches(matches_path)
    with LocalFeatureReader(features_path, cache_size=1) as reader:
        write_hloc_matches(dst, matches, lambda name: len(reader.keypoints(name)), inliers_only)


def hloc_to_pair_matches(src: str | os.PathLike, pairs, dst: str | os.PathLike | None = None,
                         allow_missing: bool = False, attrs: dict | None = None) -> PairMatches:
    """hloc matches of ``pairs`` -> PairMatches, written to ``dst`` (this project's layout)."""
    from .features_io import write_matches

    matches = read_hloc_matches(src, pairs, allow_missing)
    if dst is not None:
        write_matches(dst, matches, attrs={"kind": "hloc", "source": str(src), **(attrs or {})})
    return matches


# -- pairs lists ------------------------------------------------------------------------------

def write_hloc_pairs(path: str | os.PathLike, pairs) -> None:
    """hloc pairs list: ``name0 name1`` per line, in the order given."""
    lines = []
    for number, pair in enumerate(pairs, start=1):
        if len(pair) != 2:
            raise FeatureFileError(f"{path}: pair {number} {pair!r} does not have two names")
        for name in pair:
            if not name or any(c.isspace() for c in name):
                raise FeatureFileError(f"{path}: image name {name!r} (pair {number}) is empty or "
                                       "holds whitespace, which hloc's pairs lists cannot hold")
        lines.append(f"{pair[0]} {pair[1]}")
    with atomic_path(path) as tmp:
        tmp.write_text("".join(line + "\n" for line in lines), encoding="utf-8")


def read_hloc_pairs(path: str | os.PathLike) -> list[tuple[str, str]]:
    """An hloc pairs list (whitespace-separated ``name0 name1``; '#' lines and blanks skipped)."""
    pairs = []
    try:
        text = Path(path).read_text(encoding="utf-8")
    except OSError as error:
        raise FeatureFileError(f"{path}: cannot read the pairs list: {error}") from error
    for number, line in enumerate(text.splitlines(), start=1):
        stripped = line.strip()
        if not stripped or stripped.startswith("#"):
            continue
        fields = stripped.split()
        if len(fields) != 2:
            raise FeatureFileError(f"{path}, line {number}: expected 'name0 name1', got "
                                   f"{len(fields)} fields")
        pairs.append((fields[0], fields[1]))
    return pairs


def retrieval_to_hloc_pairs(retrieval, path: str | os.PathLike, k: int | None = None,
                            min_score: float | None = None) -> None:
    """hloc pairs-from-retrieval list: each query with its top-k database images, best first.

    ``retrieval`` is a locbench.retrieval.ranking.Retrieval. hloc's own pairs_from_retrieval
    also drops pairs whose similarity is below 0 (``min_score=0``); by default every top-k
    image is kept, as the benchmark uses them.
    """
    k = retrieval.top_k if k is None else int(k)
    if k < 1 or k > retrieval.top_k:
        raise FeatureFileError(f"{path}: k must be in [1, {retrieval.top_k}] (the retrieval's "
                               f"top K), got {k}")
    pairs = []
    # An adaptive ranking's query keeps its top min(k, its own k) only.
    for q, (query, depth) in enumerate(zip(retrieval.query_names, retrieval.depths(k))):
        for i, score in zip(retrieval.indices[q, :depth], retrieval.scores[q, :depth]):
            if min_score is not None and score < min_score:
                continue
            pairs.append((query, retrieval.db_names[int(i)]))
    write_hloc_pairs(path, pairs)
