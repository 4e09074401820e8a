"""The quality network at inference time, and its checkpoint file format.

Checkpoint (``torch.save`` of plain data, loadable with ``torch.load(path, weights_only=True)``)::

    {"format": "studio-quality-unet", "version": 1,
     "meta":   {"model": UNetConfig.to_dict(), "input_version": 2, "train_px_per_mm": float,
                "training": {...}, ...},
     "state":  {parameter/buffer name: tensor (float16 for floating point)},
     "sha256": hex digest of meta (canonical JSON) and every tensor (name, dtype, shape, bytes)}

Loading refuses, with a StudioError naming the file: files that are not PyTorch archives,
truncated files, pickles holding anything but tensors and plain data, other formats or
versions, and any change to the weights or metadata (digest mismatch).

Inference (:class:`NetworkQuality`) resamples the scene's input image so that its scale matches
the training data's (``train_px_per_mm``, bounded by :class:`InferenceParams`), pads it to a
multiple of 32, runs the U-Net and resamples Q back to the scene size; Q is 0 in large holes,
where the depth is an interpolation and not a measurement (as for the analytic Q).
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import os
import pickle
import statistics
import time
import zipfile
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Iterator, Mapping

import cv2
import numpy as np
import torch

from ..errors import StudioError
from ..machine import machine_info
from ..params.spec import Params, nested, param
from .analytic import ForegroundParams, foreground_from_background
from .interface import QualityInputs
from .inputs import (INPUT_VERSION, INPUT_VERSIONS, network_input, pad32_channels_last,
                     support_reference_depth)
from .precision import PRECISIONS, autocast, resolve_precision
from .unet import QualityUNet, UNetConfig, adapt_batch_norms, fuse_batch_norms, store_as

__all__ = [
    "CHECKPOINT_FORMAT",
    "CHECKPOINT_VERSION",
    "InferenceParams",
    "NetworkQuality",
    "default_checkpoint",
    "save_checkpoint",
    "load_checkpoint",
    "state_digest",
    "bench_inference",
]

CHECKPOINT_FORMAT = "studio-quality-unet"
CHECKPOINT_VERSION = 1


def default_checkpoint() -> Path:
    """The checkpoint shipped with the package: ``studio/data/quality_unet.pt``."""
    return Path(__file__).resolve().parent.parent / "data" / "quality_unet.pt"


def state_digest(meta: Mapping[str, Any], state: Mapping[str, torch.Tensor]) -> str:
    """SHA-256 (hex) of the metadata (canonical JSON) and every tensor's name, dtype, shape, bytes."""
    h = hashlib.sha256()
    h.update(json.dumps(meta, sort_keys=True, separators=(",", ":")).encode())
    for name in sorted(state):
        t = state[name].detach().cpu()
        h.update(f"\0{name}\0{t.dtype}\0{tuple(t.shape)}\0".encode())
        h.update(_row_major_bytes(t) if t.numel() else b"")
    return h.hexdigest()


_INT_OF_SIZE = {1: torch.uint8, 2: torch.int16, 4: torch.int32, 8: torch.int64}


def _row_major_bytes(t: torch.Tensor) -> np.ndarray:
    """A tensor's elements in row-major order as bytes: NumPy copies only strided (e.g.
    channels-last) tensors, and 4x faster than torch's ``contiguous()`` of float16."""
    as_int = _INT_OF_SIZE.get(t.element_size())
    if as_int is None:
        return t.contiguous().reshape(-1).view(torch.uint8).numpy()
    return np.ascontiguousarray(t.view(as_int).numpy()).reshape(-1).view(np.uint8)


