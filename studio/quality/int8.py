"""The quality network in int8: post-training static quantisation for CPUs without native bf16.

Every convolution of the encoder and decoder runs as an int8 convolution (torch's quantized
CPU kernels, the ``x86`` engine: fbgemm / oneDNN, which use AVX2 where there is no AVX-512):
weights per output channel (symmetric, from the fp32 weights at load time), activations per
tensor with the scales and zero points of a calibration, run once on synthetic scenes
(:func:`calibrate`, ``scripts/calibrate_int8.py``) and shipped beside the checkpoint
(``studio/data/quality_unet_int8.json``, tied to the checkpoint by its SHA-256). The residual
additions and ReLUs, the decoder's concatenations and its nearest up-sampling run on the int8
tensors too; the one-channel head and the sigmoid stay fp32, so Q keeps full precision after
the last layer.

Activations use 7 of the 8 bits (``reduce_range``, as torch's x86 default): without VNNI the
AVX2 kernels add pairs of u8 x s8 products in int16, which 8-bit activations could overflow.
"""

from __future__ import annotations

import json
import warnings
from pathlib import Path
from typing import Any, Callable, Iterable, Mapping

import torch
import torch.nn.functional as F
from torch import Tensor, nn

from ..errors import StudioError
from .unet import QualityUNet

__all__ = ["CALIBRATION_FORMAT", "default_calibration", "calibrate", "save_calibration",
           "load_calibration", "Int8UNet", "quantize_model", "observe_points"]

CALIBRATION_FORMAT = "studio-quality-int8"
#: Activations in [0, 127]: 7 bits, so that AVX2's int16 pair sums cannot overflow.
_QMIN, _QMAX = 0, 127


def default_calibration() -> Path:
    """The calibration shipped with the package: ``studio/data/quality_unet_int8.json``."""
    return Path(__file__).resolve().parent.parent / "data" / "quality_unet_int8.json"


def _fused(model: QualityUNet) -> None:
    """Refuse a model whose batch norms are not folded into its convolutions."""
    if any(isinstance(m, nn.BatchNorm2d) for m in model.modules()):
        raise StudioError("int8 needs the batch norms folded into the convolutions "
                          "(fuse_batch_norms)", field="model")


def _points(model: QualityUNet, x: Tensor, seen: Callable[[str, Tensor], Tensor]) -> Tensor:
    """The fp32 forward pass up to the head's input, calling ``seen(name, t)`` at every point
    that the int8 model quantises (returns what ``seen`` returns)."""
    enc = model.encoder
    x = seen("input", x)
    f1 = seen("conv1", F.relu(enc.conv1(x)))
    y = F.max_pool2d(f1, 3, 2, 1)
    feats = [f1]
    for li in range(1, 5):
        for bi, blk in enumerate(getattr(enc, f"layer{li}")):
            name = f"layer{li}.{bi}"
            idn = y if blk.downsample is None else seen(name + ".down", blk.downsample(y))
            h = seen(name + ".conv1", F.relu(blk.conv1(y)))
            h = seen(name + ".conv2", blk.conv2(h))
            y = seen(name + ".out", F.relu(h + idn))
        feats.append(y)
    y = feats[4]
    for di, (blk, skip) in enumerate(zip(model.decoder, (feats[3], feats[2], feats[1], feats[0],
                                                         None))):
        y = F.interpolate(y, scale_factor=2.0, mode="nearest")
        if skip is not None:
            y = seen(f"decoder.{di}.cat", torch.cat([y, skip], dim=1))
        y = seen(f"decoder.{di}.conv1", blk.conv1(y))
        y = seen(f"decoder.{di}.conv2", blk.conv2(y))
    return y


def observe_points(model: QualityUNet, images: Iterable[Tensor]) -> dict[str, dict[str, float]]:
    """Scale and zero point of every quantised activation over ``images`` (each (1, 3, H, W),
    H and W multiples of 32), from torch's histogram observer (the range that minimises the
    quantisation error, 7-bit unsigned)."""
    from torch.ao.quantization.observer import HistogramObserver

    _fused(model)
    obs: dict[str, Any] = {}

    def seen(name: str, t: Tensor) -> Tensor:
        if name not in obs:
            obs[name] = HistogramObserver(dtype=torch.quint8, quant_min=_QMIN, quant_max=_QMAX)
        obs[name](t.detach())
        return t

    n = 0
    with torch.no_grad():
        for x in images:
            _points(model, x.float(), seen)
            n += 1
    if not n:
        raise StudioError("no calibration images", field="images")
    out = {}
    for name, o in obs.items():
        scale, zp = o.calculate_qparams()
        out[name] = {"scale": float(scale), "zero_point": int(zp)}
    return out


