"""R2D2 (Revaud et al., NeurIPS 2019): the Quad_L2Net_ConfCFS network and multi-scale detection.

Written from the published facts about the checkpoint (naver/r2d2 ``models/r2d2_WASF_N16.pt``):
nine convolutions whose strides were replaced by dilations so that the output has the input's
resolution, BatchNorm without affine parameters, two 1x1 heads on the squared features.
"""
from __future__ import annotations

import os

import numpy as np
import torch
import torch.nn.functional as F

from ..formats.features_io import LocalFeatures
from ._common import (ParamSpec, Progress, float_param, int_param, read_image, str_param,
                      torch_threads, weights_missing_message)

DEFAULT_WEIGHTS = "weights/r2d2_WASF_N16.pt"
SCALE_STEP = 2 ** 0.25
IMAGENET_MEAN = (0.485, 0.456, 0.406)
IMAGENET_STD = (0.229, 0.224, 0.225)

PARAMS = ParamSpec(
    "r2d2",
    weights=(DEFAULT_WEIGHTS, str_param()),
    max_keypoints=(5000, int_param(minimum=1)),
    min_size=(256, int_param(minimum=16)),
    max_size=(1024, int_param(minimum=16)),
    reliability_threshold=(0.7, float_param(0.0, 1.0)),
    repeatability_threshold=(0.7, float_param(0.0, 1.0)),
    # bfloat16: the convolutions in bfloat16 (heads and descriptors stay float32), about 2x
    # faster on CPUs with native bfloat16 (AVX512-BF16, AMX) and the same matches on Strecha;
    # far slower on CPUs without it. float32 is the reference.
    precision=("float32", str_param(("float32", "bfloat16"))),
)

# (checkpoint index of the conv, in, out, kernel, dilation, followed by BatchNorm, by ReLU)
LAYERS = [
    (0, 3, 32, 3, 1, True, True),
    (3, 32, 32, 3, 1, True, True),
    (6, 32, 64, 3, 1, True, True),
    (9, 64, 64, 3, 2, True, True),
    (12, 64, 128, 3, 2, True, True),
    (15, 128, 128, 3, 4, True, True),
    (18, 128, 128, 2, 4, True, False),
    (20, 128, 128, 2, 8, True, False),
    (22, 128, 128, 2, 16, False, False),
]
BN_EPS = 1e-5


def check_params(params: dict) -> dict:
    p = PARAMS(params)
    if p["min_size"] > p["max_size"]:
        raise ValueError(f"r2d2: parameter 'min_size' ({p['min_size']}) must not exceed "
                         f"'max_size' ({p['max_size']})")
    return p


def check_weights(params: dict) -> None:
    path = check_params(params)["weights"]
    if not os.path.isfile(path):
        raise FileNotFoundError(weights_missing_message("R2D2", path, "naver/r2d2",
                                                        "models/r2d2_WASF_N16.pt"))


class R2D2Net(torch.nn.Module):
    """Quad_L2Net_ConfCFS with each BatchNorm folded into its convolution (inference only)."""

    def __init__(self, state_dict: dict[str, torch.Tensor], source: str = "checkpoint"):
        super().__init__()
        self.convs = torch.nn.ModuleList()
        self.relu = []
        for index, c_in, c_out, k, dilation, has_bn, has_relu in LAYERS:
            weight = _get(state_dict, f"module.ops.{index}.weight", (c_out, c_in, k, k), source)
            bias = _get(state_dict, f"module.ops.{index}.bias", (c_out,), source)
            if has_bn:
                mean = _get(state_dict, f"module.ops.{index + 1}.running_mean", (c_out,), source)
                var = _get(state_dict, f"module.ops.{index + 1}.running_var", (c_out,), source)
                inv_std = 1.0 / torch.sqrt(var + BN_EPS)
                weight = weight * inv_std[:, None, None, None]
                bias = (bias - mean) * inv_std
            conv = torch.nn.Conv2d(c_in, c_out, k, padding=((k - 1) * dilation) // 2,
                                   dilation=dilation)
            conv.weight.data.copy_(weight)
            conv.bias.data.copy_(bias)
            self.convs.append(conv)
            self.relu.append(has_relu)
        # The heads (1x1 convs clf: 128 -> 2, sal: 128 -> 1) as one (HW, 128) x (128, 3)
        # product: convolutions with one or two output channels take a slow path on CPU.
        self.head_weight = torch.cat([
            _get(state_dict, "module.clf.weight", (2, 128, 1, 1), source)[:, :, 0, 0],
            _get(state_dict, "module.sal.weight", (1, 128, 1, 1), source)[:, :, 0, 0]]).T
        self.head_bias = torch.cat([_get(state_dict, "module.clf.bias", (2,), source),
                                    _get(state_dict, "module.sal.bias", (1,), source)])
        self.eval()

    def forward(self, image: torch.Tensor):
        """(1,3,H,W) normalised RGB -> raw features (H*W, 128) in row-major pixel order,
        reliability and repeatability (H, W)."""
        x = image
        for conv, relu in zip(self.convs, self.relu):
            x = conv(x)
            if relu:
                x = F.relu_(x)
        h, w = x.shape[2:]
        # channels_last makes this a view; float32 for heads and descriptors in bfloat16 mode.
        pixels = x.permute(0, 2, 3, 1).reshape(h * w, -1).float()
        logits = torch.addmm(self.head_bias, pixels * pixels, self.head_weight)
        # softmax over two channels, channel 1 == sigmoid of the difference
        reliability = torch.sigmoid(logits[:, 1] - logits[:, 0]).view(h, w)
        s = F.softplus(logits[:, 2])
        repeatability = (s / (1 + s)).view(h, w)
        return pixels, reliability, repeatability


