"""Structure from motion with camera poses known: the global map of Task 2b, the local models of
Task 2a and the ground-truth model of covisibility.

- ``posed``: images with known poses, pose conversions to and from pycolmap, the checks of
  verified matches that both triangulators make;
- ``colmap_triangulation``: COLMAP's point_triangulator and a points-only bundle adjustment
  (the global map and the ground-truth model);
- ``fast_triangulation``: the same problem solved in memory (Task 2a's local models);
- ``map_index``: what localization needs from a model (keypoint -> 3D point);
- ``model_io``: COLMAP model files, their statistics, the points each image observes.
"""
from .colmap_triangulation import (GLOBAL_MAP_SETTINGS, LOCAL_MODEL_SETTINGS, ColmapSettings,
                                   quiet_colmap, reconstruction_with_known_poses, refine_points,
                                   triangulate_known_poses)
from .fast_triangulation import triangulate_tracks_known_poses
from .map_index import MapIndex
from .model_io import (model_statistics, point_observations, read_model, reprojection_errors,
                       write_model)
from .posed import (PosedImage, TriangulationError, pose_from_rigid, posed_images,
                    pycolmap_camera, rigid_from_pose)

__all__ = ["GLOBAL_MAP_SETTINGS", "LOCAL_MODEL_SETTINGS", "ColmapSettings", "MapIndex",
           "PosedImage", "TriangulationError", "model_statistics", "point_observations",
           "pose_from_rigid", "posed_images", "pycolmap_camera", "quiet_colmap",
           "read_model", "reconstruction_with_known_poses", "refine_points",
           "reprojection_errors", "rigid_from_pose", "triangulate_known_poses",
           "triangulate_tracks_known_poses", "write_model"]
