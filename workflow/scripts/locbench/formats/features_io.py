"""HDF5 files of local features, matches and global descriptors (the field's usual h5 layouts).

Local features, ``results/{dataset}/features/{feature}.h5``: one group per image name (a name
with slashes makes nested groups, as in hloc), each with
    keypoints    float32 (N, 2)  x, y in COLMAP pixel convention (top-left pixel centre 0.5, 0.5)
    descriptors  float32 (N, D)  in keypoint order (L2-normalised for the learned features)
    scores       float32 (N,)    detector score
File attributes: ``feature`` (config name), ``kind``, ``descriptor_dim``.
LocalFeatureWriter writes such a file image by image (one image's features in memory).

An index features file (link_local_features) has the same layout and attributes, but each image
group is an HDF5 external link to the group of the same name in one of several part files
(features extracted in shards), the part's path stored relative to the index's folder. Readers
(LocalFeatureReader) see no difference and nothing is copied; the parts must stay where they
are relative to the index (moving the results folder as a whole is fine). HDF5 finds a relative
link target beside the index whatever the working directory, but searches HDF5_EXT_PREFIX
first: leave that variable unset. A part opened through a link gets the index's file access
settings, file locking (HDF5_USE_FILE_LOCKING, h5py's ``locking``) included.

Matches, ``results/{dataset}/matches/{feature}.h5``: every pair once, flat arrays
    names0, names1  utf-8 strings (P,), name0 < name1 in string order
    offsets         int64 (P + 1,)   pair p owns rows offsets[p]:offsets[p+1]
    matches         int32 (M, 2)     keypoint indices in name0, name1
    scores          float32 (M,)     descriptor similarity of the match
Verified matches (two-view geometry) use the same layout plus ``inlier`` (bool (M,)).
read_matches loads a whole file as PairMatches; MatchStore looks pairs up in several match
files (the parts a job needs) and reads a pair's rows only when asked for it: its memory is an
index of ~23 bytes a pair, not the matches.

Global descriptors, ``results/{dataset}/global/{descriptor}.h5``: groups ``mapping`` and
``query``, each with ``names`` (utf-8 strings, dataset order) and ``descriptors`` float32 (N, D),
L2-normalised rows.
"""
from __future__ import annotations

import contextlib
import os
from collections import OrderedDict
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path

import h5py
import numpy as np

from ..infra.io_utils import atomic_path

STRING = h5py.string_dtype("utf-8")


class FeatureFileError(ValueError):
    """A feature, match or descriptor file lacks what a stage needs; names the file and item."""


@dataclass
class LocalFeatures:
    keypoints: np.ndarray  # (N, 2) float32
    descriptors: np.ndarray  # (N, D) float32
    scores: np.ndarray  # (N,) float32

    def __len__(self) -> int:
        return len(self.keypoints)


class LocalFeatureWriter:
    """Writes one local-features file image by image (a context manager).

    A job's memory is one image's features, not the whole dataset's. The file is written to a
    temporary file beside ``path`` and renamed onto ``path`` only when the ``with`` block ends
    without an exception; otherwise nothing is left at ``path`` and the temporary is removed.
    """

    def __init__(self, path: str | os.PathLike, attrs: dict | None = None):
        self.path = Path(path)
        self._attrs = dict(attrs or {})
        self._h5: h5py.File | None = None
        self._stack: contextlib.ExitStack | None = None

    def __enter__(self) -> "LocalFeatureWriter":
        with contextlib.ExitStack() as stack:
            # Entered in this order, exited in reverse: the h5 file is closed (flushed) before
            # atomic_path renames it into place, or removes it after an exception.
            tmp = stack.enter_context(atomic_path(self.path))
            self._h5 = stack.enter_context(h5py.File(tmp, "w"))
            self.set_attrs(**self._attrs)
            self._stack = stack.pop_all()
        return self

    def __exit__(self, *exc):
        stack, self._stack, self._h5 = self._stack, None, None
        return stack.__exit__(*exc)

    def _file(self) -> h5py.File:
        if self._h5 is None:
            raise RuntimeError(f"{self.path}: LocalFeatureWriter is used outside its with block")
        return self._h5

    def set_attrs(self, **attrs) -> None:
        """Set file attributes, e.g. ``descriptor_dim`` once the first image is described."""
        h5 = self._file()
        for key, value in attrs.items():
            h5.attrs[key] = value

    def write(self, name: str, features: LocalFeatures) -> None:
        """Write image ``name``'s group (keypoints, descriptors, scores); each name once."""
        h5 = self._file()
        if name in h5:
            what = ("was already written" if "keypoints" in h5[name]
                    else "is already a group of nested image names")
            raise FeatureFileError(f"{self.path}: image {name!r} {what}")
        group = h5.create_group(name)
        group.create_dataset("keypoints",
                             data=np.asarray(features.keypoints, np.float32).reshape(-1, 2))
        # (0, D) stays (0, D): a reader learns D even from an image without keypoints.
        dim = features.descriptors.shape[1] if np.ndim(features.descriptors) == 2 else 0
        group.create_dataset("descriptors",
                             data=np.asarray(features.descriptors, np.float32).reshape(-1, dim))
        group.create_dataset("scores", data=np.asarray(features.scores, np.float32).reshape(-1))