def save_checkpoint(path: str | Path, model: QualityUNet, meta: Mapping[str, Any],
                    dtype: torch.dtype = torch.float16) -> Path:
    """Write ``model`` with ``meta`` (JSON-able) as a checkpoint; floats stored as ``dtype``."""
    meta = dict(meta)
    meta["model"] = model.config.to_dict()
    meta.setdefault("input_version", INPUT_VERSION)
    # JSON round trip: plain dict/list/str/number data only (tuples become lists, str subclasses
    # such as torch.__version__ become str), which is what weights_only loading accepts.
    meta = json.loads(json.dumps(meta))
    state = {k: (v.detach().cpu().to(dtype) if v.is_floating_point() else v.detach().cpu()).clone()
             for k, v in model.state_dict().items()}
    payload = {"format": CHECKPOINT_FORMAT, "version": CHECKPOINT_VERSION, "meta": meta,
               "state": state, "sha256": state_digest(meta, state)}
    p = Path(path)
    p.parent.mkdir(parents=True, exist_ok=True)
    tmp = p.with_name(p.name + ".tmp")
    torch.save(payload, tmp)
    tmp.replace(p)
    return p


def _read_payload(path: Path) -> dict[str, Any]:
    """``torch.load(weights_only=True)`` with every failure turned into a StudioError."""
    if not path.is_file():
        raise StudioError("checkpoint file not found", file=path)
    if path.stat().st_size == 0:
        raise StudioError("checkpoint file is empty", file=path)
    try:
        payload = torch.load(path, map_location="cpu", weights_only=True)
    except pickle.UnpicklingError as exc:
        raise StudioError("refused: not a studio checkpoint (holds objects other than tensors "
                          "and plain data, or is not a pickle at all)", file=path) from exc
    except (RuntimeError, EOFError, zipfile.BadZipFile, OSError, ValueError, KeyError,
            AttributeError, IndexError, UnicodeDecodeError) as exc:
        raise StudioError("not a readable checkpoint (truncated, damaged or not a PyTorch file)",
                          file=path, actual=type(exc).__name__) from exc
    if not isinstance(payload, dict):
        raise StudioError("not a studio checkpoint", file=path, expected="a dict",
                          actual=type(payload).__name__)
    return payload


def load_checkpoint(path: str | Path) -> tuple[dict[str, torch.Tensor], dict[str, Any]]:
    """(state, meta) of a checkpoint after checking format, version and SHA-256."""
    state, meta, _ = _checked_checkpoint(Path(path))
    return state, meta


def _checked_checkpoint(p: Path) -> tuple[dict[str, torch.Tensor], dict[str, Any], str]:
    """(state, meta, SHA-256) of a checkpoint after checking format, version and digest."""
    payload = _read_payload(p)
    fmt = payload.get("format")
    if fmt != CHECKPOINT_FORMAT:
        raise StudioError("not a studio quality-network checkpoint", file=p, field="format",
                          expected=CHECKPOINT_FORMAT, actual=fmt)
    version = payload.get("version")
    if version != CHECKPOINT_VERSION:
        raise StudioError("unsupported checkpoint version", file=p, field="version",
                          expected=CHECKPOINT_VERSION, actual=version)
    meta, state, digest = payload.get("meta"), payload.get("state"), payload.get("sha256")
    if not isinstance(meta, dict) or not isinstance(state, dict) or not isinstance(digest, str):
        raise StudioError("malformed checkpoint", file=p, field="meta/state/sha256",
                          expected="dict, dict, str",
                          actual=(type(meta).__name__, type(state).__name__, type(digest).__name__))
    if not all(isinstance(k, str) and isinstance(v, torch.Tensor) for k, v in state.items()):
        raise StudioError("malformed checkpoint: state must map names to tensors", file=p,
                          field="state")
    actual = state_digest(meta, state)
    if actual != digest:
        raise StudioError("checkpoint contents do not match their SHA-256 (modified or damaged)",
                          file=p, field="sha256", expected=digest[:16] + "...",
                          actual=actual[:16] + "...")
    return state, meta, digest


@contextlib.contextmanager
def _no_weight_init() -> Iterator[None]:
    """Within the block, torch.nn.init's fills and layers' reset_parameters do nothing (the
    random initialisation of a model whose weights are loaded next: a fifth of a cold start)."""
    names = ("uniform_", "normal_", "kaiming_uniform_", "kaiming_normal_", "ones_", "zeros_",
             "constant_", "xavier_uniform_", "xavier_normal_", "trunc_normal_")
    saved = {n: getattr(torch.nn.init, n) for n in names}
    skip = lambda tensor, *args, **kwargs: tensor  # noqa: E731
    try:
        for n in names:
            setattr(torch.nn.init, n, skip)
        yield
    finally:
        for n, fn in saved.items():
            setattr(torch.nn.init, n, fn)


