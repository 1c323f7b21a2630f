"""Dataset import: kapture and COLMAP readers, the canonical file, and bad input."""
import shutil

import numpy as np
import pytest

from locbench.formats.dataset import Camera, Dataset, DatasetError
from locbench.geometry.rigid import camera_center, quaternion_to_rotation, rotation_to_quaternion
from locbench.formats.kapture import read_kapture_dataset, write_kapture


def test_strecha_counts_and_poses(strecha, strecha_root):
    assert len(strecha.images) == 46
    assert len(strecha.mapping) == 35 and len(strecha.queries) == 11
    assert strecha.subsets == ["all"] and all(q.subsets == ("all",) for q in strecha.queries)
    # The scenes are moved to x = 1000 * i metres: every camera centre sits near its scene.
    for im in strecha.images:
        scene = ["fountain-P11", "Herz-Jesus-P25", "entry-P10"].index(im.name.split("/")[0])
        assert abs(im.center[0] - 1000 * scene) < 100
    # Poses are read exactly as written in trajectories.txt.
    first = (strecha_root / "mapping/sensors/trajectories.txt").read_text().splitlines()[2]
    values = [float(v) for v in first.split(",")[2:]]
    assert strecha.mapping[0].pose == tuple(values)


def test_poses_round_trip_through_writer_and_canonical_file(strecha, tmp_path):
    for role, images in (("mapping", strecha.mapping), ("query", strecha.queries)):
        records = [(i, im.camera, im.name) for i, im in enumerate(images)]
        poses = {(i, im.camera): im.pose for i, im in enumerate(images)}
        cams = {im.camera: strecha.camera_of(im) for im in images}
        write_kapture(tmp_path / "copy" / role, cams, records, poses)
        for im in images:
            target = tmp_path / "copy" / role / "sensors" / "records_data" / im.name
            target.parent.mkdir(parents=True, exist_ok=True)
            target.symlink_to(im.path)
    copy = read_kapture_dataset("strecha", tmp_path / "copy")
    assert [im.pose for im in copy.images] == [im.pose for im in strecha.images]
    strecha.write(tmp_path / "dataset.json")
    again = Dataset.read(tmp_path / "dataset.json")
    assert [im.pose for im in again.images] == [im.pose for im in strecha.images]
    assert again.cameras == strecha.cameras


def test_rotation_quaternion_round_trip():
    rng = np.random.default_rng(0)
    for q in rng.normal(size=(20, 4)):
        q /= np.linalg.norm(q)
        q = q if q[0] >= 0 else -q
        np.testing.assert_allclose(rotation_to_quaternion(quaternion_to_rotation(q)), q, atol=1e-12)
    R = quaternion_to_rotation(np.array([0.5, 0.5, 0.5, 0.5]))
    assert np.allclose(camera_center(np.array([1.0, 0, 0, 0]), np.array([1.0, 2, 3])), [-1, -2, -3])
    assert np.allclose(R @ R.T, np.eye(3))


def _broken_copy(strecha_root, tmp_path):
    root = tmp_path / "broken"
    for role in ("mapping", "query"):
        (root / role / "sensors").mkdir(parents=True)
        for name in ("sensors.txt", "records_camera.txt", "trajectories.txt"):
            shutil.copy(strecha_root / role / "sensors" / name, root / role / "sensors" / name)
        (root / role / "sensors" / "records_data").symlink_to(
            strecha_root / role / "sensors" / "records_data")
    return root


def _edit_line(path, line_number, new_line):
    lines = path.read_text().splitlines()
    lines[line_number - 1] = new_line
    path.write_text("\n".join(lines) + "\n")


def test_trajectory_naming_a_missing_record(strecha_root, tmp_path):
    root = _broken_copy(strecha_root, tmp_path)
    traj = root / "mapping/sensors/trajectories.txt"
    with traj.open("a") as f:
        f.write("999, cam_fountain-P11, 1, 0, 0, 0, 0, 0, 0\n")
    n = len(traj.read_text().splitlines())
    with pytest.raises(DatasetError, match=rf"trajectories.txt, line {n}: .*999.*no image"):
        read_kapture_dataset("broken", root)


