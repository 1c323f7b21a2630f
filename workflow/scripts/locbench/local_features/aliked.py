"""ALIKED-N16 (Zhao et al., IEEE TIM 2023): keypoints by DKD on a score map, descriptors by the
sparse deformable descriptor head (SDDH).

Written in plain torch from the published architecture (Shiaoming/ALIKED, BSD-3-Clause, see
ALIKED-LICENSE beside the weights): four encoder blocks (two plain, two with deformable 3x3
convolutions) at strides 1, 2, 8 and 32, 1x1 projections upsampled and concatenated into a
128-channel map, a small score head, and SDDH sampling 16 deformable positions per keypoint.
The deformable convolution is bilinear sampling (grid_sample) at the learned offsets followed
by one matrix product, so torchvision is not needed.
"""
from __future__ import annotations

import os

import numpy as np
import torch
import torch.nn.functional as F

from ..formats.features_io import LocalFeatures
from ._common import (ParamSpec, Progress, float_param, int_param, read_image, resize_max_side,
                      str_param, torch_threads, weights_missing_message)

DEFAULT_WEIGHTS = "weights/aliked-n16.pth"
N_POSITIONS = 16  # SDDH sample positions of the N16 model
BN_EPS = 1e-5
SOFT_ARGMAX_TEMPERATURE = 0.1

PARAMS = ParamSpec(
    "aliked",
    weights=(DEFAULT_WEIGHTS, str_param()),
    max_keypoints=(2048, int_param(minimum=1)),
    # > 0: keypoints scoring above it (the strongest max_keypoints of them); <= 0: the top
    # max_keypoints local maxima whatever their score.
    detection_threshold=(0.2, float_param(maximum=1.0)),
    nms_radius=(2, int_param(minimum=1)),
    max_side=(1024, int_param(minimum=0, allow_none=True)),
)


def check_weights(params: dict) -> None:
    path = PARAMS(params)["weights"]
    if not os.path.isfile(path):
        raise FileNotFoundError(weights_missing_message("ALIKED", path, "Shiaoming/ALIKED",
                                                        "models/aliked-n16.pth"))


class _Weights:
    """Checkpoint tensors with shape checks that name the checkpoint and the key."""

    def __init__(self, state_dict, source):
        self.state_dict = state_dict
        self.source = source

    def __call__(self, key, shape=None):
        if key not in self.state_dict:
            raise ValueError(f"{self.source}: not an ALIKED-N16 checkpoint, key {key!r} missing")
        value = self.state_dict[key].float()
        if shape is not None and tuple(value.shape) != tuple(shape):
            raise ValueError(f"{self.source}: {key} has shape {tuple(value.shape)}, expected "
                             f"{tuple(shape)}; not the aliked-n16 architecture")
        return value

    def conv_bn(self, conv, bn, c_out, c_in, k):
        """Weight and bias of a bias-free conv followed by an inference BatchNorm, folded."""
        weight = self(f"{conv}.weight", (c_out, c_in, k, k))
        gamma, beta = self(f"{bn}.weight", (c_out,)), self(f"{bn}.bias", (c_out,))
        mean, var = self(f"{bn}.running_mean", (c_out,)), self(f"{bn}.running_var", (c_out,))
        scale = gamma / torch.sqrt(var + BN_EPS)
        return weight * scale[:, None, None, None], beta - mean * scale


