"""Local features that another tool wrote in kapture format.

Found in any of the layouts that kapture and kapture-localization use (see
``locbench.formats.kapture_features.find_feature_folder``): inside a kapture,
``reconstruction/keypoints/<type>/`` and ``reconstruction/descriptors/<type>/`` (kapture 1.1);
or beside the kaptures, ``<dataset>/local_features/<type>/keypoints/`` and ``.../descriptors/``
(kapture-localization's pipelines, and the features of kapture's dataset downloader). Keypoints:
``keypoints.txt`` (``name, dtype, dsize``) and one raw little-endian ``<image_path>.kpt`` (N x
dsize, columns 0 and 1 are x, y, already in the COLMAP pixel convention) per image; descriptors:
``descriptors.txt`` (``name, dtype, dsize, keypoints_type, metric_type``) and
``<image_path>.desc`` (N x dsize) in keypoint order. The files may instead be in
``keypoints.tar`` / ``descriptors.tar`` beside the table (this project's earlier
``<type>.tar`` beside the type folder is read too). ``kapture_roots`` lists kaptures (e.g.
mapping and query) or dataset folders, searched in the order given; a dataset folder's own
``mapping/`` and ``query/`` kaptures are searched after it.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from ..formats.features_io import LocalFeatures
from ..formats.kapture_features import find_feature_folder
from ._common import ParamSpec, Progress, l2_normalize_rows, str_list_param, str_param

PARAMS = ParamSpec(
    "precomputed",
    kapture_roots=(None, lambda where, v: _roots(where, v)),
    keypoints_type=(None, lambda where, v: _required_str(where, v)),
    # Descriptors are usually stored under the keypoints' type name; another name may be given.
    descriptors_type=(None, str_param(allow_none=True)),
)


def _roots(where, value):
    if value is None:
        raise ValueError(f"{where} is required: the kapture folders (e.g. mapping and query) "
                         "that hold reconstruction/keypoints and reconstruction/descriptors")
    return str_list_param()(where, value)


def _required_str(where, value):
    if value is None:
        raise ValueError(f"{where} is required: the folder name under "
                         "reconstruction/keypoints/ (e.g. r2d2_WASF_N8_big)")
    return str_param()(where, value)


class PrecomputedFeatures:
    """Reader of one keypoints type (and its descriptors) across several kaptures."""

    def __init__(self, params: dict):
        p = PARAMS(params)
        self.keypoints_type = p["keypoints_type"]
        self.descriptors_type = p["descriptors_type"] or p["keypoints_type"]
        # (root, keypoint folder, descriptor folder, kpt dtype, kpt size, desc dtype, desc size)
        self.sources = []
        searched = []
        try:
            for root in p["kapture_roots"]:
                root = Path(root)
                if not root.is_dir():
                    raise FileNotFoundError(f"{root}: kapture folder not found (parameter "
                                            "'kapture_roots' of a precomputed local feature)")
                for place in [root] + [root / role for role in ("mapping", "query")
                                       if (root / role / "sensors").is_dir()]:
                    searched.append(str(place))
                    self._add_source(place)
            if not self.sources:
                raise FileNotFoundError(
                    f"no precomputed keypoints of type {self.keypoints_type!r}: none of "
                    f"{', '.join(searched)} holds reconstruction/keypoints/{self.keypoints_type}"
                    f" or local_features/{self.keypoints_type}/keypoints (or their .tar)")
            dims = {s[6] for s in self.sources}
            if len(dims) > 1:
                roots = ", ".join(str(s[0]) for s in self.sources)
                raise ValueError(f"precomputed descriptors of type {self.descriptors_type!r} "
                                 f"have different sizes {sorted(dims)} in {roots}")
        except BaseException:
            self.close()
            raise
        self.dim = dims.pop()

    def _add_source(self, root: Path) -> None:
        kpts = find_feature_folder(root, "keypoints", self.keypoints_type)
        descs = find_feature_folder(root, "descriptors", self.descriptors_type)
        if kpts is None and descs is None:
            return
        self.sources.append([root, kpts, descs])  # closed by close() whatever happens next
        if kpts is None or descs is None:
            kind, type_name = (("keypoints", self.keypoints_type) if kpts is None
                               else ("descriptors", self.descriptors_type))
            raise FileNotFoundError(
                f"{root}: has only half of the precomputed features of type "
                f"{self.keypoints_type!r}: no {kind} of type {type_name!r} (neither "
                f"reconstruction/{kind}/{type_name} nor local_features/{type_name}/{kind}, "
                "nor their .tar, is there)")
        k_dtype, k_size = kpts.dtype_and_size()
        d_dtype, d_size = descs.dtype_and_size()
        if k_size < 2:
            raise ValueError(f"{kpts.dir / kpts.table}: keypoints need at least 2 columns "
                             f"(x, y), dsize is {k_size}")
        d_header = descs.header()
        if len(d_header) >= 4 and d_header[3] and d_header[3] != self.keypoints_type:
            raise ValueError(f"{descs.dir / descs.table}: descriptors are of keypoints type "
                             f"{d_header[3]!r}, not {self.keypoints_type!r}")
        self.sources[-1] = (root, kpts, descs, k_dtype, k_size, d_dtype, d_size)

    def close(self):
        for source in self.sources:
            for folder in source[1:3]:
                if folder is not None:
                    folder.close()

    def __getitem__(self, name: str) -> LocalFeatures:
        for root, kpts, descs, k_dtype, k_size, d_dtype, d_size in self.sources:
            k = kpts.read_array(name, k_dtype, k_size)
            if k is None:
                continue
            d = descs.read_array(name, d_dtype, d_size)
            if d is None:
                raise ValueError(f"{descs.where}: {name}.desc is missing although "
                                 f"{kpts.where} has {name}.kpt")
            if len(k) != len(d):
                raise ValueError(f"{descs.path_of(name + '.desc')} has {len(d)} descriptors but "
                                 f"{kpts.path_of(name + '.kpt')} has {len(k)} keypoints")
            xy = k[:, :2].astype(np.float32)
            if not np.all(np.isfinite(xy)):
                raise ValueError(f"{kpts.path_of(name + '.kpt')}: non-finite keypoint "
                                 "coordinates")
            # The format stores no detector score.
            return LocalFeatures(xy, l2_normalize_rows(d.astype(np.float32)),
                                 np.ones(len(xy), np.float32))
        raise FileNotFoundError(
            f"image {name!r} has no precomputed keypoints of type {self.keypoints_type!r}: "
            f"{name}.kpt is in none of "
            f"{', '.join(str(s[1].where) for s in self.sources)}")

    def num_keypoints(self, name: str) -> int:
        """Keypoint count of an image (for checking match indices)."""
        for _root, kpts, _descs, k_dtype, k_size, *_ in self.sources:
            k = kpts.read_array(name, k_dtype, k_size)
            if k is not None:
                return len(k)
        raise FileNotFoundError(f"image {name!r} has no precomputed keypoints of type "
                                f"{self.keypoints_type!r}")


def check_inputs(params: dict) -> None:
    PrecomputedFeatures(params).close()


def extract_precomputed(params: dict, image_paths: list[str], image_names: list[str],
                        threads: int = 1, progress: Progress | None = None
                        ) -> dict[str, LocalFeatures]:
    reader = PrecomputedFeatures(params)
    try:
        out = {}
        for done, name in enumerate(image_names, start=1):
            out[name] = reader[name]
            if progress is not None:
                progress(done, len(image_names))
        return out
    finally:
        reader.close()
