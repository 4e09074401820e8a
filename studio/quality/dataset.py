"""Training samples (paper Sec. IV-B): labelled scenes, their crops and augmentation.

The network input I is built by :mod:`studio.quality.inputs` (re-exported here).
"""

from __future__ import annotations

import logging
import os
from typing import Sequence

import cv2
import numpy as np
import torch
from torch.utils.data import Dataset

from ..errors import StudioError
from ..geometry import Geometry, GeometryParams, compute_geometry
from ..preprocessing import Preprocessed, PreprocessParams, preprocess_depth
from ..scene_io import Scene, load_scene
from ..sensor_noise import depth_noise_m, noise_adapted
from ..workspace import Workspace
from ..workspace.estimate import estimate_workspace
from . import label_cache
from .inputs import (DEPTH_CLIP, DEPTH_SCALE_M, INPUT_VERSION, network_input, reference_plane_depth,
                     support_reference_depth)
from .labels import LabelParams, make_labels
from .sample import Sample
from .train_config import LOSS_REGIONS

__all__ = ["DEPTH_SCALE_M", "DEPTH_CLIP", "INPUT_VERSION", "reference_plane_depth",
           "network_input", "Sample", "LOSS_REGIONS", "training_workspace",
           "training_reference_depth", "make_sample", "rescale_sample", "load_samples",
           "instance_weights", "QualityDataset"]

log = logging.getLogger(__name__)


def training_workspace(scene: Scene, prep: Preprocessed, geo: Geometry) -> Workspace:
    """The automatic workspace estimate of a training scene: what a scene without an empty-bin
    image or workspace file gets at inference."""
    return estimate_workspace(geo.points_m, geo.normals, prep.trusted, scene.intrinsics)


def training_reference_depth(scene: Scene, prep: Preprocessed, geo: Geometry,
                             workspace: Workspace | None = None) -> np.ndarray | None:
    """The depth channel's reference plane (H, W; m) for training (input version 3): the
    support plane of the automatic workspace estimate, the plane a scene without an empty-bin
    image or workspace file gets at inference; None (the dominant plane) if it finds none."""
    ws = workspace if workspace is not None else training_workspace(scene, prep, geo)
    return support_reference_depth(ws.plane, scene.intrinsics, scene.shape)


def make_sample(scene: Scene, label_params: LabelParams = LabelParams(),
                preprocess: PreprocessParams = PreprocessParams(),
                geometry: GeometryParams = GeometryParams(),
                loss_region: str = "all") -> Sample:
    """Pre-process, compute geometry and labels of a scene: a training :class:`Sample`; with
    ``loss_region`` "workspace" its loss mask is the automatic workspace's mask (None where the
    estimate finds no workspace)."""
    if loss_region not in LOSS_REGIONS:
        raise StudioError("unknown loss region", field="loss_region",
                          expected=" | ".join(LOSS_REGIONS), actual=loss_region)
    prep = preprocess_depth(scene.depth_m, preprocess)
    geometry = noise_adapted(geometry, depth_noise_m(prep.depth_m, prep.measured))
    geo = compute_geometry(prep.depth_m, scene.intrinsics, prep.working_depth_m, geometry)
    labels = make_labels(scene, prep, geo, label_params)
    ws = training_workspace(scene, prep, geo)
    image = network_input(scene.gray, prep.depth_m, prep.measured, geo.s_std,
                          training_reference_depth(scene, prep, geo, ws))
    loss_mask = None
    if loss_region == "workspace" and not ws.empty:
        loss_mask = ws.mask(geo.points_m, geo.normals, prep.trusted)
    return Sample(scene.name, image.astype(np.float16), labels.label.astype(np.float16),
                  labels.object_mask, geo.px_per_mm, scene.color is not None, loss_mask)


