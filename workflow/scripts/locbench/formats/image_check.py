"""Checks of the image files at import: present, decodable, and of the size their camera says.

A wrong image size silently breaks every later stage (intrinsics no longer match the pixels),
and a corrupt JPEG fails deep inside a feature extractor; both are caught here instead, with
the image named.
"""
from __future__ import annotations

import struct
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

from .dataset import Dataset, DatasetError

JPEG_SOF_MARKERS = {0xC0, 0xC1, 0xC2, 0xC3, 0xC5, 0xC6, 0xC7, 0xC9, 0xCA, 0xCB, 0xCD, 0xCE, 0xCF}


def header_size(path: str | Path) -> tuple[int, int] | None:
    """(width, height) from a JPEG or PNG header without decoding; None for other formats."""
    with open(path, "rb") as f:
        head = f.read(26)
        if head[:8] == b"\x89PNG\r\n\x1a\n":
            width, height = struct.unpack(">II", head[16:24])
            return int(width), int(height)
        if head[:2] != b"\xff\xd8":
            return None
        f.seek(2)
        while True:
            byte = f.read(1)
            while byte and byte != b"\xff":
                byte = f.read(1)
            while byte == b"\xff":
                byte = f.read(1)
            if not byte:
                raise DatasetError(f"{path}: JPEG header ends before its frame size; the file is corrupt")
            marker = byte[0]
            if marker in (0xD8, 0x01) or 0xD0 <= marker <= 0xD7:
                continue
            length_bytes = f.read(2)
            if len(length_bytes) < 2:
                raise DatasetError(f"{path}: truncated JPEG header; the file is corrupt")
            length = struct.unpack(">H", length_bytes)[0]
            if marker in JPEG_SOF_MARKERS:
                data = f.read(5)
                if len(data) < 5:
                    raise DatasetError(f"{path}: truncated JPEG frame header; the file is corrupt")
                height, width = struct.unpack(">HH", data[1:5])
                return int(width), int(height)
            f.seek(length - 2, 1)


def check_image(path: str, expected: tuple[int, int], decode: bool, where: str) -> None:
    if not Path(path).is_file():
        raise DatasetError(f"{path}: image file of {where} is missing")
    try:
        size = header_size(path)
    except OSError as error:
        raise DatasetError(f"{path}: cannot read image of {where}: {error}") from error
    if decode:
        import cv2

        image = cv2.imread(path, cv2.IMREAD_UNCHANGED)
        if image is None:
            raise DatasetError(f"{path}: image of {where} cannot be decoded (corrupt or not an "
                               "image); replace the file or remove the image from the dataset")
        size = (int(image.shape[1]), int(image.shape[0]))
        if path.lower().endswith((".jpg", ".jpeg")):
            with open(path, "rb") as f:
                f.seek(-2, 2)
                # libjpeg decodes a truncated file with a gray bottom and only a warning.
                if f.read(2) != b"\xff\xd9":
                    raise DatasetError(f"{path}: JPEG of {where} is truncated (no end-of-image "
                                       "marker); the file is corrupt")
    if size is not None and size != tuple(expected):
        raise DatasetError(f"{path}: image of {where} is {size[0]}x{size[1]} pixels but its camera "
                           f"says {expected[0]}x{expected[1]}; fix the intrinsics or the image")


def check_dataset_images(dataset: Dataset, decode: bool = True, threads: int = 1) -> None:
    """Raise DatasetError naming the first bad image (missing, corrupt or of the wrong size)."""
    jobs = [(im.path, (dataset.camera_of(im).width, dataset.camera_of(im).height),
             f"{im.role} image {im.name!r}") for im in dataset.images]
    with ThreadPoolExecutor(max(1, threads)) as pool:
        for future in [pool.submit(check_image, path, size, decode, where)
                       for path, size, where in jobs]:
            future.result()