def model_from_checkpoint(path: str | Path) -> tuple[QualityUNet, dict[str, Any]]:
    """A float32 :class:`QualityUNet` in eval mode and the checkpoint's metadata."""
    model, meta, _ = _model_and_digest(Path(path))
    return model, meta


def _model_and_digest(p: Path) -> tuple[QualityUNet, dict[str, Any], str]:
    """A float32 :class:`QualityUNet` in eval mode, the checkpoint's metadata and SHA-256."""
    state, meta, digest = _checked_checkpoint(p)
    return _model(p, state, meta), meta, digest


def _model(p: Path, state: Mapping[str, torch.Tensor], meta: Mapping[str, Any],
           as_stored: bool = False) -> QualityUNet:
    """The :class:`QualityUNet` (eval mode) of a checked checkpoint's weights: float32, or with
    ``as_stored`` the floats as the file stores them (float16: no float32 copy of the model)."""
    try:
        config = UNetConfig.from_dict(meta.get("model", {}))
    except StudioError as exc:
        raise exc.with_file(p) from exc
    version = meta.get("input_version")
    if version not in INPUT_VERSIONS:
        raise StudioError("checkpoint was trained on another input encoding", file=p,
                          field="meta.input_version",
                          expected=" or ".join(map(str, INPUT_VERSIONS)), actual=version)
    with _no_weight_init():  # every weight is overwritten below
        model = QualityUNet(config)
    own = model.state_dict()
    missing, unexpected = sorted(set(own) - set(state)), sorted(set(state) - set(own))
    if missing or unexpected:
        raise StudioError("checkpoint weights do not fit the model", file=p, field="state",
                          actual=f"missing {missing[:3]}, unexpected {unexpected[:3]}")
    for k, v in state.items():
        if tuple(v.shape) != tuple(own[k].shape):
            raise StudioError("checkpoint weight has the wrong shape", file=p, field=f"state.{k}",
                              expected=tuple(own[k].shape), actual=tuple(v.shape))
    model.load_state_dict({k: v if as_stored and v.is_floating_point() else v.to(own[k].dtype)
                           for k, v in state.items()}, assign=True)
    return model.eval()


#: Precisions of inference: the training ones and int8 (:mod:`studio.quality.int8`).
INFERENCE_PRECISIONS = PRECISIONS + ("int8",)
#: Overrides what ``precision auto`` resolves to (fp32, bf16 or int8), e.g. to compare them.
PRECISION_ENV = "STUDIO_NETWORK_PRECISION"


@dataclass(frozen=True)
class InferenceParams(Params):
    """How a scene is resampled for the network."""

    match_scale: bool = param(True, "resample so that pixels per mm match the training data's "
                                    "(else run at the scene's size)")
    max_side_px: int = param(1280, "longest side of the working image (pixels)",
                             lo=32, hi=8192, unit="px")
    min_side_px: int = param(128, "shortest side of the working image (pixels)",
                             lo=32, hi=8192, unit="px")
    max_upscale: float = param(2.0, "largest enlargement of the scene image (factor)",
                               lo=1.0, hi=16.0)
    resolution: float = param(
        1.0, "pixels per mm of the working image relative to the training data's (1: the "
             "training scale, exact; below 1 the network sees fewer pixels: at 0.7 a quarter "
             "less time at 640x480 on an AVX2 CPU, Q off by up to 0.43, 0.01 mean, on the "
             "sample and real scenes; docs/benchmarks.md)", lo=0.25, hi=1.0)
    background_gate: bool = param(
        True, "when the scene has background_depth.png (the empty bin), Q is 0 off the objects it "
              "reveals (depth background subtraction, as the labels' mask M): the bin can then "
              "never be graspable, whatever the network makes of an unfamiliar camera or bin. "
              "Beyond the paper")
    gate: ForegroundParams = nested(ForegroundParams(), "the gate: the analytic Q's background "
                                                        "subtraction (its threshold and margin)")
    precision: str = param("auto", "auto (bf16 where the CPU has AMX / AVX512-BF16, or on CUDA; "
                                   "else int8 where the checkpoint has an int8 calibration, else "
                                   "fp32), fp32, bf16 or int8 (docs/benchmarks.md)",
                           choices=INFERENCE_PRECISIONS)
    adapt_norm: bool = param(False, "normalise each image's features with its own statistics "
                                    "(prediction-time batch norm) instead of the training data's: "
                                    "for cameras unlike the training data; off = the paper's")

    def check(self) -> None:
        """The working image's bounds must leave room."""
        if self.min_side_px > self.max_side_px:
            raise StudioError("must not exceed max_side_px", field="min_side_px",
                              expected=f"<= {self.max_side_px}", actual=self.min_side_px)


