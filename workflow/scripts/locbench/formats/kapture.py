"""kapture 1.1 text format: the reader of benchmark datasets and the writer of synthetic scenes.

A benchmark dataset is a folder with two kaptures, ``mapping/`` and ``query/``. Only the files
the benchmark needs are read: ``sensors/sensors.txt``, ``sensors/records_camera.txt``,
``sensors/trajectories.txt``, ``sensors/rigs.txt`` and, for ground-truth visibility,
``reconstruction/points3d.txt`` and ``reconstruction/observations.txt``.

What kapture itself accepts is accepted here: rigs.txt rows naming sensors the kapture does not
have are ignored, and poses of rigs or non-camera sensors at timestamps without an image are
allowed. The feature files that other tools write beside or inside the kaptures (keypoints,
descriptors, global features, matches) are found by ``kapture_features.find_feature_folder``, in the
layouts of kapture 1.1 and of kapture-localization's pipelines and dataset downloads.
"""
from __future__ import annotations

import os
from collections import defaultdict
from pathlib import Path

import numpy as np

from .dataset import CAMERA_MODEL_PARAMS, Camera, Dataset, DatasetError, Image, check_pose
from ..geometry.rigid import compose
from ..infra.io_utils import atomic_path

HEADER = "# kapture format: 1.1"


def _rows(path: Path):
    """Yield (line number, fields) of a kapture CSV file, skipping comments and blank lines."""
    try:
        text = path.read_text(encoding="utf-8")
    except OSError as error:
        raise DatasetError(f"{path}: cannot read: {error}") from error
    for number, line in enumerate(text.splitlines(), start=1):
        stripped = line.strip()
        if not stripped or stripped.startswith("#"):
            continue
        yield number, [field.strip() for field in stripped.split(",")]


def _floats(values, path, number, what):
    try:
        out = [float(v) for v in values]
    except ValueError as error:
        raise DatasetError(f"{path}, line {number}: {what} must be numbers, got {values}") from error
    return out


def read_sensors(path: Path) -> tuple[dict[str, Camera], set[str]]:
    """Cameras by sensor id, and the ids of every sensor (cameras and others)."""
    cameras: dict[str, Camera] = {}
    sensors: set[str] = set()
    for number, fields in _rows(path):
        if len(fields) < 3:
            raise DatasetError(f"{path}, line {number}: expected 'sensor_device_id, name, "
                               f"sensor_type, [params]+', got {fields}")
        sensor_id, _name, sensor_type, params = fields[0], fields[1], fields[2], fields[3:]
        if sensor_id in sensors:
            raise DatasetError(f"{path}, line {number}: sensor id {sensor_id!r} is defined twice")
        sensors.add(sensor_id)
        if sensor_type != "camera":
            continue
        if len(params) < 3:
            raise DatasetError(f"{path}, line {number}: a camera needs 'model, width, height, "
                               f"params...', got {params}")
        model = params[0]
        if model not in CAMERA_MODEL_PARAMS:
            raise DatasetError(f"{path}, line {number}: unknown camera model {model!r} for sensor "
                               f"{sensor_id!r}; supported: {', '.join(CAMERA_MODEL_PARAMS)}")
        width, height = _floats(params[1:3], path, number, "width and height")
        values = _floats(params[3:], path, number, "camera parameters")
        if len(values) != CAMERA_MODEL_PARAMS[model]:
            raise DatasetError(f"{path}, line {number}: camera model {model} takes "
                               f"{CAMERA_MODEL_PARAMS[model]} parameters, got {len(values)}")
        cameras[sensor_id] = Camera(model, int(width), int(height), tuple(values))
    return cameras, sensors


def _read_poses(path: Path, key_fields: int) -> dict[tuple, tuple[tuple[float, ...], int]]:
    """Rows ``key..., qw, qx, qy, qz, tx, ty, tz`` -> {key: (pose, line number)}."""
    poses = {}
    for number, fields in _rows(path):
        if len(fields) != key_fields + 7:
            raise DatasetError(f"{path}, line {number}: expected {key_fields} key fields and 7 "
                               f"pose values (qw qx qy qz tx ty tz), got {len(fields)} fields")
        key = tuple(fields[:key_fields])
        pose = tuple(_floats(fields[key_fields:], path, number, "pose values"))
        check_pose(pose, f"{path}, line {number}")
        if key in poses:
            raise DatasetError(f"{path}, line {number}: {', '.join(key)} appears twice")
        poses[key] = (pose, number)
    return poses