def rescale_sample(s: Sample, px_per_mm: float, min_hw: tuple[int, int] = (0, 0)) -> Sample:
    """The sample resampled to ``px_per_mm`` (pixels per mm at its working depth), exactly as
    inference resamples a scene's input; never below ``min_hw`` (H, W) pixels."""
    h, w = s.label.shape
    f = px_per_mm / s.px_per_mm
    f = max(f, min_hw[0] / h, min_hw[1] / w)
    if abs(f - 1.0) < 1e-3:
        return s
    size = (max(1, round(w * f)), max(1, round(h * f)))
    interp = cv2.INTER_AREA if f < 1 else cv2.INTER_LINEAR
    image = np.stack([cv2.resize(c.astype(np.float32), size, interpolation=interp)
                      for c in s.image]).astype(np.float16)
    label = cv2.resize(s.label.astype(np.float32), size, interpolation=interp).astype(np.float16)
    mask = cv2.resize(s.mask.astype(np.uint8), size, interpolation=cv2.INTER_NEAREST).astype(bool)
    loss_mask = None if s.loss_mask is None else cv2.resize(
        s.loss_mask.astype(np.uint8), size, interpolation=cv2.INTER_NEAREST).astype(bool)
    return Sample(s.name, image, label, mask, s.px_per_mm * f, s.has_color, loss_mask)


def _load_one(args: tuple) -> Sample | StudioError:
    """Worker: load a scene folder (resampled to ``size`` = (W, H) if given), label it, and
    resample the sample to a fixed scale (pixels per mm) if one is given; a scene that cannot
    be used comes back as its StudioError."""
    try:
        return _load_one_or_raise(args)
    except StudioError as exc:
        return exc


def _load_one_or_raise(args: tuple) -> Sample:
    """:func:`_load_one`, raising; with a cache folder, read from and written to it."""
    path, size, params, scale, min_hw, loss_region, cache_dir = args
    key = None
    if cache_dir is not None:
        key = label_cache.sample_key(path, {"size": size, "labels": params, "px_per_mm": scale,
                                            "min_hw": min_hw, "loss_region": loss_region})
        cached = label_cache.load_cached(cache_dir, key)
        if cached is not None:
            return cached
    scene = load_scene(path)
    if size is not None:
        scene = scene.resized(*size)
    sample = make_sample(scene, params, loss_region=loss_region)
    sample = sample if scale is None else rescale_sample(sample, scale, min_hw)
    if key is not None:
        label_cache.store(cache_dir, key, sample)
    return sample


