"""Geometry and SfM: rigid-body conventions, viewing frusta, and the 3D models.

``rigid`` (poses, rotations, quaternions: the conventions every stage shares), ``frustum``
(image pairs by the overlap of viewing frusta), ``sfm`` (triangulation with known poses, the
global map and its index, model files).
"""
