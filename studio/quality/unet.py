"""The grasp quality network of the paper (Sec. IV-A): a U-Net with a ResNet-34 encoder.

Input: the three-channel image I = (S_Gray, S_Depth, S_Std) of shape (B, 3, H, W), H and W
multiples of 32, channels prepared by :func:`studio.quality.inputs.network_input` (each roughly
in [-1, 1]; the model itself applies no normalisation). Output: Q (B, 1, H, W) in [0, 1] (sigmoid).

The encoder's parameter and buffer names are those of torchvision's ``resnet34`` (``conv1``,
``bn1``, ``layer1.0.conv1.weight`` ... ``layer4.2.bn2.running_var``) so that a torchvision
state dict (ImageNet weights) loads with :func:`load_encoder_weights`; torchvision itself is not
needed. The decoder follows the common U-Net/ResNet layout: five up-sampling stages, each
concatenating the encoder feature of the same scale (strides 16, 8, 4, 2, then full size).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Iterator, Mapping

import torch
from torch import Tensor, nn
import torch.nn.functional as F
from torch.nn.utils.fusion import fuse_conv_bn_weights

from ..errors import StudioError

__all__ = [
    "UNetConfig",
    "BasicBlock",
    "ResNet34Encoder",
    "QualityUNet",
    "load_encoder_weights",
    "fuse_batch_norms",
    "ImageBatchNorm2d",
    "adapt_batch_norms",
    "store_as",
    "RESNET34_LAYERS",
]

#: Blocks per stage of ResNet-34 (torchvision ``resnet34``: BasicBlock, [3, 4, 6, 3]).
RESNET34_LAYERS = (3, 4, 6, 3)
_ENCODER_WIDTHS = (64, 128, 256, 512)


@dataclass(frozen=True)
class UNetConfig:
    """Architecture of :class:`QualityUNet` (stored in every checkpoint)."""

    in_channels: int = 3
    """Input channels: gray, depth, S_Std (the paper's I)."""
    decoder_channels: tuple[int, int, int, int, int] = (256, 128, 64, 32, 16)
    """Output channels of the five decoder stages, coarse to fine (strides 16, 8, 4, 2, 1)."""

    def to_dict(self) -> dict[str, object]:
        """Plain-data form for checkpoint metadata."""
        return {"in_channels": self.in_channels, "decoder_channels": list(self.decoder_channels)}

    @staticmethod
    def from_dict(data: Mapping[str, object]) -> "UNetConfig":
        """Inverse of :meth:`to_dict`; raises StudioError on malformed values."""
        try:
            in_ch = int(data["in_channels"])  # type: ignore[arg-type]
            dec = tuple(int(c) for c in data["decoder_channels"])  # type: ignore[union-attr]
        except (KeyError, TypeError, ValueError) as exc:
            raise StudioError("malformed model configuration", field="model",
                              expected="{in_channels, decoder_channels[5]}", actual=dict(data)) from exc
        if len(dec) != 5 or min(dec) < 1 or in_ch < 1:
            raise StudioError("malformed model configuration", field="model.decoder_channels",
                              expected="5 positive widths", actual=dec)
        return UNetConfig(in_ch, dec)  # type: ignore[arg-type]


class BasicBlock(nn.Module):
    """ResNet basic block (two 3x3 convs + identity), torchvision names: conv1 bn1 conv2 bn2 downsample."""

    def __init__(self, in_ch: int, out_ch: int, stride: int = 1) -> None:
        super().__init__()
        self.conv1 = nn.Conv2d(in_ch, out_ch, 3, stride, 1, bias=False)
        self.bn1 = nn.BatchNorm2d(out_ch)
        self.relu = nn.ReLU(inplace=True)
        self.conv2 = nn.Conv2d(out_ch, out_ch, 3, 1, 1, bias=False)
        self.bn2 = nn.BatchNorm2d(out_ch)
        self.downsample: nn.Module | None = None
        if stride != 1 or in_ch != out_ch:
            self.downsample = nn.Sequential(
                nn.Conv2d(in_ch, out_ch, 1, stride, bias=False), nn.BatchNorm2d(out_ch)
            )

    def forward(self, x: Tensor) -> Tensor:
        """(B, in_ch, H, W) -> (B, out_ch, H / stride, W / stride)."""
        identity = x if self.downsample is None else self.downsample(x)
        out = self.relu(self.bn1(self.conv1(x)))
        out = self.bn2(self.conv2(out))
        return self.relu(out + identity)


class ResNet34Encoder(nn.Module):
    """ResNet-34 without pooling head/fc; returns the features at strides 2, 4, 8, 16, 32."""

    def __init__(self, in_channels: int = 3) -> None:
        super().__init__()
        self.conv1 = nn.Conv2d(in_channels, 64, 7, 2, 3, bias=False)
        self.bn1 = nn.BatchNorm2d(64)
        self.relu = nn.ReLU(inplace=True)
        self.maxpool = nn.MaxPool2d(3, 2, 1)
        in_ch = 64
        for i, (n, width) in enumerate(zip(RESNET34_LAYERS, _ENCODER_WIDTHS)):
            stride = 1 if i == 0 else 2
            blocks = [BasicBlock(in_ch, width, stride)]
            blocks += [BasicBlock(width, width) for _ in range(n - 1)]
            setattr(self, f"layer{i + 1}", nn.Sequential(*blocks))
            in_ch = width
        self._reset_parameters()

    def _reset_parameters(self) -> None:
        """Kaiming-normal convs, unit/zero batch norms: torchvision's default initialisation."""
        for m in self.modules():
            if isinstance(m, nn.Conv2d):
                nn.init.kaiming_normal_(m.weight, mode="fan_out", nonlinearity="relu")
            elif isinstance(m, nn.BatchNorm2d):
                nn.init.ones_(m.weight)
                nn.init.zeros_(m.bias)

    def forward(self, x: Tensor) -> list[Tensor]:
        """(B, C, H, W) -> features [(B,64,H/2), (B,64,H/4), (B,128,H/8), (B,256,H/16), (B,512,H/32)]."""
        f1 = self.relu(self.bn1(self.conv1(x)))
        f2 = self.layer1(self.maxpool(f1))
        f3 = self.layer2(f2)
        f4 = self.layer3(f3)
        f5 = self.layer4(f4)
        return [f1, f2, f3, f4, f5]


class _ConvBNReLU(nn.Sequential):
    """3x3 conv, batch norm, ReLU."""

    def __init__(self, in_ch: int, out_ch: int) -> None:
        super().__init__(nn.Conv2d(in_ch, out_ch, 3, padding=1, bias=False),
                         nn.BatchNorm2d(out_ch), nn.ReLU(inplace=True))


class _DecoderBlock(nn.Module):
    """Upsample x2 (nearest), concatenate the skip feature, two 3x3 conv-BN-ReLU."""

    def __init__(self, in_ch: int, skip_ch: int, out_ch: int) -> None:
        super().__init__()
        self.conv1 = _ConvBNReLU(in_ch + skip_ch, out_ch)
        self.conv2 = _ConvBNReLU(out_ch, out_ch)

    def forward(self, x: Tensor, skip: Tensor | None) -> Tensor:
        """(B, in_ch, h, w) [+ skip (B, skip_ch, 2h, 2w)] -> (B, out_ch, 2h, 2w)."""
        x = F.interpolate(x, scale_factor=2.0, mode="nearest")
        if skip is not None:
            x = torch.cat([x, skip], dim=1)
        return self.conv2(self.conv1(x))


class QualityUNet(nn.Module):
    """U-Net / ResNet-34: I (B, 3, H, W) -> Q (B, 1, H, W) in [0, 1]; H, W multiples of 32."""

    def __init__(self, config: UNetConfig = UNetConfig()) -> None:
        super().__init__()
        self.config = config
        self.encoder = ResNet34Encoder(config.in_channels)
        skips = (256, 128, 64, 64, 0)  # layer3, layer2, layer1, conv1, none (full size)
        in_chs = (512,) + tuple(config.decoder_channels[:-1])
        self.decoder = nn.ModuleList(
            _DecoderBlock(i, s, o) for i, s, o in zip(in_chs, skips, config.decoder_channels)
        )
        self.head = nn.Conv2d(config.decoder_channels[-1], 1, 3, padding=1)
        nn.init.zeros_(self.head.bias)

    def logits(self, x: Tensor) -> Tensor:
        """Pre-sigmoid output (B, 1, H, W)."""
        if x.ndim != 4 or x.shape[1] != self.config.in_channels:
            raise StudioError("network input must be (B, C, H, W)", field="input",
                              expected=f"(B, {self.config.in_channels}, H, W)", actual=tuple(x.shape))
        if x.shape[2] % 32 or x.shape[3] % 32:
            raise StudioError("network input height and width must be multiples of 32",
                              field="input", expected="H % 32 == 0 and W % 32 == 0",
                              actual=tuple(x.shape[2:]))
        f1, f2, f3, f4, f5 = self.encoder(x.to(self.encoder.conv1.weight.dtype))
        y = f5
        for block, skip in zip(self.decoder, (f4, f3, f2, f1, None)):
            y = block(y, skip)
        return self.head(y.to(self.head.weight.dtype))

    def forward(self, x: Tensor) -> Tensor:
        """Q (B, 1, H, W) in [0, 1] for the input I (B, 3, H, W)."""
        return torch.sigmoid(self.logits(x))


def _conv_bn_pairs(model: nn.Module) -> Iterator[tuple[nn.Module, str, str]]:
    """(parent, conv name, batch-norm name) of every convolution followed by a batch norm."""
    for m in model.modules():
        if isinstance(m, (BasicBlock, ResNet34Encoder)):
            yield m, "conv1", "bn1"
        if isinstance(m, BasicBlock):
            yield m, "conv2", "bn2"
        if isinstance(m, (_ConvBNReLU, nn.Sequential)) and len(m) >= 2 \
                and isinstance(m[0], nn.Conv2d) and isinstance(m[1], nn.BatchNorm2d):
            yield m, "0", "1"  # _ConvBNReLU and a BasicBlock's downsample


def fuse_batch_norms(model: QualityUNet) -> QualityUNet:
    """Fold every eval-mode batch norm into the convolution before it, in place (inference only).

    The outputs stay those of the unfused model to float32 rounding (about 1e-7 here); a
    forward pass skips the 46 normalisations, about a tenth of its time on the CPU.
    """
    if model.training:
        raise StudioError("batch norms are folded only in eval mode", field="model.training",
                          expected=False, actual=True)
    with torch.no_grad():
        for parent, c, b in list(_conv_bn_pairs(model)):
            conv, bn = parent.get_submodule(c), parent.get_submodule(b)
            if not isinstance(bn, nn.BatchNorm2d):
                continue
            conv.weight, conv.bias = fuse_conv_bn_weights(
                conv.weight, conv.bias, bn.running_mean, bn.running_var, bn.eps, bn.weight,
                bn.bias)
            parent.register_module(b, nn.Identity())
    return model


def store_as(model: QualityUNet, dtype: torch.dtype) -> QualityUNet:
    """Keep the encoder and decoder weights as ``dtype`` (e.g. bfloat16), in place; the
    one-channel head stays float32, so Q keeps full precision after the last layer.

    The forward pass then casts its input to the encoder's dtype and runs every layer in it.
    For inference on hardware with native bf16: it halves the weight memory that each frame
    streams and converts no weights per call (unlike autocast).
    """
    model.encoder.to(dtype)
    model.decoder.to(dtype)
    model.head.float()
    return model


def load_encoder_weights(model: QualityUNet, state_dict: Mapping[str, Tensor]) -> list[str]:
    """Load a torchvision resnet34 state dict into the encoder (``fc.*`` ignored); return ignored keys.

    A first conv with a different channel count (3 for RGB ImageNet weights when the model has
    ``in_channels`` != 3) is refused with a StudioError naming the shapes.
    """
    own = model.encoder.state_dict()
    ignored = [k for k in state_dict if k.startswith("fc.")]
    wanted = {k: v for k, v in state_dict.items() if not k.startswith("fc.")}
    missing = sorted(set(own) - set(wanted))
    unexpected = sorted(set(wanted) - set(own))
    if missing or unexpected:
        raise StudioError("not a ResNet-34 state dict", field="encoder",
                          expected="torchvision resnet34 names",
                          actual=f"missing {missing[:3]}, unexpected {unexpected[:3]}")
    for k, v in wanted.items():
        if tuple(v.shape) != tuple(own[k].shape):
            raise StudioError("encoder weight has the wrong shape", field=k,
                              expected=tuple(own[k].shape), actual=tuple(v.shape))
    model.encoder.load_state_dict(wanted, strict=True)
    return ignored


class ImageBatchNorm2d(nn.BatchNorm2d):
    """Per-image batch norm: normalises each image with its own statistics (per channel, over
    H and W), mixed with the training statistics (running mean and variance) as ``prior``
    pseudo-images to one (0 = the image's own: prediction-time batch norm, AdaBN; Li et al.
    2018, Schneider et al. 2020). For inputs unlike the training data (another camera), where
    the training statistics no longer centre the features; a network trained with these norms
    (``studio train --norm image``) sees the same normalisation in training and inference.
    Statistics in float32; parameters and state-dict keys those of ``nn.BatchNorm2d``; the
    running statistics are never updated.
    """

    prior: float = 0.0

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        """Normalised x (N, C, H, W), each image over its H, W."""
        xf = x.float()
        weight = None if self.weight is None else self.weight.float()
        bias = None if self.bias is None else self.bias.float()
        mean = xf.mean(dim=(2, 3))  # (N, C)
        var = xf.var(dim=(2, 3), unbiased=False)
        w = self.prior / (self.prior + 1.0)
        if w > 0:
            mean = w * self.running_mean.float() + (1.0 - w) * mean
            var = w * self.running_var.float() + (1.0 - w) * var
        if x.shape[0] == 1:  # one image (inference): batch_norm keeps a channels-last layout
            return F.batch_norm(xf, mean[0], var[0], weight, bias, False, 0.0,
                                self.eps).to(x.dtype)
        y = (xf - mean[..., None, None]) * torch.rsqrt(var[..., None, None] + self.eps)
        if weight is not None:
            y = y * weight.view(1, -1, 1, 1) + bias.view(1, -1, 1, 1)
        return y.to(x.dtype)


def adapt_batch_norms(model: nn.Module, prior: float = 0.0) -> nn.Module:
    """Turn every ``nn.BatchNorm2d`` of ``model`` into an :class:`ImageBatchNorm2d` with
    ``prior`` (>= 0), in place: same parameters and buffers, not foldable into convolutions."""
    if not (math.isfinite(prior) and prior >= 0):
        raise StudioError("must be a finite number >= 0", field="prior", actual=prior)
    for parent in list(model.modules()):
        for name, bn in list(parent.named_children()):
            if type(bn) is not nn.BatchNorm2d:
                continue
            new = ImageBatchNorm2d(bn.num_features, bn.eps, bn.momentum, bn.affine,
                                   bn.track_running_stats)
            new.load_state_dict(bn.state_dict())
            new.prior = float(prior)
            parent.register_module(name, new.to(bn.running_mean.device))
    return model