def write_local_features(path: str | os.PathLike, features: Mapping[str, LocalFeatures],
                         attrs: dict | None = None) -> None:
    """Write a whole local-features file (``features`` may be a lazy Mapping)."""
    with LocalFeatureWriter(path, attrs) as writer:
        for name, f in features.items():
            writer.write(name, f)


# Attributes that say what the descriptors are: the parts of one index must agree on them.
_LINKED_ATTRS = ("feature", "kind", "descriptor_dim")


def _shown(value):
    return value.item() if isinstance(value, np.generic) else value


def _same_value(a, b) -> bool:
    return a is b or (a is not None and b is not None and np.array_equal(np.asarray(a),
                                                                          np.asarray(b)))


def _part_images(part: Path) -> tuple[list[str], dict]:
    """Image names (groups holding ``keypoints``) and file attributes of a features file."""
    images, links = [], []

    # The low-level visits: h5py's visititems opens every object, ~6 times slower.
    def visit(name: bytes, info):
        if info.type == h5py.h5o.TYPE_DATASET and name.rsplit(b"/", 1)[-1] == b"keypoints" \
                and b"/" in name:
            images.append(name.rsplit(b"/", 1)[0].decode("utf-8"))

    def visit_links(name: bytes, info):
        if info.type != h5py.h5l.TYPE_HARD:
            links.append(name.decode("utf-8"))

    try:
        with h5py.File(part, "r") as h5:
            h5py.h5o.visit(h5.id, visit, info=True)
            h5.id.links.visit(visit_links, info=True)
            attrs = dict(h5.attrs)
    except OSError as error:
        raise FeatureFileError(f"{part}: cannot open the local features part: {error}") from error
    if links:
        # The visit does not follow soft or external links: the images behind them would be
        # left out of the index without a word.
        raise FeatureFileError(f"{part}: holds links ({links[0]!r}); link the files it links to "
                               "instead of this one")
    return images, attrs


