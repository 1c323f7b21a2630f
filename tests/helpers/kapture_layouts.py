"""Write kapture feature files in the exact layouts of kapture 1.1 and kapture-localization.

Real binary files: tables with the ``# kapture format: 1.1`` header, raw little-endian arrays
(``.kpt``, ``.desc``, ``.gfeat``, ``.matches`` float64 N x 3), ``<kind>.tar`` archives beside
the table holding the same relative paths. A small dataset is built from Strecha images (linked,
not copied) with SIFT features computed on them.
"""
from __future__ import annotations

import io
import os
import tarfile
from pathlib import Path

import numpy as np

HEADER = "# kapture format: 1.1\n"
SUFFIX = {"keypoints": ".kpt", "descriptors": ".desc", "global_features": ".gfeat",
          "matches": ".matches"}
COLUMNS = {"keypoints": "# name, dtype, dsize\n",
           "descriptors": "# name, dtype, dsize, keypoints_type, metric_type\n",
           "global_features": "# name, dtype, dsize, metric_type\n"}


def _add_bytes(tar: tarfile.TarFile, name: str, data: bytes) -> None:
    info = tarfile.TarInfo(name)
    info.size = len(data)
    tar.addfile(info, io.BytesIO(data))


def write_feature_folder(folder: Path, kind: str, items: dict[str, np.ndarray], dtype: str,
                         table_row: str | None, as_tar: bool = False) -> None:
    """One type folder: its table (``table_row`` after the header) and one file per item.

    ``items`` maps an image name (a pair path ``a.overlapping/b`` for matches) to its array.
    With ``as_tar`` the files go into ``<kind>.tar`` in the folder, beside the table.
    """
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    if table_row is not None:
        (folder / f"{kind}.txt").write_text(HEADER + COLUMNS[kind] + table_row + "\n")
    np_dtype = np.dtype(dtype).newbyteorder("<")
    if as_tar:
        with tarfile.open(folder / f"{kind}.tar", "w") as tar:
            for name, array in items.items():
                _add_bytes(tar, name + SUFFIX[kind], np.asarray(array, np_dtype).tobytes())
        return
    for name, array in items.items():
        target = folder / (name + SUFFIX[kind])
        target.parent.mkdir(parents=True, exist_ok=True)
        target.write_bytes(np.asarray(array, np_dtype).tobytes())


def matches_items(matches: dict[tuple[str, str], np.ndarray]) -> dict[str, np.ndarray]:
    """{(img1, img2): (N, 3) [idx1, idx2, score]} -> kapture's ``img1.overlapping/img2`` names."""
    return {f"{a}.overlapping/{b}": np.asarray(m, np.float64) for (a, b), m in matches.items()}


def link_kapture_sensors(src: Path, dst: Path, names: list[str] | None = None) -> None:
    """Copy a kapture's sensors/ text files (keeping only ``names``' records) and link images."""
    sensors = dst / "sensors"
    sensors.mkdir(parents=True, exist_ok=True)
    for table in ("sensors.txt", "trajectories.txt", "records_camera.txt"):
        lines = (src / "sensors" / table).read_text().splitlines()
        if names is not None and table != "sensors.txt":
            records = [[f.strip() for f in r.split(",")]
                       for r in (src / "sensors/records_camera.txt").read_text().splitlines()
                       if r.strip() and not r.startswith("#")]
            keys = {(r[0], r[1]) for r in records if r[2] in names}
            lines = [line for line in lines if line.startswith("#") or not line.strip()
                     or tuple(f.strip() for f in line.split(",")[:2]) in keys]
        (sensors / table).write_text("\n".join(lines) + "\n")
    for name in names or []:
        target = sensors / "records_data" / name
        target.parent.mkdir(parents=True, exist_ok=True)
        os.symlink((src / "sensors" / "records_data" / name).resolve(), target)


