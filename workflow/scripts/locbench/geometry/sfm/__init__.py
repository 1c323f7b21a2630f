"""Structure from motion with camera poses known: the global map of Task 2b, the local models of
Task 2a and the ground-truth model of covisibility.

- ``posed``: images with known poses, pose conversions to and from pycolmap, the checks of
  verified matches that both triangulators make;
- ``colmap_triangulation``: COLMAP's point_triangulator and a points-only bundle adjustment
  (the global map and the ground-truth model);
- ``fast_triangulation``: the same problem solved in memory (Task 2a's local models);
- ``map_index``: what localization needs from a model (keypoint -> 3D point);
- ``map_parts``: the global map's spatial parts, and how a query chooses among them;
- ``model_io``: COLMAP model files, their statistics, the points each image observes.
"""
from .colmap_triangulation import (GLOBAL_MAP_SETTINGS, LOCAL_MODEL_SETTINGS, ColmapSettings,
                                   KeptKeypoints, quiet_colmap, reconstruction_with_known_poses,
                                   refine_points, triangulate_known_poses,
                                   triangulate_known_poses_compact)
from .fast_triangulation import triangulate_tracks_known_poses
from .map_index import MapIndex
from .map_parts import MapPartition, partition_centers, partition_dataset
from .model_io import (model_statistics, point_observations, read_model, reprojection_errors,
                       write_model)
from .posed import (PosedImage, TriangulationError, pose_from_rigid, posed_images,
                    pycolmap_camera, rigid_from_pose)

__all__ = ["GLOBAL_MAP_SETTINGS", "LOCAL_MODEL_SETTINGS", "ColmapSettings", "KeptKeypoints",
           "MapIndex", "MapPartition", "partition_centers", "partition_dataset",
           "triangulate_known_poses_compact",
           "PosedImage", "TriangulationError", "model_statistics", "point_observations",
           "pose_from_rigid", "posed_images", "pycolmap_camera", "quiet_colmap",
           "read_model", "reconstruction_with_known_poses", "refine_points",
           "reprojection_errors", "rigid_from_pose", "triangulate_known_poses",
           "triangulate_tracks_known_poses", "write_model"]