def link_local_features(path: str | os.PathLike, parts: list[str | os.PathLike]) -> None:
    """Write (atomically) an index features file whose image groups are external links into the
    ``parts`` (features files of disjoint sets of images, e.g. extracted in shards).

    Every reader of ``features/{feature}.h5`` then reads the sharded features without a copy.
    Links are stored relative to the index's folder: the results folder can be moved whole.
    The file attributes are the parts' (``feature``, ``kind`` and ``descriptor_dim`` must agree;
    ``descriptor_dim`` of a part without images is not held against the others; any other
    attribute is kept when all parts give it the same value). Raises FeatureFileError for a
    part that cannot be read, parts that disagree, or an image in two parts.
    """
    path = Path(path)
    if not parts:
        raise ValueError(f"{path}: an index of local features needs at least one part")
    folder = os.path.abspath(path.parent)
    owner: dict[str, int] = {}  # image name -> index of the part holding it
    per_part, attrs_of = [], []
    for i, part in enumerate(map(Path, parts)):
        if os.path.abspath(part) == os.path.abspath(path):
            raise ValueError(f"{path}: the index cannot be one of its own parts")
        images, attrs = _part_images(part)
        for name in images:
            if owner.setdefault(name, i) != i:
                raise FeatureFileError(f"image {name!r} is in two local features parts: "
                                       f"{parts[owner[name]]} and {part}")
        per_part.append(images)
        attrs_of.append(attrs)
    for name in owner:
        # Creating the nested image's link would traverse the ancestor's link into its part,
        # which HDF5 opens with the index's read-write intent, and write the link there.
        head = name
        while "/" in head:
            head = head.rsplit("/", 1)[0]
            if head in owner:
                raise FeatureFileError(f"image {name!r} ({parts[owner[name]]}) lies inside "
                                       f"image {head!r} ({parts[owner[head]]})")
    index_attrs = {}
    keys = dict.fromkeys(key for attrs in attrs_of for key in attrs)
    for key in keys:
        # descriptor_dim of an empty part is whatever its extractor defaulted to (often 0).
        given = [(part, attrs.get(key)) for part, attrs, images in zip(parts, attrs_of, per_part)
                 if not (key == "descriptor_dim" and not images)]
        if not given:  # every part is empty
            given = [(parts[0], attrs_of[0].get(key))]
        first_part, first = given[0]
        other = next(((p, v) for p, v in given[1:] if not _same_value(v, first)), None)
        if other is None:
            if first is not None:
                index_attrs[key] = first
        elif key in _LINKED_ATTRS:
            raise FeatureFileError(f"local features parts disagree on {key}: {_shown(first)!r} "
                                   f"in {first_part}, {_shown(other[1])!r} in {other[0]}")
    with atomic_path(path) as tmp, h5py.File(tmp, "w") as h5:
        for key, value in index_attrs.items():
            h5.attrs[key] = value
        for part, images in zip(parts, per_part):
            # Relative to the index's folder. HDF5 looks for a relative target under
            # HDF5_EXT_PREFIX, then under a link-access prefix, then in the folder of the file
            # holding the link, and only then in the working directory: with no prefix set,
            # beside the index, wherever the results folder was moved and whatever the cwd.
            target = Path(os.path.relpath(os.path.abspath(part), folder)).as_posix()
            for name in images:
                h5[name] = h5py.ExternalLink(target, "/" + name)


class LocalFeatureReader:
    """Random access to one features file, or an index of links into parts (see
    link_local_features); keeps it open (use as a context manager)."""

    def __init__(self, path: str | os.PathLike, cache_size: int = 256):
        self.path = Path(path)
        try:
            self.h5 = h5py.File(self.path, "r")
        except OSError as error:
            raise FeatureFileError(f"{self.path}: cannot open the local features file: {error}")
        # Bounded: a global map of thousands of images must not keep every descriptor in memory.
        self._cache: "OrderedDict[str, LocalFeatures]" = OrderedDict()
        self._cache_size = cache_size

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    def close(self):
        self.h5.close()

    def _group(self, name: str) -> h5py.Group | None:
        """The image's group (through an external link in an index file), None if absent."""
        try:
            if name not in self.h5:
                return None
            group = self.h5[name]
        except (KeyError, OSError) as error:
            # The name is there but cannot be opened: a dangling link into a part file.
            link = self.h5.get(name, getlink=True)
            if isinstance(link, h5py.ExternalLink):
                raise FeatureFileError(f"{self.path}: image {name!r} links to {link.path!r} in "
                                       f"{link.filename}, which cannot be read (relative to "
                                       f"{self.path.parent}): {error}") from error
            raise FeatureFileError(f"{self.path}: cannot read image {name!r}: {error}") from error
        if not isinstance(group, h5py.Group) or "keypoints" not in group:
            return None
        return group

    def __contains__(self, name: str) -> bool:
        return self._group(name) is not None

    def __getitem__(self, name: str) -> LocalFeatures:
        if name in self._cache:
            self._cache.move_to_end(name)
            return self._cache[name]
        group = self._group(name)
        if group is None:
            raise FeatureFileError(f"{self.path}: no local features for image {name!r}")
        features = LocalFeatures(group["keypoints"][()], group["descriptors"][()],
                                 group["scores"][()])
        self._cache[name] = features
        if len(self._cache) > self._cache_size:
            self._cache.popitem(last=False)
        return features

    def keypoints(self, name: str) -> np.ndarray:
        if name in self._cache:
            return self._cache[name].keypoints
        group = self._group(name)
        if group is None:
            raise FeatureFileError(f"{self.path}: no local features for image {name!r}")
        return group["keypoints"][()]


