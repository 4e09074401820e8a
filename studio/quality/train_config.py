"""Settings of quality-network training: :class:`TrainConfig` (the paper's defaults) and the
named presets (``paper``, ``cpu``, ``cameras``)."""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from ..errors import StudioError
from .inputs import DEPTH_CLIP
from .labels import LabelParams
from .precision import PRECISIONS
from .unet import UNetConfig

#: Batch-norm modes of training (``TrainConfig.norm``).
NORMS = ("batch", "image")
#: Which pixels count in the loss (``TrainConfig.loss_region``): every pixel (the paper), or
#: only those the automatic workspace keeps (inference multiplies Q by that mask).
LOSS_REGIONS = ("all", "workspace")

__all__ = ["TrainConfig", "PRESETS"]


@dataclass
class TrainConfig:
    """Settings of :func:`train`; the defaults are the paper's."""

    scenes: tuple[str, ...] = ()
    """Scene folders, or folders of scene folders, to train on (split into train/validation)."""
    out_dir: str = "runs/quality"
    """Folder for checkpoints, the training state and the log."""
    epochs: int = 30
    """Passes over the training split."""
    batch_size: int = 16
    """Global batch size (split evenly over the processes)."""
    lr: float = 1e-4
    """Initial learning rate, annealed to ``lr_min`` by a cosine over all steps."""
    lr_min: float = 0.0
    """Final learning rate of the cosine schedule."""
    optimizer: str = "sgd"
    """"sgd" (the paper's) or "adamw"."""
    momentum: float = 0.9
    """SGD momentum (the paper does not state it)."""
    weight_decay: float = 1e-4
    """L2 weight decay (SGD) or decoupled decay (AdamW)."""
    fg_share: float = 0.5
    """Share of the loss given to object pixels; the rest goes to the background."""
    size: tuple[int, int] | None = None
    """Resample every scene to (W, H) pixels before labelling; None = as stored."""
    crop_hw: tuple[int, int] | None = None
    """Training crop (H, W), multiples of 32; None = the largest that fits the smallest scene."""
    val_fraction: float = 0.1
    """Fraction of scenes held out for the validation loss (at least one when > 0)."""
    gray_dropout: float = 0.25
    """Probability that a training sample's gray channel is blanked (depth-only robustness)."""
    scale_jitter: float = 0.2
    """Training crops are resampled by a random factor in [1/(1+s), 1+s] (scale robustness)."""
    gray_jitter: float = 0.2
    """Random contrast (1 +- j) and brightness (+- j) of the gray channel (units of [-1, 1])."""
    gray_field: float = 0.3
    """A smooth random brightness field of up to +- this on the gray channel (uneven light,
    sheen on a tote floor): brightness alone must not say "object"."""
    depth_ramp: float = 0.1
    """Random linear depth ramp and smooth bumps, each up to +- this (units of 0.1 m): residual
    camera tilt and floor warp after the reference plane is removed."""
    height_scale: float = 0.3
    """Heights above the reference plane are scaled by a random factor in [h, h^-0.25]: thin
    objects (real ones are often 2-4 cm) as well as tall ones; 1 = off."""
    instance_balance: float = 0.0
    """Object pixels are weighted in the loss by (area of their object / mean area) ** -a: 0 =
    the paper's loss (every pixel alike), 1 = every object alike. Small and thin objects (tools,
    cans seen from the side) are otherwise outweighed by large boxes and under-fitted."""
    peak_weight: float = 0.0
    """Object pixels are weighted in the loss by 1 + p * label: the centres of graspable areas
    (label near 1) count up to 1 + p times their flanks; 0 = the paper's loss."""
    loss_region: str = "all"
    """Pixels that count in the loss: "all" (the paper), or "workspace": only those that the
    automatic workspace estimate keeps (above the support, inside the bin or region). Inference
    multiplies Q by that mask, so elsewhere the network's answer is never used; trained on
    every pixel it must also learn to tell the support from flat objects lying on it."""
    seed: int = 0
    """Seed of the split, the initial weights and the augmentation."""
    num_threads: int | None = None
    """Torch CPU threads per process (None = torch's default)."""
    channels_last: bool = True
    """Use the channels-last memory layout (faster convolutions on CPU and recent GPUs)."""
    label_workers: int = 1
    """Processes that label the scenes before training."""
    label_cache: str | None = None
    """Folder of labelled samples reused by later runs on the same scenes and settings
    (:mod:`studio.quality.label_cache`); None = label every run afresh."""
    max_steps: int | None = None
    """Stop after this many optimiser steps (smoke tests); None = all epochs."""
    resume: bool = True
    """Continue from ``<out_dir>/train_state.pt`` when it exists."""
    keep_epochs: bool = False
    """Also write ``<out_dir>/epochNN.pt`` after every finished epoch (weights to evaluate
    epoch by epoch; one checkpoint's size each)."""
    progress: bool = True
    """Show a progress bar (rank 0 only)."""
    model: UNetConfig = field(default_factory=UNetConfig)
    """Architecture."""
    labels: LabelParams = field(default_factory=LabelParams)
    """Automatic label parameters (Eq. 1)."""
    notes: str = ""
    """Free text stored in the checkpoint metadata (e.g. where the data came from)."""
    px_per_mm: float | None = None
    """Resample every sample to this scale (pixels per mm at its working depth) after
    labelling: one metric scale for every camera, the scale inference resamples to."""
    precision: str = "auto"
    """auto (bf16 autocast + channels-last where the CPU has AMX / AVX512-BF16, or on CUDA;
    fp32 elsewhere), fp32 or bf16."""
    init: str | None = None
    """Checkpoint whose weights (and architecture) the run starts from (fine-tuning)."""
    norm: str = "batch"
    """"batch": the paper's batch norms (running statistics at inference); "image": every batch
    norm normalises each sample by its own statistics, in training and at inference (the
    checkpoint records it; see :class:`studio.quality.unet.ImageBatchNorm2d`)."""
    real_scenes: tuple[str, ...] = ()
    """Real camera scenes checked after every epoch (grasps, share on objects; never trained
    on); the best epoch by these figures is kept as model_real_best.pt."""

    def validate(self) -> None:
        """Raise StudioError on settings that cannot work."""
        checks = [
            ("epochs", self.epochs >= 1, ">= 1"),
            ("batch_size", self.batch_size >= 1, ">= 1"),
            ("lr", math.isfinite(self.lr) and self.lr > 0, "> 0"),
            ("lr_min", 0 <= self.lr_min <= self.lr, "0..lr"),
            ("optimizer", self.optimizer in ("sgd", "adamw"), "sgd | adamw"),
            ("fg_share", 0 < self.fg_share < 1, "0 < fg_share < 1"),
            ("val_fraction", 0 <= self.val_fraction < 1, "0..1 (exclusive)"),
            ("gray_dropout", 0 <= self.gray_dropout <= 1, "0..1"),
            ("scale_jitter", 0 <= self.scale_jitter <= 1, "0..1"),
            ("gray_jitter", 0 <= self.gray_jitter <= 1, "0..1"),
            ("gray_field", 0 <= self.gray_field <= 1, "0..1"),
            ("depth_ramp", 0 <= self.depth_ramp <= DEPTH_CLIP, f"0..{DEPTH_CLIP}"),
            ("height_scale", 0 < self.height_scale <= 1, "0 < h <= 1"),
            ("instance_balance", 0 <= self.instance_balance <= 1, "0..1"),
            ("peak_weight", math.isfinite(self.peak_weight) and 0 <= self.peak_weight <= 10,
             "0..10"),
            ("loss_region", self.loss_region in LOSS_REGIONS, " | ".join(LOSS_REGIONS)),
            ("precision", self.precision in PRECISIONS, " | ".join(PRECISIONS)),
            ("norm", self.norm in NORMS, " | ".join(NORMS)),
            ("px_per_mm", self.px_per_mm is None or (math.isfinite(self.px_per_mm)
                                                     and 0.05 <= self.px_per_mm <= 20),
             "None or 0.05..20"),
            ("label_cache", self.label_cache is None or not Path(self.label_cache).exists()
             or Path(self.label_cache).is_dir(), "a folder"),
        ]
        for name, ok, expected in checks:
            if not ok:
                raise StudioError("invalid training setting", field=name, expected=expected,
                                  actual=getattr(self, name))
        try:
            self.labels.validate()
        except StudioError as exc:
            raise StudioError("invalid training setting", field=f"labels.{exc.field}",
                              expected=exc.expected, actual=exc.actual) from exc
        if self.crop_hw is not None and (self.crop_hw[0] % 32 or self.crop_hw[1] % 32):
            raise StudioError("invalid training setting", field="crop_hw",
                              expected="multiples of 32", actual=self.crop_hw)

    def to_dict(self) -> dict[str, Any]:
        """Plain-data form (for checkpoints and logs)."""
        d = dataclasses.asdict(self)
        d["scenes"] = list(self.scenes)
        d["real_scenes"] = list(self.real_scenes)
        d["model"] = self.model.to_dict()
        return d


#: Named settings. "paper": Sec. IV-B as published. "cpu": sized to train a useful model on ~330
#: synthetic 640x400 scenes in about an hour on two CPU cores: 320x192 crops (around objects) of
#: the 640x400 frames, batch 8, 16 epochs (~590 steps), and AdamW at 1e-3 instead of SGD at 1e-4,
#: which barely moves randomly initialised weights in that few steps.
PRESETS: dict[str, dict[str, Any]] = {
    "paper": {},
    "cpu": {"epochs": 16, "batch_size": 8, "optimizer": "adamw", "lr": 1e-3, "lr_min": 1e-5,
            "weight_decay": 1e-4, "size": (640, 400), "crop_hw": (192, 320)},
    # many cameras: every sample at 0.5 px/mm (about a 640 px wide view of a 1.2 m distant bin),
    # bf16 where the CPU has it, the real scenes checked every epoch
    "cameras": {"epochs": 30, "batch_size": 8, "optimizer": "adamw", "lr": 1e-3, "lr_min": 1e-5,
                "weight_decay": 1e-4, "crop_hw": (192, 320), "px_per_mm": 0.5},
}
