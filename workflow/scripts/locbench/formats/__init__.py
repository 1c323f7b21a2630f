"""Formats and interchange: the canonical dataset, and the files of other tools.

``dataset`` (the canonical dataset every stage reads), ``kapture`` and ``kapture_features``
(kapture 1.1), ``colmap_io`` (COLMAP models as input), ``hloc`` (hloc's HDF5 files and pairs
lists), ``precomputed`` (global descriptors computed by other tools), ``features_io`` (this
project's HDF5 files of features, matches and global descriptors), ``image_check`` (a
dataset's images at import).
"""