@dataclass
class PairMatches:
    names0: list[str]
    names1: list[str]
    offsets: np.ndarray
    matches: np.ndarray
    scores: np.ndarray
    inlier: np.ndarray | None = None

    def __post_init__(self):
        self._index = {(a, b): i for i, (a, b) in enumerate(zip(self.names0, self.names1))}

    def __len__(self) -> int:
        return len(self.names0)

    @property
    def verified(self) -> bool:
        """Whether the matches carry two-view verification (``inlier``)."""
        return self.inlier is not None

    def pair_index(self, name0: str, name1: str) -> tuple[int, bool]:
        """Index of the pair and whether (name0, name1) is stored swapped."""
        if (name0, name1) in self._index:
            return self._index[(name0, name1)], False
        if (name1, name0) in self._index:
            return self._index[(name1, name0)], True
        raise KeyError(f"pair ({name0!r}, {name1!r}) was not matched")

    def __contains__(self, pair) -> bool:
        return tuple(pair) in self._index or tuple(pair)[::-1] in self._index

    def get(self, name0: str, name1: str, inliers_only: bool = False) -> np.ndarray:
        """(M, 2) keypoint indices into name0 and name1 (in that order)."""
        p, swapped = self.pair_index(name0, name1)
        rows = slice(self.offsets[p], self.offsets[p + 1])
        m = self.matches[rows]
        if inliers_only:
            if not self.verified:
                raise ValueError("these matches were not verified")
            m = m[self.inlier[rows]]
        return m[:, ::-1] if swapped else m

    def get_scores(self, name0: str, name1: str) -> np.ndarray:
        p, _ = self.pair_index(name0, name1)
        return self.scores[self.offsets[p]:self.offsets[p + 1]]


MATCH_PARTS = "parts"  # the group of a match index: one external link per part, in order


def link_match_parts(path: str | os.PathLike, parts: list[str | os.PathLike]) -> None:
    """Write (atomically) an index match file: a group ``parts`` of external links, one per
    part file (``0``, ``1``, ... in order) to its root. A MatchStore over the index reads every
    part, so that a job needing hundreds of parts (a Task 2a shard: the map's and every
    descriptor's database pairs) names one file, and its rule one input, per list of parts.
    Links are relative to the index's folder. A part that cannot be read as a match file, or
    is itself an index, is a FeatureFileError naming it."""
    path = Path(path)
    if not parts:
        raise ValueError(f"{path}: an index of match parts needs at least one part")
    folder = os.path.abspath(path.parent)
    targets = []
    for part in map(Path, parts):
        if os.path.abspath(part) == os.path.abspath(path):
            raise ValueError(f"{path}: the index cannot be one of its own parts")
        try:
            with h5py.File(part, "r") as h5:
                if MATCH_PARTS in h5:
                    raise FeatureFileError(f"{part}: is an index of match parts, not a part")
                if not all(key in h5 for key in ("names0", "names1", "offsets", "matches")):
                    raise FeatureFileError(f"{part}: not a matches file (no names0, names1, "
                                           "offsets, matches)")
        except OSError as error:
            raise FeatureFileError(f"{part}: not a readable matches file: {error}") from error
        targets.append(Path(os.path.relpath(os.path.abspath(part), folder)).as_posix())
    with atomic_path(path) as tmp, h5py.File(tmp, "w") as h5:
        group = h5.create_group(MATCH_PARTS)
        for i, target in enumerate(targets):
            group[str(i)] = h5py.ExternalLink(target, "/")