def calibration_path(checkpoint: Path) -> Path:
    """Where a checkpoint's int8 calibration lies: beside it, ``<stem>_int8.json``."""
    return checkpoint.with_name(checkpoint.stem + "_int8.json")


def inference_precision(name: str, device: torch.device, checkpoint: Path | None) -> str:
    """"fp32", "bf16" or "int8" for a requested precision: "auto" is bf16 where native
    (:func:`resolve_precision`), else int8 on a CPU with torch's x86 int8 kernels where the
    checkpoint has a calibration, else fp32; :data:`PRECISION_ENV` overrides "auto"."""
    if name not in INFERENCE_PRECISIONS:
        raise StudioError("unknown precision", field="precision",
                          expected=" | ".join(INFERENCE_PRECISIONS), actual=name)
    env = os.environ.get(PRECISION_ENV) if name == "auto" else None
    if env:
        if env not in INFERENCE_PRECISIONS[1:]:
            raise StudioError("unknown precision", field=PRECISION_ENV,
                              expected=" | ".join(INFERENCE_PRECISIONS[1:]), actual=env)
        name = env
    if name == "int8":  # asked for: refused later where impossible; from the environment: fp32
        return "int8" if checkpoint is not None or not env else "fp32"
    chosen = resolve_precision(name, device)
    if name == "auto" and chosen == "fp32" and device.type == "cpu" and checkpoint is not None \
            and calibration_path(checkpoint).is_file() \
            and "x86" in torch.backends.quantized.supported_engines:
        return "int8"
    return chosen


def _device(device: str | torch.device | None) -> torch.device:
    """The device asked for, else CUDA where available, else the CPU."""
    return torch.device(device or ("cuda" if torch.cuda.is_available() else "cpu"))