def calibrate(model: QualityUNet, images: Iterable[Tensor], checkpoint_sha256: str,
              source: str) -> dict[str, Any]:
    """The calibration record of ``model`` (batch norms folded) over ``images``."""
    images = list(images)
    return {"format": CALIBRATION_FORMAT, "version": 1, "checkpoint_sha256": checkpoint_sha256,
            "images": len(images), "source": source, "quant_range": [_QMIN, _QMAX],
            "points": observe_points(model, images)}


def save_calibration(record: Mapping[str, Any], path: str | Path) -> Path:
    """Write a calibration record as JSON."""
    p = Path(path)
    p.write_text(json.dumps(record, indent=1, sort_keys=True) + "\n")
    return p


def load_calibration(path: str | Path, checkpoint_sha256: str | None = None) -> dict[str, Any]:
    """A calibration record, checked: format, points, and (given) the checkpoint it belongs to."""
    p = Path(path)
    try:
        rec = json.loads(p.read_text())
    except (OSError, ValueError) as exc:
        raise StudioError("int8 calibration unreadable", file=p, actual=type(exc).__name__) \
            from exc
    if not isinstance(rec, dict) or rec.get("format") != CALIBRATION_FORMAT \
            or not isinstance(rec.get("points"), dict):
        raise StudioError("not a studio int8 calibration", file=p, field="format",
                          expected=CALIBRATION_FORMAT)
    if checkpoint_sha256 is not None and rec.get("checkpoint_sha256") != checkpoint_sha256:
        raise StudioError("int8 calibration belongs to another checkpoint (calibrate again: "
                          "scripts/calibrate_int8.py)", file=p, field="checkpoint_sha256",
                          expected=checkpoint_sha256[:16] + "...",
                          actual=str(rec.get("checkpoint_sha256"))[:16] + "...")
    return rec


def _row_absmax(w: Tensor) -> Tensor:
    """max |w| per output channel (dim 0) of a (O, I, kh, kw) weight, read in its storage
    order without a copy: max(max w, -min w) over a flat view (10-30x faster than
    ``vector_norm(w, inf, dim=(1, 2, 3))`` on channels-last weights; the same values)."""
    for perm in ((0, 1, 2, 3), (0, 2, 3, 1)):  # contiguous, channels-last
        view = w.permute(*perm)
        if view.is_contiguous():
            break
    rows = view.reshape(w.shape[0], -1)
    return torch.maximum(rows.amax(1), rows.amin(1).neg())


def _folded(conv: nn.Conv2d, bn: nn.Module | None) -> tuple[Tensor, Tensor | None]:
    """A convolution's float32 weight and bias with ``bn`` folded in (None or nn.Identity: as
    they are): the same arithmetic as :func:`~studio.quality.unet.fuse_batch_norms` on the
    float32 model, one layer at a time, so that a checkpoint's float16 weights need no float32
    copy of the whole model."""
    w = conv.weight.detach().float()  # in its stored layout (channels-last)
    b = None if conv.bias is None else conv.bias.detach().float()
    if bn is not None and not isinstance(bn, nn.Identity):
        if type(bn) is not nn.BatchNorm2d:  # e.g. ImageBatchNorm2d: per-image statistics
            raise StudioError("int8 needs batch norms that fold into the convolutions",
                              field="model", actual=type(bn).__name__)
        from torch.nn.utils.fusion import fuse_conv_bn_weights

        f = {k: None if v is None else v.detach().float() for k, v in (
            ("rm", bn.running_mean), ("rv", bn.running_var), ("w", bn.weight), ("b", bn.bias))}
        w, b = (t.detach() for t in fuse_conv_bn_weights(w, b, f["rm"], f["rv"], bn.eps,
                                                          f["w"], f["b"]))
    return w, b


class _QConv(nn.Module):
    """An int8 copy of a convolution (its batch norm ``bn`` folded in, optionally with its
    ReLU): prepacked weights, output scale and zero point; quint8 (B, C, H, W) in and out."""

    def __init__(self, conv: nn.Conv2d, relu: bool, q: Mapping[str, float],
                 bn: nn.Module | None = None) -> None:
        super().__init__()
        w, bias = _folded(conv, bn)
        scales = (_row_absmax(w).clamp_min(1e-12) / 127.0).double()
        qw = torch.quantize_per_channel(w, scales, torch.zeros(len(scales), dtype=torch.int64),
                                        0, torch.qint8)
        self.packed = torch.ops.quantized.conv2d_prepack(
            qw, bias, list(conv.stride), list(conv.padding), list(conv.dilation), conv.groups)
        self.op = torch.ops.quantized.conv2d_relu if relu else torch.ops.quantized.conv2d
        self.scale, self.zero_point = float(q["scale"]), int(q["zero_point"])

    def forward(self, x: Tensor) -> Tensor:
        """The int8 convolution of ``x``."""
        return self.op(x, self.packed, self.scale, self.zero_point)