class MatchStore:
    """Read-only, on-demand access to the pairs of several match files, with PairMatches'
    lookup interface (``pair in store``, ``get``, ``get_scores``, ``len``, ``verified``).

    At open only ``names0``, ``names1`` and ``offsets`` are read, into a compact index: a dict
    of image names (O(images)) and, per pair, a sorted int64 key and a few numbers (about 23
    bytes a pair, where a dict of name tuples would take some 200). A pair's rows are read from
    its file when asked for, and the last ``cache_size`` pairs are kept. Use as a context
    manager (or call close()): the files stay open.

    A pair (in either order) in two files, or twice in one, is a ValueError; a file that cannot
    be read, or files of which only some are verified, a FeatureFileError.
    """

    # Names are read in blocks at open: a file of 10^7 pairs never has all its names as Python
    # strings at once.
    _BLOCK = 1 << 20

    def __init__(self, paths: list[str | os.PathLike], cache_size: int = 1024):
        self.paths = [Path(p) for p in paths]
        if not self.paths:
            raise ValueError("a MatchStore needs at least one match file")
        self._files: list[h5py.File] = []
        self._datasets: list[tuple] = []  # per file: (matches, scores, inlier or None)
        self._ids: dict[str, int] = {}  # image name -> id
        self._cache: "OrderedDict[int, tuple]" = OrderedDict()
        self._cache_size = cache_size
        try:
            self._build_index()
        except BaseException:
            self.close()
            raise

    def _name_ids(self, names: h5py.Dataset) -> np.ndarray:
        ids = np.empty(len(names), np.int64)
        for lo in range(0, len(names), self._BLOCK):
            # h5py gives utf-8 strings as bytes objects: as a numpy bytes array, np.unique
            # sorts them in C and only the distinct names become Python strings.
            block = np.asarray(names[lo:lo + self._BLOCK]).astype(np.bytes_)
            distinct, inverse = np.unique(block, return_inverse=True)
            distinct_ids = np.fromiter(
                (self._ids.setdefault(b.decode("utf-8"), len(self._ids)) for b in distinct),
                np.int64, len(distinct))
            ids[lo:lo + len(block)] = distinct_ids[inverse.reshape(-1)]
        return ids

    def _sources(self) -> list[tuple[str, "h5py.Group"]]:
        """(name, group holding names0 ...) of every match file, an index's parts expanded in
        order (named ``index:part``); the files stay open until close()."""
        sources = []
        for path in self.paths:
            try:
                h5 = h5py.File(path, "r")
            except OSError as error:
                raise FeatureFileError(f"{path}: not a readable matches file: {error}") from error
            self._files.append(h5)
            if MATCH_PARTS not in h5:
                sources.append((path, h5))
                continue
            for i in range(len(h5[MATCH_PARTS])):
                link = h5[MATCH_PARTS].get(str(i), getlink=True)
                label = f"{path}:{getattr(link, 'filename', i)}"
                try:
                    sources.append((label, h5[MATCH_PARTS][str(i)]))
                except (KeyError, OSError) as error:
                    raise FeatureFileError(f"{label}: a part of the index cannot be read: "
                                           f"{error}") from error
        return sources

    def _build_index(self) -> None:
        keys, starts, counts, files, flipped = [], [], [], [], []
        sources = self._sources()
        file_dtype = np.int16 if len(sources) <= np.iinfo(np.int16).max else np.int32
        self.paths = [path for path, _ in sources]
        for f, (path, h5) in enumerate(sources):
            try:
                names0, names1, offsets = h5["names0"], h5["names1"], h5["offsets"][()]
                rows = len(h5["matches"])
                self._datasets.append((h5["matches"], h5["scores"],
                                       h5["inlier"] if "inlier" in h5 else None))
            except (KeyError, OSError) as error:
                raise FeatureFileError(f"{path}: not a readable matches file: {error}") from error
            n = len(names0)
            offsets = offsets.astype(np.int64)
            if (len(names1) != n or offsets.shape != (n + 1,) or offsets[0] != 0
                    or np.any(np.diff(offsets) < 0) or offsets[-1] > rows):
                raise FeatureFileError(f"{path}: names0, names1, offsets and matches do not "
                                       "describe the same pairs")
            id0, id1 = self._name_ids(names0), self._name_ids(names1)
            # The key of the unordered pair, so that (a, b) in one file and (b, a) in another
            # are found to be the same pair; ``flipped`` remembers the stored order.
            keys.append(np.minimum(id0, id1) << 32 | np.maximum(id0, id1))
            flipped.append(id0 > id1)
            starts.append(offsets[:-1])
            count = np.diff(offsets)
            if n and count.max() > np.iinfo(np.int32).max:
                raise FeatureFileError(f"{path}: a pair has more than 2^31 matches")
            counts.append(count.astype(np.int32))
            files.append(np.full(n, f, file_dtype))
        if len(self._ids) > np.iinfo(np.int32).max:  # ids must fit 31 bits of the key
            raise ValueError("a MatchStore holds at most 2^31 image names")
        with_inlier = [p for p, d in zip(self.paths, self._datasets) if d[2] is not None]
        without = [p for p, d in zip(self.paths, self._datasets) if d[2] is None]
        if with_inlier and without:
            raise FeatureFileError(f"match files disagree on verification: {with_inlier[0]} has "
                                   f"inlier flags, {without[0]} has none")
        self._verified = not without
        key = np.concatenate(keys)
        order = np.argsort(key, kind="stable")
        self._keys = key[order]
        self._start = np.concatenate(starts)[order]
        self._count = np.concatenate(counts)[order]
        self._file = np.concatenate(files)[order]
        self._flipped = np.concatenate(flipped)[order]
        same = np.flatnonzero(self._keys[1:] == self._keys[:-1])
        if len(same):
            self._duplicate(int(same[0]))

    def _duplicate(self, k: int):
        names = list(self._ids)  # ids are in insertion order
        lo, hi = int(self._keys[k]) >> 32, int(self._keys[k]) & 0xFFFFFFFF
        a, b = (names[hi], names[lo]) if self._flipped[k] else (names[lo], names[hi])
        first, second = self.paths[self._file[k]], self.paths[self._file[k + 1]]
        if self._file[k] == self._file[k + 1]:
            raise ValueError(f"pair ({a!r}, {b!r}) is twice in match file {first}")
        raise ValueError(f"pair ({a!r}, {b!r}) is in two match files: {first} and {second}")

    def __enter__(self) -> "MatchStore":
        return self

    def __exit__(self, *exc):
        self.close()

    def close(self) -> None:
        self._cache.clear()
        self._datasets = []
        for h5 in self._files:
            h5.close()
        self._files = []

    def __len__(self) -> int:
        return len(self._keys)

    @property
    def verified(self) -> bool:
        """Whether the matches carry two-view verification (every file has ``inlier``)."""
        return self._verified

    @property
    def index_nbytes(self) -> int:
        """Bytes of the per-pair index arrays (the image-name dict not counted)."""
        return sum(a.nbytes for a in (self._keys, self._start, self._count, self._file,
                                      self._flipped))

    def _find(self, name0: str, name1: str) -> tuple[int, bool] | None:
        """(position in the index, whether (name0, name1) is stored swapped), None if absent."""
        i, j = self._ids.get(name0), self._ids.get(name1)
        if i is None or j is None:
            return None
        key = (min(i, j) << 32) | max(i, j)
        k = int(np.searchsorted(self._keys, key))
        if k == len(self._keys) or self._keys[k] != key:
            return None
        return k, bool(self._flipped[k]) != (i > j)

    def _lookup(self, name0: str, name1: str) -> tuple[int, bool]:
        found = self._find(name0, name1)
        if found is None:
            raise KeyError(f"pair ({name0!r}, {name1!r}) was not matched")
        return found

    def __contains__(self, pair) -> bool:
        name0, name1 = pair
        return self._find(name0, name1) is not None

    def _rows(self, k: int) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
        """(matches, scores, inlier) of the pair at index position k, in stored order."""
        if k in self._cache:
            self._cache.move_to_end(k)
            return self._cache[k]
        if not self._files:
            raise ValueError("the MatchStore is closed")
        start = int(self._start[k])
        rows = slice(start, start + int(self._count[k]))
        arrays = tuple(None if d is None else d[rows] for d in self._datasets[self._file[k]])
        for a in arrays:
            if a is not None:  # shared through the cache: a caller must not change them
                a.flags.writeable = False
        self._cache[k] = arrays
        if len(self._cache) > self._cache_size:
            self._cache.popitem(last=False)
        return arrays

    def get(self, name0: str, name1: str, inliers_only: bool = False) -> np.ndarray:
        """(M, 2) keypoint indices into name0 and name1 (in that order)."""
        k, swapped = self._lookup(name0, name1)
        m, _, inlier = self._rows(k)
        if inliers_only:
            if not self.verified:
                raise ValueError("these matches were not verified")
            m = m[inlier]
        return m[:, ::-1] if swapped else m

    def get_scores(self, name0: str, name1: str) -> np.ndarray:
        k, _ = self._lookup(name0, name1)
        return self._rows(k)[1]