class NetworkQuality:
    """The trained U-Net as a quality source: ``predict(inputs) -> Q (H, W) float32 in [0, 1]``."""

    name = "network"

    def __init__(self, model: QualityUNet, meta: Mapping[str, Any] | None = None,
                 path: Path | None = None, params: InferenceParams = InferenceParams(),
                 device: str | torch.device | None = None) -> None:
        params.validate()
        self.device = _device(device)
        self.model = model.to(self.device, memory_format=torch.channels_last).eval()
        self.meta = dict(meta or {})
        self.path = path
        self.params = params
        self.precision = ("int8" if getattr(model, "is_int8", False)
                          else resolve_precision(params.precision.replace("int8", "fp32"),
                                                 self.device))
        self.input_version = int(self.meta.get("input_version", INPUT_VERSION))

    @classmethod
    def load(cls, path: str | Path, params: InferenceParams = InferenceParams(),
             device: str | torch.device | None = None) -> "NetworkQuality":
        """Load a checkpoint written by :func:`save_checkpoint` (validated) for inference: its
        batch norms folded into the convolutions (:func:`fuse_batch_norms`: same Q, a tenth
        faster), or normalising by each image's own statistics (:func:`adapt_batch_norms`)
        with ``params.adapt_norm`` or when the checkpoint was trained so (metadata ``norm`` =
        "image"), and, at bf16 precision, its weights stored as bf16 (:func:`store_as`); at
        int8, its convolutions quantised with the calibration beside it
        (:func:`studio.quality.int8.quantize_model`; folded batch norms only)."""
        params.validate()
        p = Path(path)
        state, meta, digest = _checked_checkpoint(p)
        adapt = params.adapt_norm or meta.get("norm") == "image"
        dev = _device(device)
        precision = inference_precision(params.precision, dev, None if adapt else p)
        # int8 on the CPU folds and quantises layer by layer from the stored float16 weights
        # (the same int8 weights as from the folded float32 model, a third of the load time)
        direct = precision == "int8" and not adapt and dev.type == "cpu"
        model = _model(p, state, meta, as_stored=direct)
        if adapt:
            adapt_batch_norms(model)
        elif not direct:
            fuse_batch_norms(model)
        if precision == "bf16":
            store_as(model, torch.bfloat16)
        elif precision == "int8":
            model = _int8_model(model, p, digest, adapt, dev)
        return cls(model, meta, p, params, dev)

    @property
    def train_px_per_mm(self) -> float | None:
        """Median image scale of the training data (pixels per mm), if recorded."""
        v = self.meta.get("train_px_per_mm")
        return float(v) if isinstance(v, (int, float)) and v > 0 else None

    def working_scale(self, shape_hw: tuple[int, int], px_per_mm: float) -> float:
        """Resampling factor from the scene to the working image (1 = as captured)."""
        h, w = shape_hw
        p = self.params
        f = p.resolution
        if p.match_scale and self.train_px_per_mm is not None and px_per_mm > 0:
            f = min(self.train_px_per_mm * p.resolution / px_per_mm, p.max_upscale)
        f = min(f, p.max_side_px / max(h, w))
        f = max(f, min(p.min_side_px / min(h, w), 1.0))
        return f

    @torch.no_grad()
    def predict_image(self, image: np.ndarray) -> np.ndarray:
        """Q (H, W) float32 for an input image I (3, H, W) at its own size (best a view of a
        channels-last array, as :meth:`working_image` returns: no copy to another layout)."""
        if image.ndim != 3 or image.shape[0] != self.model.config.in_channels:
            raise StudioError("network input must be (C, H, W)", field="image",
                              expected=f"({self.model.config.in_channels}, H, W)", actual=image.shape)
        hwc, (h, w) = pad32_channels_last(image)
        x = torch.from_numpy(hwc).permute(2, 0, 1)[None].to(self.device)  # NCHW, channels-last
        if self.precision == "int8":
            return self.model(x)[0, 0, :h, :w].numpy()
        stored_low = self.model.encoder.conv1.weight.dtype != torch.float32
        with contextlib.nullcontext() if stored_low else autocast(self.precision, self.device):
            q = self.model(x.contiguous(memory_format=torch.channels_last))[0, 0, :h, :w]
        return q.float().cpu().numpy()

    def working_image(self, inputs: QualityInputs) -> np.ndarray:
        """The network's input I (3, h, w) float32 for a scene's inputs, at the working scale;
        where resampled, a view of a channels-last (h, w, 3) array (the layout the network
        reads)."""
        scene, prep, geo = inputs.scene, inputs.prep, inputs.geometry
        h, w = scene.shape
        ref = None if self.input_version < 3 else support_reference_depth(
            inputs.support_plane, scene.intrinsics, (h, w), scene.background_depth_m)
        image = network_input(inputs.gray, prep.depth_m, prep.measured, geo.s_std, ref)
        f = self.working_scale((h, w), geo.px_per_mm)
        if abs(f - 1.0) <= 1e-3:
            return image
        size = (max(32, round(w * f)), max(32, round(h * f)))
        interp = cv2.INTER_AREA if f < 1 else cv2.INTER_LINEAR
        if image.shape[0] > 4:  # beyond what one OpenCV resize takes: one per channel
            return np.stack([cv2.resize(c, size, interpolation=interp) for c in image])
        # all channels in one resize: the same values as one resize per channel, in half the
        # time, and already in the network's channels-last layout
        hwc = cv2.resize(cv2.merge(list(image)), size, interpolation=interp)
        return hwc.reshape(size[1], size[0], -1).transpose(2, 0, 1)

    def predict(self, inputs: QualityInputs) -> np.ndarray:
        """Q (H, W) float32 in [0, 1] for a scene's inputs."""
        scene, prep = inputs.scene, inputs.prep
        h, w = scene.shape
        q = self.predict_image(self.working_image(inputs))
        # resampled, or else a copy (the network's output is a view); then in place, the same
        # as where(large_holes, 0, clip(q, 0, 1)) * gate
        q = cv2.resize(q, (w, h), interpolation=cv2.INTER_LINEAR) if q.shape != (h, w) else q.copy()
        np.clip(q, 0.0, 1.0, out=q)
        np.copyto(q, 0.0, where=prep.large_holes)
        if self.params.background_gate and scene.background_depth_m is not None:
            np.multiply(q, self.foreground_gate(inputs), out=q)
        return q.astype(np.float32, copy=False)

    def foreground_gate(self, inputs: QualityInputs) -> np.ndarray:
        """Object pixels (H, W) bool from depth background subtraction against the empty bin."""
        g = self.params.gate
        return foreground_from_background(inputs.prep.depth_m, inputs.scene.background_depth_m,
                                          g.background_threshold_m, g.background_margin_px)