def read_records(path: Path) -> list[tuple[str, str, str, int]]:
    """(timestamp, device_id, image_path, line number) of every camera record."""
    records = []
    for number, fields in _rows(path):
        if len(fields) != 3:
            raise DatasetError(f"{path}, line {number}: expected 'timestamp, device_id, "
                               f"image_path', got {fields}")
        timestamp, device, image_path = fields
        try:
            int(timestamp)
        except ValueError as error:
            raise DatasetError(f"{path}, line {number}: timestamp {timestamp!r} is not an "
                               "integer") from error
        records.append((timestamp, device, image_path, number))
    return records


def read_kapture_images(root: Path, role: str) -> tuple[dict[str, Camera], list[Image]]:
    """Cameras and images (with world-to-camera poses where known) of one kapture."""
    sensors_dir = root / "sensors"
    sensors_file = sensors_dir / "sensors.txt"
    if not sensors_file.is_file():
        raise DatasetError(f"{sensors_file}: missing; a kapture needs sensors/sensors.txt")
    cameras, sensor_ids = read_sensors(sensors_file)
    records_file = sensors_dir / "records_camera.txt"
    if not records_file.is_file():
        raise DatasetError(f"{records_file}: missing; the {role} kapture lists no images")
    records = read_records(records_file)

    rigs, empty_rigs = read_rigs(sensors_dir / "rigs.txt", sensor_ids, set(cameras))
    trajectories_file = sensors_dir / "trajectories.txt"
    trajectories = _read_poses(trajectories_file, 2) if trajectories_file.is_file() else {}

    images = []
    used_trajectories = set()
    for timestamp, device, image_path, number in records:
        if device not in cameras:
            raise DatasetError(f"{records_file}, line {number}: image {image_path!r} is recorded "
                               f"by {device!r}, which is not a camera in {sensors_file}")
        pose = None
        if (timestamp, device) in trajectories:
            pose = trajectories[(timestamp, device)][0]
            used_trajectories.add((timestamp, device))
        else:
            for rig, members in rigs.items():
                if device in members and (timestamp, rig) in trajectories:
                    rig_pose = trajectories[(timestamp, rig)][0]
                    rig_to_cam = members[device]
                    # world-to-camera = rig-to-camera o world-to-rig
                    q, t = compose(rig_to_cam[:4], rig_to_cam[4:], rig_pose[:4], rig_pose[4:])
                    pose = tuple(q.tolist() + t.tolist())
                    used_trajectories.add((timestamp, rig))
                    break
        if pose is None and role == "mapping":
            # A database image needs a pose: say where it was looked for.
            posed_empty = [(rig, trajectories[(timestamp, rig)][1]) for rig in empty_rigs
                           if (timestamp, rig) in trajectories]
            if posed_empty:
                rig, line = posed_empty[0]
                raise DatasetError(
                    f"{records_file}, line {number}: mapping image {image_path!r} (camera "
                    f"{device!r}, timestamp {timestamp}) has no pose: {trajectories_file}, line "
                    f"{line} gives the pose of rig {rig!r}, but that rig has none of the cameras "
                    f"of {sensors_file} (rigs.txt names only "
                    f"{', '.join(map(repr, sorted(empty_rigs[rig])))}), so it cannot pose "
                    f"camera {device!r}")
            raise DatasetError(
                f"{records_file}, line {number}: mapping image {image_path!r} (camera {device!r}, "
                f"timestamp {timestamp}) has no pose: {trajectories_file} has no row for "
                f"({timestamp}, {device}) nor for a rig of that camera at that timestamp")
        path = sensors_dir / "records_data" / image_path
        images.append(Image(image_path, role, str(path.resolve()), device, pose))

    for key, (_pose, number) in trajectories.items():
        # kapture accepts poses of rigs and of sensors other than cameras at timestamps without
        # an image (e.g. lidar scans); a camera's pose must match one of its images.
        if key[1] in cameras and key not in used_trajectories:
            raise DatasetError(f"{trajectories_file}, line {number}: pose of timestamp {key[0]}, "
                               f"device {key[1]!r} matches no image in {records_file}")
    return cameras, images