def canonical_pair(name0: str, name1: str) -> tuple[str, str]:
    return (name0, name1) if name0 < name1 else (name1, name0)


def canonical_unique_pairs(pairs) -> list[tuple[str, str]]:
    """Pairs as (name0 < name1), each once, in first-seen order; a self-pair is an error."""
    seen: dict[tuple[str, str], None] = {}
    for pair in pairs:
        if len(pair) != 2:
            raise ValueError(f"a pair must have two image names, got {pair!r}")
        a, b = str(pair[0]), str(pair[1])
        if a == b:
            raise ValueError(f"pair ({a!r}, {b!r}) matches an image with itself")
        seen.setdefault((a, b) if a < b else (b, a), None)
    return list(seen)


def pairs_among(names) -> list[tuple[str, str]]:
    """Every pair of distinct names, canonical (name0 < name1), in the order of the names: the
    k(k-1)/2 pairs among a query's top k that Task 2a's local model needs."""
    names = list(dict.fromkeys(names))
    return [canonical_pair(a, b) for i, a in enumerate(names) for b in names[i + 1:]]


def build_pair_matches(pairs: list[tuple[str, str]], per_pair: list[np.ndarray],
                       per_pair_scores: list[np.ndarray],
                       per_pair_inlier: list[np.ndarray] | None = None) -> PairMatches:
    """Pack per-pair (M_p, 2) match arrays (indices in pair order) into the flat layout."""
    counts = np.array([len(m) for m in per_pair], dtype=np.int64)
    offsets = np.concatenate([[0], np.cumsum(counts)]).astype(np.int64)
    matches = (np.concatenate(per_pair).astype(np.int32).reshape(-1, 2) if per_pair
               else np.zeros((0, 2), np.int32))
    scores = (np.concatenate(per_pair_scores).astype(np.float32) if per_pair_scores
              else np.zeros(0, np.float32))
    inlier = None
    if per_pair_inlier is not None:
        inlier = (np.concatenate(per_pair_inlier).astype(bool) if per_pair_inlier
                  else np.zeros(0, bool))
    return PairMatches([a for a, _ in pairs], [b for _, b in pairs], offsets, matches, scores,
                       inlier)