@pytest.mark.parametrize("quaternion, problem", [("2, 0, 0, 0", "norm 2"),
                                                 ("nan, 0, 0, 0", "non-finite")])
def test_bad_quaternion(strecha_root, tmp_path, quaternion, problem):
    root = _broken_copy(strecha_root, tmp_path)
    _edit_line(root / "query/sensors/trajectories.txt", 3,
               f"2, cam_fountain-P11, {quaternion}, 0, 0, 0")
    with pytest.raises(DatasetError, match=rf"query/sensors/trajectories.txt, line 3: .*{problem}"):
        read_kapture_dataset("broken", root)


def test_unknown_camera_model(strecha_root, tmp_path):
    root = _broken_copy(strecha_root, tmp_path)
    _edit_line(root / "mapping/sensors/sensors.txt", 3,
               "cam_fountain-P11, f, camera, FISHEYE_9000, 768, 512, 1, 2, 3")
    with pytest.raises(DatasetError, match=r"sensors.txt, line 3: unknown camera model 'FISHEYE_9000'"):
        read_kapture_dataset("broken", root)


def test_missing_image_file(strecha_root, tmp_path):
    root = _broken_copy(strecha_root, tmp_path)
    with (root / "query/sensors/records_camera.txt").open("a") as f:
        f.write("77, cam_entry-P10, entry-P10/9999.jpg\n")
    with pytest.raises(DatasetError, match=r"entry-P10/9999.jpg: image file of query image"):
        read_kapture_dataset("broken", root)


def test_subset_lists(strecha_root, tmp_path):
    root = _broken_copy(strecha_root, tmp_path)
    (root / "day.txt").write_text("fountain-P11/0002.jpg\nentry-P10/0006.jpg\n")
    (root / "night.txt").write_text("# comment\nHerz-Jesus-P25/0002.jpg\n")
    dataset = read_kapture_dataset("two", root, {"day": "day.txt", "night": "night.txt"})
    assert [q.name for q in dataset.queries_in("day")] == ["fountain-P11/0002.jpg",
                                                           "entry-P10/0006.jpg"]
    assert len(dataset.queries_in("night")) == 1
    (root / "bad.txt").write_text("fountain-P11/0000.jpg\n")  # a mapping image, not a query
    with pytest.raises(DatasetError, match=r"bad.txt, line 1: .*fountain-P11/0000.jpg"):
        read_kapture_dataset("bad", root, {"bad": "bad.txt"})


def test_canonical_dataset_rejects_duplicates_and_empty_mapping():
    cam = {"c": Camera("PINHOLE", 10, 10, (5.0, 5.0, 5.0, 5.0))}
    from locbench.formats.dataset import Image
    pose = (1.0, 0, 0, 0, 0, 0, 0)
    with pytest.raises(DatasetError, match="duplicate image name 'a.jpg'"):
        Dataset("d", cam, [Image("a.jpg", "mapping", "/x", "c", pose),
                           Image("a.jpg", "query", "/y", "c", pose, ("all",))])
    with pytest.raises(DatasetError, match="mapping set is empty"):
        Dataset("d", cam, [Image("q.jpg", "query", "/y", "c", pose, ("all",))])


def test_colmap_model_round_trip(strecha, tmp_path):
    import pycolmap

    from locbench.formats.colmap_io import read_colmap_dataset

    rec = pycolmap.Reconstruction()
    camera_ids = {}
    for cam_name, cam in strecha.cameras.items():
        camera_ids[cam_name] = len(camera_ids) + 1
        rec.add_camera_with_trivial_rig(pycolmap.Camera(
            model=cam.model, width=cam.width, height=cam.height, params=list(cam.params),
            camera_id=camera_ids[cam_name]))
    for image_id, im in enumerate(strecha.images, start=1):
        qw, qx, qy, qz = im.qvec
        pose = pycolmap.Rigid3d(pycolmap.Rotation3d(np.array([qx, qy, qz, qw])), im.tvec)
        image = pycolmap.Image(name=im.name, camera_id=camera_ids[im.camera], image_id=image_id)
        rec.add_image_with_trivial_frame(image, pose)
    (tmp_path / "model").mkdir()
    rec.write_text(str(tmp_path / "model"))
    (tmp_path / "queries.txt").write_text("\n".join(q.name for q in strecha.queries))
    images_dir = tmp_path / "images"
    for im in strecha.images:
        (images_dir / im.name).parent.mkdir(parents=True, exist_ok=True)
        (images_dir / im.name).symlink_to(im.path)
    copy = read_colmap_dataset("strecha-colmap", tmp_path / "model", images_dir,
                               tmp_path / "queries.txt")
    assert len(copy.mapping) == 35 and len(copy.queries) == 11
    for im in strecha.images:
        other = copy.image(im.name)
        assert other.role == im.role
        np.testing.assert_allclose(other.pose, im.pose, atol=1e-9)


