"""What the machine is (CPU, BLAS, threads, load), and the compute threads of a run."""
from __future__ import annotations

import ctypes
import os
import platform
import re
import subprocess
from pathlib import Path

import numpy as np


def _openblas():
    """numpy's OpenBLAS (ctypes handle, symbol suffix) from the loaded libraries, or None."""
    try:
        with open("/proc/self/maps") as maps:
            paths = sorted({line.split()[-1] for line in maps
                            if "openblas" in line.lower() and ".so" in line})
    except OSError:
        return None
    for path in paths:
        try:
            lib = ctypes.CDLL(path)
        except OSError:
            continue
        for prefix, suffix in (("scipy_openblas_", "64_"), ("scipy_openblas_", ""),
                               ("openblas_", "64_"), ("openblas_", "")):
            if hasattr(lib, f"{prefix}get_num_threads{suffix}"):
                return lib, prefix, suffix, path
    return None


def blas_threads(set_to: int | None = None) -> int | None:
    """numpy's BLAS thread count (set it first when ``set_to`` is given); None if unknown.

    threadpoolctl is not installed here, so OpenBLAS is asked directly: numpy's and torch's
    products must run on the same number of threads for their FLOP rates to compare.
    """
    found = _openblas()
    if found is None:
        return None
    lib, prefix, suffix, _ = found
    if set_to is not None:
        setter = getattr(lib, f"{prefix}set_num_threads{suffix}", None)
        if setter is not None:
            setter.argtypes = [ctypes.c_int]
            setter(int(set_to))
    return int(getattr(lib, f"{prefix}get_num_threads{suffix}")())


def machine_info(threads: int) -> dict:
    import torch

    cpu_model, mhz = "unknown", None
    try:
        text = Path("/proc/cpuinfo").read_text()
        match = re.search(r"^model name\s*:\s*(.+)$", text, re.MULTILINE)
        cpu_model = match.group(1).strip() if match else cpu_model
        match = re.search(r"^cpu MHz\s*:\s*([\d.]+)$", text, re.MULTILINE)
        mhz = float(match.group(1)) if match else None
        flags = re.search(r"^flags\s*:\s*(.+)$", text, re.MULTILINE)
        simd = sorted({f for f in (flags.group(1).split() if flags else [])
                       if f in ("avx", "avx2", "fma", "avx512f", "avx512_bf16", "amx_tile")})
    except OSError:
        simd = []
    blas = {}
    try:
        deps = np.show_config(mode="dicts").get("Build Dependencies", {})
        blas = {key: deps.get("blas", {}).get(key) for key in ("name", "version",
                                                               "openblas configuration")}
    except Exception as error:  # the layout of show_config is not a stable API
        blas = {"error": str(error)}
    found = _openblas()
    if found is not None:
        lib, prefix, suffix, path = found
        core = getattr(lib, f"{prefix}get_corename{suffix}", None)
        if core is not None:
            core.restype = ctypes.c_char_p
            blas["corename"] = core().decode()
        blas["library"] = path
    blas["threads"] = blas_threads()
    try:
        affinity = len(os.sched_getaffinity(0))
    except AttributeError:
        affinity = os.cpu_count()
    try:
        memory_gb = round(os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES") / 2 ** 30, 1)
    except (ValueError, OSError):
        memory_gb = None
    try:
        uptime = subprocess.run(["uptime"], capture_output=True, text=True, timeout=5,
                                check=False).stdout.strip()
    except (OSError, subprocess.SubprocessError):
        uptime = ""
    import cv2
    import pycolmap
    return {
        "cpu_model": cpu_model, "cpu_mhz": mhz, "simd": simd, "logical_cpus": os.cpu_count(),
        "usable_cpus": affinity, "memory_gb": memory_gb, "platform": platform.platform(),
        "python": platform.python_version(), "numpy": np.__version__,
        "numpy_blas": blas, "torch": torch.__version__, "torch_threads": torch.get_num_threads(),
        "torch_interop_threads": torch.get_num_interop_threads(),
        "torch_blas": "MKL" if torch.backends.mkl.is_available() else "unknown",
        "opencv": cv2.__version__, "opencv_threads": cv2.getNumThreads(),
        "pycolmap": pycolmap.__version__, "harness_threads": threads,
        "env": {k: os.environ.get(k) for k in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS",
                                                "MKL_NUM_THREADS")},
        "load_average": list(os.getloadavg()), "uptime": uptime,
    }


def set_compute_threads(threads: int) -> None:
    """Every compute library on ``threads`` threads (torch, numpy's BLAS, OpenCV)."""
    import cv2
    import torch
    torch.set_num_threads(threads)
    blas_threads(threads)
    cv2.setNumThreads(threads)