def write_matches(path: str | os.PathLike, matches: PairMatches, attrs: dict | None = None) -> None:
    with atomic_path(path) as tmp, h5py.File(tmp, "w") as h5:
        for key, value in (attrs or {}).items():
            h5.attrs[key] = value
        h5.create_dataset("names0", data=np.array(matches.names0, dtype=object), dtype=STRING)
        h5.create_dataset("names1", data=np.array(matches.names1, dtype=object), dtype=STRING)
        h5.create_dataset("offsets", data=matches.offsets)
        h5.create_dataset("matches", data=matches.matches)
        h5.create_dataset("scores", data=matches.scores)
        if matches.inlier is not None:
            h5.create_dataset("inlier", data=matches.inlier)


def read_matches(path: str | os.PathLike) -> PairMatches:
    try:
        with h5py.File(path, "r") as h5:
            names0 = [s.decode() if isinstance(s, bytes) else s for s in h5["names0"][()]]
            names1 = [s.decode() if isinstance(s, bytes) else s for s in h5["names1"][()]]
            inlier = h5["inlier"][()] if "inlier" in h5 else None
            return PairMatches(names0, names1, h5["offsets"][()], h5["matches"][()],
                               h5["scores"][()], inlier)
    except (OSError, KeyError) as error:
        raise FeatureFileError(f"{path}: not a readable matches file: {error}") from error


def write_global_descriptors(path: str | os.PathLike, mapping_names: list[str],
                             mapping: np.ndarray, query_names: list[str], query: np.ndarray,
                             attrs: dict | None = None) -> None:
    with atomic_path(path) as tmp, h5py.File(tmp, "w") as h5:
        for key, value in (attrs or {}).items():
            h5.attrs[key] = value
        for role, names, desc in (("mapping", mapping_names, mapping), ("query", query_names, query)):
            desc = np.asarray(desc, np.float32)
            if len(names) != len(desc):
                raise ValueError(f"{role}: {len(names)} names but {len(desc)} descriptors")
            group = h5.create_group(role)
            group.create_dataset("names", data=np.array(names, dtype=object), dtype=STRING)
            group.create_dataset("descriptors", data=desc)


