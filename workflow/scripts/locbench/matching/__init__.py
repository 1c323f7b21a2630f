"""Matching local features between images, and its geometric verification.

``mutual_nn`` (mutual nearest neighbours of L2-normalised descriptors, batched on the CPU),
``lightglue`` (LightGlue), ``verification`` (two-view verification: known poses or
essential-matrix RANSAC). The local features themselves are in ``locbench.local_features``.
"""