def sift_features(image_path: str, n: int = 300) -> tuple[np.ndarray, np.ndarray]:
    """Keypoints (N, 4: x, y, scale, angle; COLMAP pixel convention) and uint8 SIFT (N, 128)."""
    import cv2

    image = cv2.imread(image_path, cv2.IMREAD_GRAYSCALE)
    if image is None:
        raise FileNotFoundError(image_path)
    sift = cv2.SIFT_create(n)
    keypoints, descriptors = sift.detectAndCompute(image, None)
    keypoints, descriptors = keypoints[:n], descriptors[:n]
    kpt = np.array([[k.pt[0] + 0.5, k.pt[1] + 0.5, k.size, k.angle] for k in keypoints],
                   np.float32)
    return kpt, np.clip(np.round(descriptors), 0, 255).astype(np.uint8)


def mutual_nn(d0: np.ndarray, d1: np.ndarray) -> np.ndarray:
    """(M, 3) float64 [idx0, idx1, L2 distance] of mutual nearest neighbours."""
    a, b = d0.astype(np.float32), d1.astype(np.float32)
    dist = np.sqrt(np.maximum((a ** 2).sum(1)[:, None] + (b ** 2).sum(1)[None] - 2 * a @ b.T, 0))
    nn01, nn10 = dist.argmin(1), dist.argmin(0)
    i = np.nonzero(nn10[nn01] == np.arange(len(a)))[0]
    return np.stack([i, nn01[i], dist[i, nn01[i]]], axis=1).astype(np.float64)


def thumbnail_descriptor(image_path: str) -> np.ndarray:
    """A small real global feature: the 8 x 6 grey thumbnail, mean-removed."""
    import cv2

    image = cv2.imread(image_path, cv2.IMREAD_GRAYSCALE)
    thumb = cv2.resize(image, (8, 6), interpolation=cv2.INTER_AREA).astype(np.float32).ravel()
    return (thumb - thumb.mean())[None]


RIG_TO_CAMERA = (0.9238795325112867, 0.0, 0.3826834323650898, 0.0, 0.1, -0.2, 0.05)