def normalised_global_descriptors(mapping, query, mapping_source: str,
                                  query_source: str | None = None
                                  ) -> tuple[np.ndarray, np.ndarray]:
    """(mapping, query) descriptors read from another tool's files as this project's global
    descriptors files hold them: float32 rows of one dimension, L2-normalised (retrieval uses
    dot products). FeatureFileError, naming the source, for a dimension mismatch, non-finite
    values or an all-zero row. ``query_source``: where the queries came from, if not from
    ``mapping_source``."""
    query_source = query_source or mapping_source
    mapping, query = np.asarray(mapping, np.float32), np.asarray(query, np.float32)
    if mapping.shape[1] != query.shape[1]:
        where = (mapping_source if query_source == mapping_source
                 else f"{mapping_source} and {query_source}")
        raise FeatureFileError(f"{where}: mapping descriptors have dimension {mapping.shape[1]}, "
                               f"query descriptors {query.shape[1]}")
    return (_l2_normalised(mapping, f"{mapping_source} (mapping)"),
            _l2_normalised(query, f"{query_source} (query)"))


def _l2_normalised(rows: np.ndarray, where: str) -> np.ndarray:
    if not np.all(np.isfinite(rows)):
        raise FeatureFileError(f"{where}: non-finite global descriptor values")
    norms = np.linalg.norm(rows, axis=1, keepdims=True)
    if np.any(norms == 0):
        raise FeatureFileError(f"{where}: an all-zero global descriptor cannot be normalised")
    return rows / norms


def read_global_descriptors(path: str | os.PathLike) -> dict[str, tuple[list[str], np.ndarray]]:
    """{'mapping': (names, (N, D) float32), 'query': (names, (Q, D) float32)}"""
    out = {}
    try:
        with h5py.File(path, "r") as h5:
            for role in ("mapping", "query"):
                names = [s.decode() if isinstance(s, bytes) else s for s in h5[role]["names"][()]]
                out[role] = (names, h5[role]["descriptors"][()].astype(np.float32))
    except (OSError, KeyError) as error:
        raise FeatureFileError(f"{path}: not a readable global descriptor file: {error}") from error
    return out


def write_pairs(path: str | os.PathLike, pairs: list[tuple[str, str]]) -> None:
    """Pairs file: ``name0, name1`` per line (kapture pairs style, no score)."""
    with atomic_path(path) as tmp, open(tmp, "w", encoding="utf-8") as out:
        out.write("# name0, name1\n")
        for a, b in pairs:
            out.write(f"{a}, {b}\n")


def iter_pairs(path: str | os.PathLike):
    """The pairs of a pairs file one by one (a job that needs a part of a large file never
    holds the rest)."""
    with open(path, encoding="utf-8") as f:
        for number, line in enumerate(f, start=1):
            line = line.strip()
            if not line or line.startswith("#"):
                continue
            fields = [x.strip() for x in line.split(",")]
            if len(fields) < 2:
                raise FeatureFileError(f"{path}, line {number}: expected 'name0, name1'")
            yield fields[0], fields[1]


def read_pairs(path: str | os.PathLike) -> list[tuple[str, str]]:
    return list(iter_pairs(path))


def merge_matches(shards: list[PairMatches]) -> PairMatches:
    """One PairMatches over several match files (the shards of one feature); pairs must be unique."""
    pairs, per_pair, scores, inliers = [], [], [], []
    verified = all(s.inlier is not None for s in shards)
    seen = set()
    for shard in shards:
        for p, (a, b) in enumerate(zip(shard.names0, shard.names1)):
            if (a, b) in seen:
                raise ValueError(f"pair ({a!r}, {b!r}) is in two match shards")
            seen.add((a, b))
            rows = slice(shard.offsets[p], shard.offsets[p + 1])
            pairs.append((a, b))
            per_pair.append(shard.matches[rows])
            scores.append(shard.scores[rows])
            if verified:
                inliers.append(shard.inlier[rows])
    return build_pair_matches(pairs, per_pair, scores, inliers if verified else None)