def read_rigs(path: Path, sensor_ids: set[str], camera_ids: set[str]
              ) -> tuple[dict[str, dict[str, tuple]], dict[str, set[str]]]:
    """``sensors/rigs.txt``: rig -> camera -> rig-to-camera pose, and the rigs without cameras.

    As kapture reads it (kapture.io.csv.rigs_from_file): a row naming a sensor that is not in
    sensors.txt is ignored (datasets ship rigs.txt files that name every sensor of the platform,
    and kaptures that hold only some of them); a rig id that is also a sensor id is an error.
    Only camera members matter here; rigs left without any camera are returned apart, with the
    sensors rigs.txt names for them, so that a pose given for such a rig can be explained.
    """
    rigs: dict[str, dict[str, tuple]] = defaultdict(dict)
    named: dict[str, set[str]] = defaultdict(set)
    if not path.is_file():
        return {}, {}
    for (rig, sensor), (pose, number) in _read_poses(path, 2).items():
        if rig in sensor_ids:
            raise DatasetError(f"{path}, line {number}: rig id {rig!r} is also a sensor id in "
                               "sensors.txt; a rig id must not be a sensor id")
        named[rig].add(sensor)
        if sensor in camera_ids:
            rigs[rig][sensor] = pose
    empty = {rig: sensors for rig, sensors in named.items() if rig not in rigs}
    return dict(rigs), empty


def read_image_list(path: Path) -> list[tuple[str, int]]:
    try:
        lines = path.read_text(encoding="utf-8").splitlines()
    except OSError as error:
        raise DatasetError(f"{path}: cannot read the query subset list: {error}") from error
    return [(line.strip(), number) for number, line in enumerate(lines, start=1)
            if line.strip() and not line.strip().startswith("#")]


def read_kapture_dataset(name: str, root: str | os.PathLike, subsets: dict[str, str] | None = None,
                         check_files: bool = True, mapping_dir: str = "mapping",
                         query_dirs: list[str] | None = None) -> Dataset:
    """A benchmark dataset from ``root/mapping`` and ``root/query``.

    ``subsets`` maps a subset name to a text file (relative to ``root``) listing query image
    names, one per line; without it every query is in the subset ``all``.

    ``mapping_dir`` and ``query_dirs`` name other kapture folders under ``root``: kapture's
    downloader ships Aachen Day-Night v1.1 with ``query_day/`` and ``query_night/`` (and
    kapture-localization's tutorial merges them into ``query_all/``). With several query
    kaptures and no ``subsets``, each query kapture is a subset named after its folder.
    """
    root = Path(root)
    if not root.is_dir():
        raise DatasetError(f"{root}: dataset folder not found")
    query_dirs = list(query_dirs) if query_dirs else ["query"]
    if len(set(query_dirs)) != len(query_dirs) or mapping_dir in query_dirs:
        raise DatasetError(f"{root}: kapture folders {[mapping_dir, *query_dirs]} must differ")
    cameras: dict[str, Camera] = {}
    images: list[Image] = []
    folder_of: dict[str, str] = {}
    for role, folder in [("mapping", mapping_dir)] + [("query", q) for q in query_dirs]:
        role_root = root / folder
        if not role_root.is_dir():
            raise DatasetError(f"{role_root}: missing; a dataset needs its {role} kapture "
                               f"({folder}/)")
        role_cameras, role_images = read_kapture_images(role_root, role)
        for cam_id, cam in role_cameras.items():
            if cam_id in cameras and cameras[cam_id] != cam:
                # Same sensor id with other intrinsics in the other kapture: keep both, apart.
                cam_id_role = f"{role if len(query_dirs) == 1 else folder}:{cam_id}"
                cameras[cam_id_role] = cam
                for im in role_images:
                    if im.camera == cam_id:
                        im.camera = cam_id_role
            else:
                cameras[cam_id] = cam
        for im in role_images:
            folder_of[im.name] = folder
        images.extend(role_images)
    if check_files:
        for im in images:
            if not os.path.isfile(im.path):
                raise DatasetError(f"{im.path}: image file of {im.role} image {im.name!r} is "
                                   "missing")

    query_names = {im.name for im in images if im.role == "query"}
    subset_names = list(subsets) if subsets else ["all"]
    membership: dict[str, list[str]] = defaultdict(list)
    if subsets:
        for subset, list_file in subsets.items():
            list_path = root / list_file
            for image_name, number in read_image_list(list_path):
                if image_name not in query_names:
                    raise DatasetError(f"{list_path}, line {number}: query subset {subset!r} names "
                                       f"{image_name!r}, which is not a query image of {root}")
                membership[image_name].append(subset)
    if not subsets and len(query_dirs) > 1:
        subset_names = list(query_dirs)
    for im in images:
        if im.role == "query":
            if subsets:
                im.subsets = tuple(membership[im.name])
            else:
                im.subsets = (folder_of[im.name],) if len(query_dirs) > 1 else ("all",)
    return Dataset(name, cameras, images, subset_names, str(root.resolve()))


