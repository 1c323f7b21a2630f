"""Synthetic benchmark scenes: the embedded default datasets, rendered as kapture.

Modules: ``scene`` (representation and shared constants), ``textures`` (procedural
textures), ``layouts`` (the scene kinds' geometry and lighting), ``renderer`` (rendering, exact
visibility, query degradations), ``views`` (trajectories), ``generate`` (the dataset folder),
``illumination`` (light levels between day and night, the queries rendered again at one).

Three scene kinds mirror the paper's datasets:

- ``handheld`` (Aachen-like): three squares (40 x 40 m each) side by side, each enclosed by
  textured facades that hide it from the others, with a few free-standing blocks; hand-held
  database views on two loops per square, queries a few metres and up to ~35 degrees away from
  the database; query subsets ``day`` and ``night``.
- ``driving`` (RobotCar-like): a winding 300 m street between facades (its bends hide what
  lies beyond them); one forward-looking database traversal; day and night query traversals
  within 1 m laterally and 5 degrees in heading of it.
- ``indoor`` (Baidu-like): a 60 m shopping corridor whose storefronts repeat a few templates;
  queries with free orientation, blur, noise, compression and people in front; subset ``all``.

Geometry is a set of one-sided textured rectangles (metres, world z up). Rendering is exact
ray-plane intersection per pixel with a z-buffer, so every image comes with its exact depth map
(camera z, ``inf`` where the ray meets nothing). Textures are procedural, generated from the
seed, packed into one mip-mapped atlas and sampled trilinearly (which keeps distant and grazing
surfaces from aliasing, so local features stay repeatable between views).

Ground-truth visibility is exact: a fixed set of surface points (ids 0..P-1) is observed by an
image iff the point projects into the image, in front of the camera, on the front side of its
surface, no surface lies between it and the camera (ray test against every rectangle), and the
rendered depth at its pixel agrees with its depth (which also removes points hidden by query
occluders and points on silhouette pixels). A visible point counts as observed only where a
local feature could be matched (the paper's covisibility relevance comes from an SfM model):
below OBSERVATION_INCIDENCE and within OBSERVATION_RANGE of its scene kind (65 degrees in the
squares and the street; 55 degrees and 20 m in the corridor). The observations are written as
kapture ``reconstruction/`` files with keypoints type ``groundtruth``; feature_id is the index
of the projection in the image's ``groundtruth`` keypoints file.

Everything random is drawn from generators seeded by (seed, scene kind, purpose, index), so a
seed gives byte-identical output.
"""
from .generate import generate_scene, view_rng
from .layouts import build_scene
from .renderer import render, visible_points
from .scene import (OBSERVATION_INCIDENCE, OBSERVATION_RANGE, SCENE_KINDS, SUBSETS, Scene,
                    intrinsics, scene_extent)

__all__ = ["OBSERVATION_INCIDENCE", "OBSERVATION_RANGE", "SCENE_KINDS", "SUBSETS", "Scene",
           "build_scene", "generate_scene", "intrinsics", "render", "scene_extent", "view_rng",
           "visible_points"]