def deformable_conv3x3(x: torch.Tensor, offset: torch.Tensor, weight: torch.Tensor,
                       bias: torch.Tensor | None) -> torch.Tensor:
    """3x3 deformable convolution (stride 1, padding 1, no mask), torchvision's semantics.

    ``offset`` (B, 18, H, W) holds (dy, dx) per kernel tap in row-major tap order; a tap of
    output pixel (y, x) samples the input bilinearly at (y + i - 1 + dy, x + j - 1 + dx), zero
    outside the image.
    """
    b, c, h, w = x.shape
    taps = torch.arange(3, dtype=x.dtype) - 1
    tap_y, tap_x = torch.meshgrid(taps, taps, indexing="ij")  # (3, 3)
    dy = offset[:, 0::2]  # (B, 9, H, W)
    dx = offset[:, 1::2]
    ys = torch.arange(h, dtype=x.dtype).view(1, 1, h, 1) + tap_y.reshape(1, 9, 1, 1) + dy
    xs = torch.arange(w, dtype=x.dtype).view(1, 1, 1, w) + tap_x.reshape(1, 9, 1, 1) + dx
    # grid_sample with align_corners=True maps -1 and 1 to the first and last pixel centres.
    grid = torch.stack([2 * xs / max(w - 1, 1) - 1, 2 * ys / max(h - 1, 1) - 1], dim=-1)
    sampled = F.grid_sample(x, grid.reshape(b, 9 * h, w, 2), mode="bilinear",
                            padding_mode="zeros", align_corners=True)  # (B, C, 9H, W)
    columns = sampled.reshape(b, c * 9, h * w)  # channel-major then tap, as weight.reshape
    out = torch.matmul(weight.reshape(weight.shape[0], c * 9), columns)
    if bias is not None:
        out = out + bias.view(1, -1, 1)
    return out.reshape(b, -1, h, w)


def unit_channels_(x: torch.Tensor) -> torch.Tensor:
    """L2-normalise (1, C, H, W) over channels in place, as F.normalize(x, dim=1).

    A per-channel multiply-add loop over contiguous planes: torch's own reductions over the
    channel dimension are ~15x slower here and allocate a full-size copy.
    """
    planes = x.view(x.shape[1], -1)
    sum_sq = planes[0] * planes[0]
    for plane in planes[1:]:
        sum_sq.addcmul_(plane, plane)
    planes.mul_(sum_sq.clamp_min_(1e-24).rsqrt_())
    return x