def load_samples(paths: Sequence[str | os.PathLike[str]], size: tuple[int, int] | None = None,
                 params: LabelParams = LabelParams(), workers: int = 1,
                 progress: bool = False, px_per_mm: float | None = None,
                 min_hw: tuple[int, int] = (0, 0), skip_bad: bool = False,
                 loss_region: str = "all",
                 cache_dir: str | os.PathLike[str] | None = None) -> list[Sample]:
    """Samples for scene folders (in order), resampled to ``size`` = (W, H) when given, then
    to ``px_per_mm`` (one metric scale for every camera) when given. With ``skip_bad``, scenes
    that cannot be used (e.g. no valid depth) are left out with a warning, up to 5 % of them.
    ``loss_region`` as in :func:`make_sample`; ``cache_dir``: a folder of labelled samples to
    reuse and fill (:mod:`studio.quality.label_cache`)."""
    cache = None if cache_dir is None else str(cache_dir)
    jobs = [(str(p), size, params, px_per_mm, min_hw, loss_region, cache) for p in paths]
    if workers > 1 and len(jobs) > 1:
        from multiprocessing import get_context

        with get_context("spawn").Pool(workers) as pool:
            it = pool.imap(_load_one, jobs, chunksize=4)
            results = list(_maybe_tqdm(it, len(jobs), progress, "labelling"))
    else:
        results = [_load_one(j) for j in _maybe_tqdm(jobs, len(jobs), progress, "labelling")]
    bad = [r for r in results if isinstance(r, StudioError)]
    if skip_bad and len(bad) <= max(1, len(results) // 20):
        for err in bad:
            log.warning("skipped a scene that cannot be used: %s", err)
        return [r for r in results if not isinstance(r, StudioError)]
    if bad:
        raise bad[0]
    return results  # type: ignore[return-value]


def _maybe_tqdm(it, total: int, enabled: bool, desc: str):
    """Wrap an iterable in a tqdm bar when ``enabled``."""
    if not enabled:
        return it
    from tqdm import tqdm

    return tqdm(it, total=total, desc=desc, unit="scene", dynamic_ncols=True)


#: Relative instance weights are clipped to [1/x, x] (a few pixels of an object cut by the
#: image border must not dominate a batch).
MAX_INSTANCE_WEIGHT = 4.0


def instance_weights(mask: np.ndarray, balance: float) -> np.ndarray:
    """Loss weight (H, W) float32 per object pixel, 0 off objects: each connected object part of
    area A (pixels) gets (A / mean A) ** -balance, clipped to [1/4, 4], scaled so that the mean
    over object pixels is 1. balance 0 = every pixel counts alike (the paper's loss), 1 = every
    object counts alike."""
    n, ids, stats, _ = cv2.connectedComponentsWithStats(mask.astype(np.uint8), connectivity=8)
    if n <= 1:
        return mask.astype(np.float32)
    area = stats[1:, cv2.CC_STAT_AREA].astype(np.float64)
    rel = np.clip((area / area.mean()) ** -float(balance), 1 / MAX_INSTANCE_WEIGHT,
                  MAX_INSTANCE_WEIGHT)
    rel *= area.sum() / float((rel * area).sum())
    return np.concatenate([[0.0], rel]).astype(np.float32)[ids]


class QualityDataset(Dataset):
    """Training view of samples: random crop to ``crop_hw`` (around a random object pixel), flips, gray dropout.

    ``scale_jitter`` s resamples the crop by a random factor in [1/(1+s), 1+s] (log-uniform);
    ``gray_jitter`` j scales the gray channel by 1 +- j and shifts it by +- j; ``height_scale``
    h < 1 multiplies the depth channel (height above the reference plane) by a log-uniform factor
    in [h, h^-0.25]; ``depth_ramp`` r adds a linear ramp of up to +-r (depth units) at the crop
    edges and smooth bumps of up to +-r; ``gray_field`` g adds a smooth brightness field of up
    to +-g to the gray channel; ``instance_balance`` a > 0 returns, instead of the 0/1 mask, a
    weight per object pixel (see :func:`instance_weights`), so that small and thin objects are
    not outweighed by large ones; a sample's ``loss_mask`` marks the pixels left out of the loss
    with M = -1. Items are (I (3, h, w), L (1, h, w), M (1, h, w)) float32 tensors. Without ``augment``
    the crop is centred and nothing is flipped or dropped (validation).
    """

    def __init__(self, samples: Sequence[Sample], crop_hw: tuple[int, int], augment: bool,
                 gray_dropout: float = 0.0, seed: int = 0, scale_jitter: float = 0.0,
                 gray_jitter: float = 0.0, depth_ramp: float = 0.0,
                 height_scale: float = 1.0, gray_field: float = 0.0,
                 instance_balance: float = 0.0) -> None:
        if crop_hw[0] % 32 or crop_hw[1] % 32:
            raise StudioError("crop size must be a multiple of 32", field="crop_hw",
                              expected="multiples of 32", actual=crop_hw)
        for s in samples:
            if s.label.shape[0] < crop_hw[0] or s.label.shape[1] < crop_hw[1]:
                raise StudioError("scene smaller than the training crop", field=s.name,
                                  expected=f">= {crop_hw[1]}x{crop_hw[0]}",
                                  actual=f"{s.label.shape[1]}x{s.label.shape[0]}")
        self.samples = list(samples)
        self.crop_hw = crop_hw
        self.augment = augment
        self.gray_dropout = float(gray_dropout)
        self.scale_jitter = float(scale_jitter)
        self.gray_jitter = float(gray_jitter)
        self.depth_ramp = float(depth_ramp)
        self.height_scale = float(height_scale)
        self.gray_field = float(gray_field)
        self.instance_balance = float(instance_balance)
        self.seed = seed
        self.epoch = 0
        self._objects: dict[int, np.ndarray] = {}

    def _object_pixels(self, index: int) -> np.ndarray:
        """Flat indices of the sample's object pixels (cached)."""
        if index not in self._objects:
            self._objects[index] = np.flatnonzero(self.samples[index].mask)
        return self._objects[index]

    def set_epoch(self, epoch: int) -> None:
        """Reseed the augmentation for ``epoch`` (reproducible across resumes)."""
        self.epoch = int(epoch)

    def __len__(self) -> int:
        return len(self.samples)

    def _window(self, index: int, rng: np.random.Generator | None) -> tuple[int, int, int, int]:
        """(y0, x0, height, width) of the source window of item ``index``."""
        s = self.samples[index]
        h, w = s.label.shape
        ch, cw = self.crop_hw
        if rng is None:
            return (h - ch) // 2, (w - cw) // 2, ch, cw
        f = float(np.exp(rng.uniform(-1, 1) * np.log1p(self.scale_jitter)))  # output / source px
        sh, sw = min(h, max(8, round(ch / f))), min(w, max(8, round(cw / f)))
        obj = self._object_pixels(index)
        if obj.size:  # a random object pixel lands at a random place in the window
            py, px = divmod(int(obj[rng.integers(obj.size)]), w)
            y0 = int(np.clip(py - rng.integers(0, sh), 0, h - sh))
            x0 = int(np.clip(px - rng.integers(0, sw), 0, w - sw))
        else:
            y0, x0 = int(rng.integers(0, h - sh + 1)), int(rng.integers(0, w - sw + 1))
        return y0, x0, sh, sw

    def __getitem__(self, index: int) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        s = self.samples[index]
        ch, cw = self.crop_hw
        rng = np.random.default_rng((self.seed, self.epoch, index)) if self.augment else None
        y0, x0, sh, sw = self._window(index, rng)
        sl = (slice(y0, y0 + sh), slice(x0, x0 + sw))
        img = s.image[:, sl[0], sl[1]].astype(np.float32)
        lab = s.label[sl].astype(np.float32)
        msk = (instance_weights(s.mask, self.instance_balance)[sl] if self.instance_balance > 0
               else s.mask[sl].astype(np.float32))
        if s.loss_mask is not None:  # pixels outside it are left out of the loss: -1
            msk = np.where(s.loss_mask[sl], msk, np.float32(-1.0))
        if (sh, sw) != (ch, cw):  # scale jitter: resample the window to the crop size
            img = np.stack([cv2.resize(c, (cw, ch), interpolation=cv2.INTER_LINEAR) for c in img])
            lab = cv2.resize(lab, (cw, ch), interpolation=cv2.INTER_LINEAR)
            msk = cv2.resize(msk, (cw, ch), interpolation=cv2.INTER_NEAREST)
        lab, msk = lab[None], msk.astype(np.float32)[None]
        if rng is not None:
            if rng.random() < 0.5:
                img, lab, msk = img[..., ::-1], lab[..., ::-1], msk[..., ::-1]
            if rng.random() < 0.5:
                img, lab, msk = img[:, ::-1], lab[:, ::-1], msk[:, ::-1]
            img = img.copy()
            if self.height_scale < 1:  # thinner or taller objects: the reference plane stays 0
                lo = np.log(self.height_scale)
                img[1] *= np.float32(np.exp(rng.uniform(lo, -0.25 * lo)))
            if self.depth_ramp > 0:  # residual camera tilt and a warped floor (sensor distortion)
                gy, gx = np.linspace(-1, 1, ch, dtype=np.float32), np.linspace(-1, 1, cw, dtype=np.float32)
                a, b = rng.uniform(-1, 1, 2) * self.depth_ramp
                bumps = rng.uniform(-1, 1, (4, 6)).astype(np.float32) * self.depth_ramp
                warp = cv2.resize(bumps, (cw, ch), interpolation=cv2.INTER_CUBIC)
                img[1] = img[1] + a * gx[None, :] + b * gy[:, None] + warp
            img[1] = np.clip(img[1], -DEPTH_CLIP, DEPTH_CLIP)
            if rng.random() < self.gray_dropout:
                img[0] = 0.0
            else:
                if self.gray_jitter > 0:  # contrast and brightness of the gray channel
                    a = 1.0 + rng.uniform(-1, 1) * self.gray_jitter
                    b = rng.uniform(-1, 1) * self.gray_jitter
                    img[0] = a * img[0] + b
                if self.gray_field > 0:  # uneven light, sheen: a smooth random brightness field
                    bumps = rng.uniform(-1, 1, (3, 4)).astype(np.float32) * self.gray_field
                    img[0] += cv2.resize(bumps, (cw, ch), interpolation=cv2.INTER_CUBIC)
                img[0] = np.clip(img[0], -1.0, 1.0)
        return (torch.from_numpy(np.ascontiguousarray(img)), torch.from_numpy(np.ascontiguousarray(lab)),
                torch.from_numpy(np.ascontiguousarray(msk)))