def test_image_checks(strecha, tmp_path):
    import copy

    from locbench.formats.image_check import check_dataset_images, header_size

    strecha = copy.deepcopy(strecha)  # the fixture is shared by the session

    assert header_size(strecha.images[0].path) == (768, 512)
    check_dataset_images(strecha, decode=True, threads=2)
    data = open(strecha.images[3].path, "rb").read()
    truncated = tmp_path / "truncated.jpg"
    truncated.write_bytes(data[: len(data) // 2])
    garbage = tmp_path / "garbage.jpg"
    garbage.write_bytes(b"\xff\xd8not a jpeg at all" * 10)
    import cv2
    small = tmp_path / "small.jpg"
    cv2.imwrite(str(small), cv2.resize(cv2.imread(strecha.images[3].path), (384, 256)))
    for path, message in ((truncated, "truncated"), (garbage, "corrupt"),
                          (small, "is 384x256 pixels but its camera says 768x512")):
        strecha.images[3].path = str(path)
        with pytest.raises(DatasetError, match=message) as error:
            check_dataset_images(strecha, decode=True)
        assert str(path) in str(error.value)


def test_submission_names():
    from locbench.localization.query_results import submission_name

    assert submission_name("night/rear/1418235223450115.jpg", components=2) == "rear/1418235223450115.jpg"
    assert submission_name("query/night/nexus5x/IMG_1.jpg", basename=True) == "IMG_1.jpg"
    assert submission_name("a/b.jpg", prefix="x_") == "x_a/b.jpg"


def test_rig_poses_are_composed(strecha, tmp_path):
    """A trajectory given for a rig: camera pose = rig-to-camera o world-to-rig."""
    from locbench.geometry.rigid import compose

    by_camera = {}
    for im in strecha.mapping:
        by_camera.setdefault(im.camera, im)
    images = list(by_camera.values())[:2]  # a rig of two distinct cameras
    cams = {im.camera: strecha.camera_of(im) for im in images}
    root = tmp_path / "rig"
    write_kapture(root / "mapping", cams, [(i, im.camera, im.name) for i, im in enumerate(images)], {})
    rig_to_cam = (0.9238795325112867, 0.0, 0.3826834323650898, 0.0, 0.1, -0.2, 0.05)
    with open(root / "mapping/sensors/rigs.txt", "w") as f:
        f.write("# kapture format: 1.1\n")
        for im in images:
            f.write(f"rig, {im.camera}, " + ", ".join(repr(v) for v in rig_to_cam) + "\n")
    with open(root / "mapping/sensors/trajectories.txt", "a") as f:
        for i, im in enumerate(images):
            f.write(f"{i}, rig, " + ", ".join(repr(v) for v in im.pose) + "\n")
    for im in images:
        target = root / "mapping/sensors/records_data" / im.name
        target.parent.mkdir(parents=True, exist_ok=True)
        target.symlink_to(im.path)
    query = strecha.queries[0]
    write_kapture(root / "query", {query.camera: strecha.camera_of(query)},
                  [(0, query.camera, query.name)], {(0, query.camera): query.pose})
    (root / "query/sensors/records_data" / query.name).parent.mkdir(parents=True)
    (root / "query/sensors/records_data" / query.name).symlink_to(query.path)
    dataset = read_kapture_dataset("rig", root)
    for im in images:
        q, t = compose(rig_to_cam[:4], rig_to_cam[4:], im.qvec, im.tvec)
        np.testing.assert_allclose(dataset.image(im.name).pose, [*q, *t], atol=1e-12)