def build_dataset(strecha_root: Path, root: Path, mapping: list[str], query: list[str],
                  layout: str = "local_features", as_tar: bool = False,
                  feature_type: str = "sift_300", global_type: str = "thumb8x6",
                  method: str = "NN_no_gv", with_rig: bool = True) -> dict:
    """A small dataset of real Strecha images with features in the given layout.

    ``layout="local_features"``: kapture-localization's, beside the kaptures
    (``local_features/<type>/{keypoints,descriptors,<method>/matches}``,
    ``global_features/<type>/global_features``). ``layout="reconstruction"``: kapture 1.1's,
    inside each kapture (``mapping/reconstruction/...`` and ``query/reconstruction/...``; the
    matches, of mapping-query and mapping-mapping pairs, inside ``mapping/``).
    With ``with_rig`` the mapping kapture gets a ``sensors/rigs.txt`` whose rig holds the
    first mapping image's camera and a lidar and an IMU that sensors.txt does not have, and the
    first mapping image's pose is given for the rig (camera pose = rig-to-camera o world-to-rig).
    Returns the arrays written, for comparison.
    """
    root.mkdir(parents=True, exist_ok=True)
    link_kapture_sensors(strecha_root / "mapping", root / "mapping", mapping)
    link_kapture_sensors(strecha_root / "query", root / "query", query)
    out = {"keypoints": {}, "descriptors": {}, "global": {}, "matches": {}, "poses": {}}
    if with_rig:
        _make_rig(root / "mapping", mapping[0], out)
    for role, names in (("mapping", mapping), ("query", query)):
        for name in names:
            path = str(root / role / "sensors" / "records_data" / name)
            out["keypoints"][name], out["descriptors"][name] = sift_features(path)
            out["global"][name] = thumbnail_descriptor(path)
    pairs = [(a, b) for a in mapping for b in mapping if a < b]
    pairs += [(min(q, m), max(q, m)) for q in query for m in mapping]
    for a, b in pairs:
        out["matches"][(a, b)] = mutual_nn(out["descriptors"][a], out["descriptors"][b])
    kpt_row = "sift, float32, 4"
    desc_row = f"sift, uint8, 128, {feature_type}, L2"
    gf_row = "thumb, float32, 48, L2"
    if layout == "local_features":
        base = root / "local_features" / feature_type
        write_feature_folder(base / "keypoints", "keypoints", out["keypoints"], "float32",
                             kpt_row, as_tar)
        write_feature_folder(base / "descriptors", "descriptors", out["descriptors"], "uint8",
                             desc_row, as_tar)
        write_feature_folder(base / method / "matches", "matches", matches_items(out["matches"]),
                             "float64", None, as_tar)
        write_feature_folder(root / "global_features" / global_type / "global_features",
                             "global_features", out["global"], "float32", gf_row, as_tar)
    elif layout == "reconstruction":
        for role, names in (("mapping", mapping), ("query", query)):
            recon = root / role / "reconstruction"
            pick = lambda d: {n: d[n] for n in names}  # noqa: E731
            write_feature_folder(recon / "keypoints" / feature_type, "keypoints",
                                 pick(out["keypoints"]), "float32", kpt_row, as_tar)
            write_feature_folder(recon / "descriptors" / feature_type, "descriptors",
                                 pick(out["descriptors"]), "uint8", desc_row, as_tar)
            write_feature_folder(recon / "global_features" / global_type, "global_features",
                                 pick(out["global"]), "float32", gf_row, as_tar)
        write_feature_folder(root / "mapping" / "reconstruction" / "matches" / feature_type,
                             "matches", matches_items(out["matches"]), "float64", None, as_tar)
    else:
        raise ValueError(layout)
    return out


def _make_rig(kapture: Path, name: str, out: dict) -> None:
    """Give ``name``'s pose through a rig that also names two sensors the kapture lacks."""
    from locbench.geometry.rigid import compose, quaternion_to_rotation, rotation_to_quaternion

    sensors = kapture / "sensors"
    records = [l.split(",") for l in (sensors / "records_camera.txt").read_text().splitlines()
               if l.strip() and not l.startswith("#")]
    stamp, camera = next((r[0].strip(), r[1].strip()) for r in records if r[2].strip() == name)
    lines = (sensors / "trajectories.txt").read_text().splitlines()
    kept, pose = [], None
    for line in lines:
        fields = [f.strip() for f in line.split(",")]
        if not line.startswith("#") and fields[:2] == [stamp, camera]:
            pose = tuple(float(v) for v in fields[2:])
            continue
        kept.append(line)
    # world-to-rig = (rig-to-camera)^-1 o world-to-camera, so that composing gives the pose back.
    r = quaternion_to_rotation(np.array(RIG_TO_CAMERA[:4]))
    inv_q = rotation_to_quaternion(r.T)
    inv_t = -r.T @ np.array(RIG_TO_CAMERA[4:])
    q, t = compose(inv_q, inv_t, pose[:4], pose[4:])
    kept.append(f"{stamp}, platform, " + ", ".join(repr(float(v)) for v in [*q, *t]))
    (sensors / "trajectories.txt").write_text("\n".join(kept) + "\n")
    (sensors / "rigs.txt").write_text(
        HEADER + "# rig_device_id, sensor_device_id, qw, qx, qy, qz, tx, ty, tz\n"
        + f"platform, {camera}, " + ", ".join(repr(v) for v in RIG_TO_CAMERA) + "\n"
        + "platform, lidar_top, 1, 0, 0, 0, 0, 0, 1.5\n"
        + "platform, imu, 1, 0, 0, 0, 0.2, 0, 0\n")
    out["poses"][name] = pose