class ALIKEDNet:
    """ALIKED-N16 inference (weights folded, functional forward)."""

    def __init__(self, state_dict, source="checkpoint"):
        W = _Weights(state_dict, source)
        c1, c2, c3, c4, dim = 16, 32, 64, 128, 128
        self.dim = dim
        self.b1 = [W.conv_bn("block1.conv1", "block1.bn1", c1, 3, 3),
                   W.conv_bn("block1.conv2", "block1.bn2", c1, c1, 3)]
        self.b2 = [W.conv_bn("block2.conv1", "block2.bn1", c2, c1, 3),
                   W.conv_bn("block2.conv2", "block2.bn2", c2, c2, 3)]
        self.b2_down = (W("block2.downsample.weight", (c2, c1, 1, 1)),
                        W("block2.downsample.bias", (c2,)))
        self.deform = {}
        for block, c_in, c_out in (("block3", c2, c3), ("block4", c3, c4)):
            convs = []
            for conv, bn, ci in ((f"{block}.conv1", f"{block}.bn1", c_in),
                                 (f"{block}.conv2", f"{block}.bn2", c_out)):
                offset_w = W(f"{conv}.offset_conv.weight", (18, ci, 3, 3))
                offset_b = W(f"{conv}.offset_conv.bias", (18,))
                weight = W(f"{conv}.regular_conv.weight", (c_out, ci, 3, 3))
                gamma, beta = W(f"{bn}.weight", (c_out,)), W(f"{bn}.bias", (c_out,))
                mean, var = W(f"{bn}.running_mean", (c_out,)), W(f"{bn}.running_var", (c_out,))
                scale = gamma / torch.sqrt(var + BN_EPS)
                convs.append((offset_w, offset_b, weight * scale[:, None, None, None],
                              beta - mean * scale))
            down = (W(f"{block}.downsample.weight", (c_out, c_in, 1, 1)),
                    W(f"{block}.downsample.bias", (c_out,)))
            self.deform[block] = (convs, down)
        self.proj = [W(f"conv{i}.weight", (dim // 4, c, 1, 1))
                     for i, c in zip((1, 2, 3, 4), (c1, c2, c3, c4))]
        self.score = [W("score_head.0.weight", (8, dim, 1, 1)),
                      W("score_head.2.weight", (4, 8, 3, 3)),
                      W("score_head.4.weight", (4, 4, 3, 3)),
                      W("score_head.6.weight", (1, 4, 3, 3))]
        n_off = 2 * N_POSITIONS
        self.offset_conv = (W("desc_head.offset_conv.0.weight", (n_off, dim, 3, 3)),
                            W("desc_head.offset_conv.0.bias", (n_off,)),
                            W("desc_head.offset_conv.2.weight", (n_off, n_off, 1, 1)),
                            W("desc_head.offset_conv.2.bias", (n_off,)))
        self.sf_conv = W("desc_head.sf_conv.weight", (dim, dim, 1, 1))
        # einsum 'ncp,pcd->nd' as one matrix product: rows ordered (position, channel).
        self.agg = W("desc_head.agg_weights", (N_POSITIONS, dim, dim)).reshape(
            N_POSITIONS * dim, dim)

    # -- dense maps -------------------------------------------------------------------------
    def _deform_block(self, x, block):
        convs, (down_w, down_b) = self.deform[block]
        h, w = x.shape[2:]
        max_offset = max(h, w) / 4.0
        out = x
        for i, (offset_w, offset_b, weight, bias) in enumerate(convs):
            offset = F.conv2d(out, offset_w, offset_b, padding=1).clamp(-max_offset, max_offset)
            out = deformable_conv3x3(out, offset, weight, bias)
            if i == 0:
                out = F.selu(out)
        return F.selu(out + F.conv2d(x, down_w, down_b))

    def dense(self, image: torch.Tensor):
        """(1,3,H,W) RGB in [0,1] -> unit feature map (1,128,H,W) and score map (1,1,H,W)."""
        h, w = image.shape[2:]
        # The encoder downsamples by 32: pad (replicating edges, split evenly) to a multiple.
        pad_h, pad_w = (-h) % 32, (-w) % 32
        pad = (pad_w // 2, pad_w - pad_w // 2, pad_h // 2, pad_h - pad_h // 2)
        x = F.pad(image, pad, mode="replicate") if any(pad) else image
        (w1a, b1a), (w1b, b1b) = self.b1
        x1 = F.selu(F.conv2d(x, w1a, b1a, padding=1))
        x1 = F.selu(F.conv2d(x1, w1b, b1b, padding=1))
        x2_in = F.avg_pool2d(x1, 2)
        (w2a, b2a), (w2b, b2b) = self.b2
        x2 = F.selu(F.conv2d(x2_in, w2a, b2a, padding=1))
        x2 = F.conv2d(x2, w2b, b2b, padding=1)
        x2 = F.selu(x2 + F.conv2d(x2_in, *self.b2_down))
        x3 = self._deform_block(F.avg_pool2d(x2, 4), "block3")
        x4 = self._deform_block(F.avg_pool2d(x3, 4), "block4")
        size = x1.shape[2:]
        parts = [F.selu(F.conv2d(x1, self.proj[0]))]
        for feat, proj in ((x2, self.proj[1]), (x3, self.proj[2]), (x4, self.proj[3])):
            parts.append(F.interpolate(F.selu(F.conv2d(feat, proj)), size=size, mode="bilinear",
                                       align_corners=True))
        x1234 = torch.cat(parts, dim=1)
        s = F.selu(F.conv2d(x1234, self.score[0]))
        s = F.selu(F.conv2d(s, self.score[1], padding=1))
        s = F.selu(F.conv2d(s, self.score[2], padding=1))
        score = torch.sigmoid(F.conv2d(s, self.score[3], padding=1))
        feature = unit_channels_(x1234)
        top, left = pad[2], pad[0]
        return (feature[:, :, top:top + h, left:left + w],
                score[:, :, top:top + h, left:left + w])

    # -- sparse descriptors -----------------------------------------------------------------
    def descriptors(self, feature: torch.Tensor, xy: torch.Tensor) -> torch.Tensor:
        """SDDH descriptors (N,128) at keypoints xy (N,2), array coordinates of the map."""
        _, c, h, w = feature.shape
        n = len(xy)
        if n == 0:
            return torch.zeros(0, c)
        fmap = feature[0]
        centre = xy.long()
        # 3x3 patch around each keypoint (DKD keeps keypoints off the border, clamp anyway).
        cx = centre[:, 0].clamp(1, w - 2)
        cy = centre[:, 1].clamp(1, h - 2)
        d = torch.arange(-1, 2)
        rows = (cy[:, None] + d[None]).view(n, 3, 1)
        cols = (cx[:, None] + d[None]).view(n, 1, 3)
        patch = _pixels(fmap, rows, cols).view(c, n, 3, 3).permute(1, 0, 2, 3)  # (N, C, 3, 3)
        w0, b0, w1, b1 = self.offset_conv
        off = F.selu(F.conv2d(patch, w0, b0))  # (N, 32, 1, 1)
        off = F.conv2d(off, w1, b1)[:, :, 0, 0]
        max_offset = max(h, w) / 4.0
        off = off.clamp(-max_offset, max_offset).view(n, 2, N_POSITIONS).permute(0, 2, 1)
        pos = xy[:, None, :] + off  # (N, P, 2) as (x, y)
        grid = torch.stack([2 * pos[..., 0] / max(w - 1, 1) - 1,
                            2 * pos[..., 1] / max(h - 1, 1) - 1], dim=-1)
        sampled = F.grid_sample(feature, grid.view(1, n * N_POSITIONS, 1, 2), mode="bilinear",
                                padding_mode="zeros", align_corners=True)  # (1, C, N*P, 1)
        sampled = sampled.view(c, n, N_POSITIONS)
        projected = F.selu(torch.einsum("dc,cnp->npd", self.sf_conv[:, :, 0, 0], sampled))
        desc = projected.reshape(n, N_POSITIONS * c) @ self.agg
        return F.normalize(desc, dim=1)


def _pixels(fmap: torch.Tensor, rows: torch.Tensor, cols: torch.Tensor) -> torch.Tensor:
    """fmap[:, rows, cols].reshape(C, -1) for a (C, H, W) map that may be a cropped view.

    index_select along flattened planes is ~8x faster than advanced indexing; the planes of a
    crop of the padded map are addressed through its strides, so the map is not copied.
    """
    c = fmap.shape[0]
    plane_stride, row_stride, col_stride = fmap.stride()
    index = (rows * row_stride + cols * col_stride).reshape(-1)
    span = int(index.max()) + 1 if len(index) else 1
    planes = fmap.as_strided((c, span), (plane_stride, 1))
    return planes.index_select(1, index)


def nms(scores: torch.Tensor, radius: int) -> torch.Tensor:
    """Suppress non-maxima in (2r+1)^2 windows, with two rounds of recovering maxima that were
    only suppressed by a suppressed neighbour (the SuperPoint / ALIKED scheme)."""
    def max_pool(t):
        return F.max_pool2d(t, kernel_size=2 * radius + 1, stride=1, padding=radius)

    zeros = torch.zeros_like(scores)
    is_max = scores == max_pool(scores)
    for _ in range(2):
        suppressed = max_pool(is_max.float()) > 0
        remaining = torch.where(suppressed, zeros, scores)
        is_max = is_max | ((remaining == max_pool(remaining)) & ~suppressed)
    return torch.where(is_max, scores, zeros)


def detect_keypoints(score: torch.Tensor, radius: int, threshold: float, max_keypoints: int):
    """DKD: NMS, selection, soft-argmax refinement in the (2r+1)^2 window.

    Returns sub-pixel keypoints (N, 2) as array (x, y) and their bilinear scores (N,).
    """
    h, w = score.shape[2:]
    s = score[0, 0]
    peaks = nms(score, radius)[0, 0]
    peaks[:radius] = 0
    peaks[:, :radius] = 0
    peaks[h - radius:] = 0
    peaks[:, w - radius:] = 0
    flat = peaks.reshape(-1)
    if threshold > 0:
        indices = torch.nonzero(flat > threshold)[:, 0]
        if len(indices) == 0:
            # ALIKED's fallback when nothing passes: the image's mean score.
            indices = torch.nonzero(flat > s.mean())[:, 0]
    else:
        indices = torch.nonzero(flat > 0)[:, 0]
    if len(indices) > max_keypoints:
        order = torch.sort(flat[indices], descending=True, stable=True).indices[:max_keypoints]
        indices = indices[order]
    y0, x0 = indices // w, indices % w
    k = 2 * radius + 1
    d = torch.arange(-radius, radius + 1)
    window = s[(y0[:, None, None] + d.view(1, k, 1)), (x0[:, None, None] + d.view(1, 1, k))]
    window = window.reshape(-1, k * k)
    weights = torch.softmax((window - window.max(dim=1, keepdim=True).values)
                            / SOFT_ARGMAX_TEMPERATURE, dim=1)
    grid_y, grid_x = torch.meshgrid(d.float(), d.float(), indexing="ij")
    dx = weights @ grid_x.reshape(-1)
    dy = weights @ grid_y.reshape(-1)
    xy = torch.stack([x0.float() + dx, y0.float() + dy], dim=1)
    grid = torch.stack([2 * xy[:, 0] / max(w - 1, 1) - 1, 2 * xy[:, 1] / max(h - 1, 1) - 1], -1)
    kp_scores = F.grid_sample(score, grid.view(1, 1, -1, 2), mode="bilinear",
                              align_corners=True)[0, 0, 0]
    return xy, kp_scores


def load_aliked(path: str) -> ALIKEDNet:
    if not os.path.isfile(path):
        raise FileNotFoundError(weights_missing_message("ALIKED", path, "Shiaoming/ALIKED",
                                                        "models/aliked-n16.pth"))
    try:
        state_dict = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as error:  # noqa: BLE001 - torch raises many types for a bad file
        raise ValueError(f"{path}: cannot load the ALIKED checkpoint: {error}") from error
    if isinstance(state_dict, dict) and "state_dict" in state_dict:
        state_dict = state_dict["state_dict"]
    if not isinstance(state_dict, dict):
        raise ValueError(f"{path}: not an ALIKED checkpoint (expected a state dict)")
    return ALIKEDNet(state_dict, source=path)


@torch.inference_mode()
def aliked_features(net: ALIKEDNet, image: np.ndarray, p: dict) -> LocalFeatures:
    small, sx, sy = resize_max_side(image, p["max_side"] or 0)
    x = torch.from_numpy(small).permute(2, 0, 1)[None].float() / 255.0
    feature, score = net.dense(x)
    xy, scores = detect_keypoints(score, p["nms_radius"], p["detection_threshold"],
                                  p["max_keypoints"])
    # Strongest first, as the other extractors.
    order = torch.sort(scores, descending=True, stable=True).indices
    xy, scores = xy[order], scores[order]
    desc = net.descriptors(feature, xy)
    # Array coordinates (pixel centres at integers) -> COLMAP (+0.5), then to the original size.
    xy = xy.double().numpy()
    keypoints = np.stack([(xy[:, 0] + 0.5) * sx, (xy[:, 1] + 0.5) * sy], axis=1)
    return LocalFeatures(keypoints.astype(np.float32).reshape(-1, 2),
                         desc.numpy().astype(np.float32).reshape(-1, net.dim),
                         scores.numpy().astype(np.float32))


def extract_aliked(params: dict, image_paths: list[str], image_names: list[str], threads: int = 1,
                   progress: Progress | None = None) -> dict[str, LocalFeatures]:
    p = PARAMS(params)
    net = load_aliked(p["weights"])
    out = {}
    with torch_threads(threads):
        for done, (path, name) in enumerate(zip(image_paths, image_names), start=1):
            out[name] = aliked_features(net, read_image(path, gray=False), p)
            if progress is not None:
                progress(done, len(image_paths))
    return out