class Int8UNet(nn.Module):
    """:class:`QualityUNet` with int8 convolutions: I (B, 3, H, W) float -> Q (B, 1, H, W).

    ``model``: batch norms folded (:func:`~studio.quality.unet.fuse_batch_norms`) or, in eval
    mode, not yet folded, with weights of any float dtype (a checkpoint's float16 as loaded):
    each layer is then folded in float32 as it is quantised, with the same int8 weights."""

    is_int8 = True

    def __init__(self, model: QualityUNet, points: Mapping[str, Mapping[str, float]]) -> None:
        super().__init__()
        if model.training:
            raise StudioError("int8 needs a model in eval mode", field="model.training",
                              expected=False, actual=True)
        missing = sorted(set(_point_names(model)) - set(points))
        if missing:
            raise StudioError("int8 calibration lacks points of this model", field="points",
                              actual=missing[:3])
        self.config = model.config
        self.qp = {k: (float(v["scale"]), int(v["zero_point"])) for k, v in points.items()}
        enc = model.encoder
        with torch.no_grad():
            self.conv1 = _QConv(enc.conv1, True, points["conv1"], enc.bn1)
            self.blocks = nn.ModuleList()
            self.block_names: list[str] = []
            for li in range(1, 5):
                for bi, blk in enumerate(getattr(enc, f"layer{li}")):
                    name = f"layer{li}.{bi}"
                    mods = nn.ModuleDict({
                        "conv1": _QConv(blk.conv1, True, points[name + ".conv1"], blk.bn1),
                        "conv2": _QConv(blk.conv2, False, points[name + ".conv2"], blk.bn2)})
                    if blk.downsample is not None:
                        mods["down"] = _QConv(blk.downsample[0], False, points[name + ".down"],
                                              blk.downsample[1])
                    self.blocks.append(mods)
                    self.block_names.append(name)
            self.decoder = nn.ModuleList(
                nn.ModuleList([_QConv(b.conv1[0], True, points[f"decoder.{i}.conv1"], b.conv1[1]),
                               _QConv(b.conv2[0], True, points[f"decoder.{i}.conv2"], b.conv2[1])])
                for i, b in enumerate(model.decoder))
        self.head = model.head.float()
        self.stage_ends = [len(getattr(enc, f"layer{li}")) for li in range(1, 5)]

    def forward(self, x: Tensor) -> Tensor:
        """Q (B, 1, H, W) in [0, 1] for the input I (B, 3, H, W), H and W multiples of 32."""
        if x.ndim != 4 or x.shape[1] != self.config.in_channels or x.shape[2] % 32 \
                or x.shape[3] % 32:
            raise StudioError("network input must be (B, C, H, W), H and W multiples of 32",
                              field="input", actual=tuple(x.shape))
        s, z = self.qp["input"]
        y = torch.quantize_per_tensor(x.float(), s, z, torch.quint8)
        f1 = self.conv1(y)
        y = F.max_pool2d(f1, 3, 2, 1)
        feats, k = [f1], 0
        for n_blocks in self.stage_ends:
            for _ in range(n_blocks):
                mods, name = self.blocks[k], self.block_names[k]
                idn = mods["down"](y) if "down" in mods else y
                h = mods["conv2"](mods["conv1"](y))
                s, z = self.qp[name + ".out"]
                y = torch.ops.quantized.add_relu(h, idn, s, z)
                k += 1
            feats.append(y)
        y = feats[4]
        for di, (c1, c2) in enumerate(self.decoder):
            y = F.interpolate(y, scale_factor=2.0, mode="nearest")
            skip = (feats[3], feats[2], feats[1], feats[0], None)[di]
            if skip is not None:
                s, z = self.qp[f"decoder.{di}.cat"]
                y = torch.ops.quantized.cat([y, skip], 1, s, z)
            y = c2(c1(y))
        return torch.sigmoid(self.head(y.dequantize()))


def _point_names(model: QualityUNet) -> list[str]:
    """The names of every point the int8 model quantises, in the order of :func:`_points`."""
    names = ["input", "conv1"]
    for li in range(1, 5):
        for bi, blk in enumerate(getattr(model.encoder, f"layer{li}")):
            name = f"layer{li}.{bi}"
            names += ([name + ".down"] if blk.downsample is not None else []) + [
                name + ".conv1", name + ".conv2", name + ".out"]
    for di in range(len(model.decoder)):
        names += ([f"decoder.{di}.cat"] if di < 4 else []) + [f"decoder.{di}.conv1",
                                                              f"decoder.{di}.conv2"]
    return names


def quantize_model(model: QualityUNet, calibration: Mapping[str, Any]) -> Int8UNet:
    """The int8 model of a :class:`QualityUNet` (in eval mode; batch norms folded or not, any
    float dtype: :class:`Int8UNet`) and its calibration."""
    if "x86" in torch.backends.quantized.supported_engines:
        torch.backends.quantized.engine = "x86"
    with warnings.catch_warnings():  # torch names quantized tensors deprecated (torch 2.13)
        warnings.filterwarnings("ignore", "torch.quantize_per_tensor", UserWarning)
        return Int8UNet(model, calibration["points"]).eval()