def _int8_model(model: QualityUNet, path: Path, digest: str, adapted: bool,
                device: torch.device) -> torch.nn.Module:
    """The int8 model of a loaded checkpoint, with the calibration beside it."""
    from .int8 import load_calibration, quantize_model

    if adapted or device.type != "cpu":
        raise StudioError("int8 runs on the CPU with folded batch norms only", field="precision",
                          actual=f"{device.type}, adapt_norm={adapted}")
    cal = calibration_path(path)
    if not cal.is_file():
        raise StudioError("no int8 calibration for this checkpoint (scripts/calibrate_int8.py)",
                          file=cal, field="precision")
    return quantize_model(model, load_calibration(cal, digest))


def bench_inference(sizes: tuple[tuple[int, int], ...] = ((640, 480), (1280, 800)),
                    repeats: int = 5, checkpoint: str | Path | None = None,
                    log=print) -> dict[str, Any]:
    """Median time (ms) of one network inference (pad, forward, crop) per (W, H) image size.

    Uses ``checkpoint`` (default: the shipped one; random weights if there is none, which time
    the same). Returns {"checkpoint", "device", "threads", "repeats", "machine", "sizes": {"WxH":
    {"median_ms", "min_ms", "times_ms"}}, "load_avg_1min"}; ``log`` gets a readable summary.
    """
    if repeats < 1:
        raise StudioError("must be at least 1", field="repeats", actual=repeats)
    path = Path(checkpoint) if checkpoint is not None else default_checkpoint()
    if path.is_file():
        net = NetworkQuality.load(path)
        used = str(path)
    else:
        if checkpoint is not None:
            raise StudioError("checkpoint file not found", file=path)
        net = NetworkQuality(QualityUNet())
        used = None
    rng = np.random.default_rng(0)
    out: dict[str, Any] = {"checkpoint": used, "device": str(net.device),
                           "threads": torch.get_num_threads(), "repeats": repeats,
                           "machine": machine_info(), "sizes": {}}
    for w, h in sizes:
        image = rng.uniform(-1, 1, (3, h, w)).astype(np.float32)
        net.predict_image(image)  # warm-up (allocations, kernel selection)
        times = []
        for _ in range(repeats):
            if net.device.type == "cuda":
                torch.cuda.synchronize()
            t0 = time.perf_counter()
            net.predict_image(image)
            if net.device.type == "cuda":
                torch.cuda.synchronize()
            times.append((time.perf_counter() - t0) * 1e3)
        out["sizes"][f"{w}x{h}"] = {"median_ms": statistics.median(times), "min_ms": min(times),
                                    "times_ms": [round(t, 2) for t in times]}
    try:  # other work on a shared machine slows every figure: record how busy it was
        out["load_avg_1min"] = round(os.getloadavg()[0], 2)
    except OSError:
        pass
    log(f"inference ({used or 'random weights'}; {out['device']}, {out['threads']} threads, "
        f"{net.precision}): " + ", ".join(
            f"{k} median {v['median_ms']:.0f} ms (min {v['min_ms']:.0f})"
            for k, v in out["sizes"].items())
        + f" over {repeats} runs; load average {out.get('load_avg_1min', '?')}")
    return out