def _get(state_dict, key, shape, source):
    if key not in state_dict:
        raise ValueError(f"{source}: not an R2D2 Quad_L2Net_ConfCFS checkpoint, key {key!r} "
                         "missing")
    value = state_dict[key].float()
    if tuple(value.shape) != shape:
        raise ValueError(f"{source}: {key} has shape {tuple(value.shape)}, expected {shape}; not "
                         "the r2d2_WASF_N16 architecture")
    return value


def load_r2d2(path: str) -> R2D2Net:
    if not os.path.isfile(path):
        raise FileNotFoundError(weights_missing_message("R2D2", path, "naver/r2d2",
                                                        "models/r2d2_WASF_N16.pt"))
    try:
        # weights_only: a checkpoint from elsewhere cannot run code while unpickling.
        checkpoint = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as error:  # noqa: BLE001 - torch raises many types for a bad file
        raise ValueError(f"{path}: cannot load the R2D2 checkpoint: {error}") from error
    state_dict = checkpoint.get("state_dict", checkpoint) if isinstance(checkpoint, dict) else None
    if not isinstance(state_dict, dict):
        raise ValueError(f"{path}: not an R2D2 checkpoint (no state_dict)")
    return R2D2Net(state_dict, source=path)


def pyramid_scales(height: int, width: int, min_size: int, max_size: int) -> list[float]:
    """Scales s (level size = s * image size) of the pyramid, largest first.

    The top level is the image itself, or the image downscaled so that its longer side is
    ``max_size`` (never upscaled); levels follow at ratios of 2**-0.25 while the longer side
    stays >= min_size (the R2D2 protocol). An image smaller than ``min_size`` is used once at
    full resolution. (R2D2's own script keeps its scale grid anchored at 1 and skips levels
    above max_size; anchoring at max_size uses the whole size budget.)
    """
    longest = max(height, width)
    top = min(1.0, max_size / longest)
    scales = []
    s = top
    while s * longest + 1e-3 >= min_size:
        scales.append(s)
        s /= SCALE_STEP
    return scales or [1.0]


@torch.inference_mode()
def detect_multiscale(net: R2D2Net, image: np.ndarray, p: dict) -> LocalFeatures:
    """R2D2 features of one uint8 RGB image, keypoints in original COLMAP coordinates."""
    height, width = image.shape[:2]
    dtype = torch.bfloat16 if p["precision"] == "bfloat16" else torch.float32
    mean = torch.tensor(IMAGENET_MEAN).view(1, 3, 1, 1)
    std = torch.tensor(IMAGENET_STD).view(1, 3, 1, 1)
    full = (torch.from_numpy(image).permute(2, 0, 1)[None].float() / 255.0 - mean) / std
    all_xy, all_desc, all_scores = [], [], []
    for s in pyramid_scales(height, width, p["min_size"], p["max_size"]):
        nh, nw = max(1, round(height * s)), max(1, round(width * s))
        # Each level from the full image, antialiased (R2D2's script resizes each level from
        # the previous one without antialiasing, which is close for its 2**-0.25 steps).
        level = full if (nh, nw) == (height, width) else F.interpolate(
            full, size=(nh, nw), mode="bilinear", align_corners=False, antialias=True)
        # channels_last lets oneDNN pick its fastest (blocked NHWC) convolution kernels.
        level = level.to(dtype).contiguous(memory_format=torch.channels_last)
        pixels, rel, rep = net(level)
        is_max = rep == F.max_pool2d(rep[None, None], 3, stride=1, padding=1)[0, 0]
        keep = is_max & (rep >= p["repeatability_threshold"]) & (rel >= p["reliability_threshold"])
        rows, cols = torch.nonzero(keep, as_tuple=True)
        if len(rows) == 0:
            continue
        all_desc.append(F.normalize(pixels[rows * nw + cols], dim=1))
        all_scores.append(rel[rows, cols] * rep[rows, cols])
        # Level pixel (col, row) has its centre at col + 0.5 (COLMAP); the resize maps the
        # level's corners onto the image's, so COLMAP coordinates scale by width / nw.
        all_xy.append(torch.stack([(cols.double() + 0.5) * (width / nw),
                                   (rows.double() + 0.5) * (height / nh)], dim=1))
    if not all_xy:
        return LocalFeatures(np.zeros((0, 2), np.float32), np.zeros((0, 128), np.float32),
                             np.zeros(0, np.float32))
    xy = torch.cat(all_xy).numpy()
    desc = torch.cat(all_desc).float().numpy()
    scores = torch.cat(all_scores).float().numpy()
    order = np.argsort(-scores, kind="stable")[:p["max_keypoints"]]
    return LocalFeatures(xy[order].astype(np.float32), np.ascontiguousarray(desc[order]),
                         scores[order].astype(np.float32))


def extract_r2d2(params: dict, image_paths: list[str], image_names: list[str], threads: int = 1,
                 progress: Progress | None = None) -> dict[str, LocalFeatures]:
    p = check_params(params)
    net = load_r2d2(p["weights"])
    net = net.to(memory_format=torch.channels_last)
    if p["precision"] == "bfloat16":
        net.convs.to(torch.bfloat16)
    out = {}
    with torch_threads(threads):
        for done, (path, name) in enumerate(zip(image_paths, image_names), start=1):
            out[name] = detect_multiscale(net, read_image(path, gray=False), p)
            if progress is not None:
                progress(done, len(image_paths))
    return out