def read_observed_points(root: str | os.PathLike) -> dict[str, set[int]]:
    """Image name -> ids of the 3D points it observes (``reconstruction/observations.txt``)."""
    path = Path(root) / "reconstruction" / "observations.txt"
    observed: dict[str, set[int]] = defaultdict(set)
    for number, fields in _rows(path):
        if len(fields) < 2 or (len(fields) - 2) % 2:
            raise DatasetError(f"{path}, line {number}: expected 'point3d_id, keypoints_type, "
                               "[image_path, feature_id]*'")
        point = int(fields[0])
        for image_path in fields[2::2]:
            observed[image_path].add(point)
    return dict(observed)


# -- writer ---------------------------------------------------------------------------------

def _write_table(path: Path, header: str, rows) -> None:
    with atomic_path(path) as tmp, open(tmp, "w", encoding="utf-8") as out:
        out.write(HEADER + "\n")
        out.write(f"# {header}\n")
        for row in rows:
            out.write(", ".join(str(v) for v in row) + "\n")


def _format_pose(pose) -> list[str]:
    return [repr(float(v)) for v in pose]


def write_kapture(root: str | os.PathLike, cameras: dict[str, Camera],
                  records: list[tuple[int, str, str]], poses: dict[tuple[int, str], tuple]) -> None:
    """Write ``sensors/`` of a kapture (images themselves are written by the caller).

    records: (timestamp, camera_id, image_path); poses: (timestamp, camera_id) -> world-to-camera.
    Poses are written with full float precision so that they round-trip exactly.
    """
    sensors = Path(root) / "sensors"
    _write_table(sensors / "sensors.txt", "sensor_device_id, name, sensor_type, [sensor_params]+",
                 ([cam_id, cam_id, "camera", cam.model, cam.width, cam.height,
                   *[repr(float(p)) for p in cam.params]] for cam_id, cam in cameras.items()))
    _write_table(sensors / "records_camera.txt", "timestamp, device_id, image_path",
                 (list(r) for r in records))
    _write_table(sensors / "trajectories.txt", "timestamp, device_id, qw, qx, qy, qz, tx, ty, tz",
                 ([ts, cam, *_format_pose(pose)] for (ts, cam), pose in sorted(poses.items())))


def write_observations(root: str | os.PathLike, points3d: np.ndarray,
                       observations: dict[int, list[tuple[str, int]]],
                       keypoints_type: str = "groundtruth") -> None:
    """Write ``reconstruction/points3d.txt`` and ``observations.txt``."""
    reconstruction = Path(root) / "reconstruction"
    _write_table(reconstruction / "points3d.txt", "X, Y, Z",
                 ([repr(float(x)) for x in p] for p in np.asarray(points3d)))
    _write_table(reconstruction / "observations.txt",
                 "point3d_id, keypoints_type, [image_path, feature_id]*",
                 ([pid, keypoints_type, *[v for obs in observations[pid] for v in obs]]
                  for pid in sorted(observations) if observations[pid]))
