"""Supervised training of the quality network (paper Sec. IV-B).

Loss: the paper's weighted foreground/background MSE. With E = L - Q and the object mask M of
one image (f = mean M, the object fraction),

    loss = w_obj * MSE(M o E) + w_bg * MSE((1 - M) o E),
    w_obj = fg_share / f,  w_bg = (1 - fg_share) / (1 - f)          (per image)

i.e. ``fg_share`` * mean squared error over object pixels + (1 - ``fg_share``) * the mean over
the background, whatever the size of either; averaged over the batch.

Defaults are the paper's (SGD, initial learning rate 1e-4, cosine annealing, batch 16, 30
epochs); ``PRESETS["cpu"]`` trains a small model in about an hour on two CPU cores. Runs on one
process, or on several through ``torchrun`` (DistributedDataParallel; gloo on CPU, NCCL on
GPUs; the global batch is split over the processes). Every epoch the validation loss is logged
to ``<out_dir>/log.jsonl`` and ``<out_dir>/train_state.pt`` (for resuming) is written, and
``model_best.pt`` whenever the validation loss improves; ``model_last.pt`` at the end (both in
the inference format of :mod:`studio.quality.network`). With ``real_scenes`` every epoch also
runs the whole pipeline on those real camera scenes (never trained on) and logs the grasps and
the share on objects; ``model_real_best.pt`` keeps the epoch with the best figure
(:func:`studio.quality.realcheck.real_score`); ``keep_epochs`` also writes ``epochNN.pt`` after
every finished epoch. ``precision`` "auto" trains in bf16 autocast
where the hardware has native bf16; ``px_per_mm`` resamples every sample to one metric scale.
"""

from __future__ import annotations

import json
import math
import os
import pickle
import platform
import statistics
import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable, Iterator, Sequence

import numpy as np
import torch
import torch.distributed as dist
from torch import Tensor, nn

from ..errors import StudioError
from ..scene_io import find_scenes
from .dataset import INPUT_VERSION, QualityDataset, Sample, load_samples
from .network import NetworkQuality, save_checkpoint
from .precision import autocast, resolve_precision
from .realcheck import real_scene_report, real_score
from .train_config import PRESETS, TrainConfig
from .unet import QualityUNet, adapt_batch_norms

__all__ = ["TrainConfig", "PRESETS", "weighted_mse", "split_scenes", "DistInfo",
           "init_distributed", "train", "train_on_samples"]

STATE_FORMAT = "studio-quality-train-state"


def weighted_mse(q: Tensor, label: Tensor, mask: Tensor, fg_share: float = 0.5,
                 peak_weight: float = 0.0) -> Tensor:
    """Paper's loss for Q, L, M (B, 1, H, W): per image fg_share * MSE over object pixels +
    (1 - fg_share) * MSE over the background, batch mean.

    ``peak_weight`` p > 0 weights each object pixel's squared error by (1 + p L) within the
    object mean, so the high-label centres of graspable areas count more than their flanks
    (an MSE regressor otherwise flattens the narrow peaks of thin objects); 0 = the paper's.

    M may hold weights instead of 0/1: object pixels are those with M > 0, their squared
    errors averaged with weights M (``instance_balance``); the background is M = 0; pixels with
    M < 0 are left out (``loss_region`` "workspace"): they add no error but still count in the
    background's pixel count, so each background pixel that is left in keeps the weight it has
    in the paper's loss (were the mean taken over the remaining ones only, the few hard ones,
    rims and buried objects, would weigh many times more). For a 0/1 mask this is exactly
    fg_share/f * MSE(M E) + (1-fg_share)/(1-f) * MSE((1-M) E), f = mean M.
    """
    if q.shape != label.shape or q.shape != mask.shape or q.ndim != 4:
        raise StudioError("loss inputs must share one (B, 1, H, W) shape", field="loss",
                          expected=tuple(q.shape), actual=(tuple(label.shape), tuple(mask.shape)))
    e2 = (label - q) ** 2
    m = mask.to(q.dtype)
    w = m.clamp(min=0)
    if peak_weight > 0:
        w = w * (1.0 + peak_weight * label.to(q.dtype))
    bg = (m == 0).to(q.dtype)
    obj = (w * e2).flatten(1).sum(1) / w.flatten(1).sum(1).clamp(min=1.0)
    n_bg = (m <= 0).to(q.dtype).flatten(1).sum(1)
    back = (bg * e2).flatten(1).sum(1) / n_bg.clamp(min=1.0)
    return (fg_share * obj + (1.0 - fg_share) * back).mean()


def split_scenes(paths: Sequence[Path], val_fraction: float, seed: int) -> tuple[list[Path], list[Path]]:
    """(train, val) scene paths: a seeded permutation, the first ``val_fraction`` for validation."""
    paths = sorted(paths)
    order = np.random.default_rng(seed).permutation(len(paths))
    n_val = 0 if val_fraction <= 0 else max(1, round(val_fraction * len(paths)))
    if n_val >= len(paths):
        raise StudioError("too few scenes for a train/validation split", field="scenes",
                          expected=f"> {n_val}", actual=len(paths))
    val = sorted(paths[i] for i in order[:n_val])
    train = sorted(paths[i] for i in order[n_val:])
    return train, val


@dataclass(frozen=True)
class DistInfo:
    """This process's place in a (possibly single-process) run."""

    rank: int
    world_size: int
    local_rank: int
    device: torch.device

    @property
    def is_main(self) -> bool:
        """True on rank 0, which writes files and shows progress."""
        return self.rank == 0


def init_distributed() -> DistInfo:
    """Join the process group described by torchrun's env vars (RANK, WORLD_SIZE, LOCAL_RANK, MASTER_*)."""
    world = int(os.environ.get("WORLD_SIZE", "1"))
    rank = int(os.environ.get("RANK", "0"))
    local = int(os.environ.get("LOCAL_RANK", "0"))
    cuda = torch.cuda.is_available()
    device = torch.device(f"cuda:{local}" if cuda else "cpu")
    if cuda:
        torch.cuda.set_device(device)
    if world > 1 and not dist.is_initialized():
        dist.init_process_group("nccl" if cuda else "gloo", rank=rank, world_size=world)
    return DistInfo(rank, world, local, device)


def _all_reduce_sum(values: list[float], info: DistInfo) -> list[float]:
    """Sum ``values`` over all processes."""
    if info.world_size == 1:
        return values
    t = torch.tensor(values, dtype=torch.float64, device=info.device)
    dist.all_reduce(t, op=dist.ReduceOp.SUM)
    return t.tolist()


def _make_optimizer(model: nn.Module, cfg: TrainConfig) -> torch.optim.Optimizer:
    """SGD (paper) or AdamW over every parameter."""
    if cfg.optimizer == "sgd":
        return torch.optim.SGD(model.parameters(), lr=cfg.lr, momentum=cfg.momentum,
                               weight_decay=cfg.weight_decay)
    return torch.optim.AdamW(model.parameters(), lr=cfg.lr, weight_decay=cfg.weight_decay)


def _default_crop(samples: Sequence[Sample]) -> tuple[int, int]:
    """Largest (H, W), multiples of 32, that fits every sample."""
    h = min(s.label.shape[0] for s in samples) // 32 * 32
    w = min(s.label.shape[1] for s in samples) // 32 * 32
    if h < 32 or w < 32:
        raise StudioError("scenes are too small to train on", field="scenes",
                          expected=">= 32x32 pixels", actual=f"{w}x{h}")
    return h, w


def _load_state(path: Path) -> dict[str, Any]:
    """A training state file (weights_only), validated."""
    try:
        state = torch.load(path, map_location="cpu", weights_only=True)
    except (pickle.UnpicklingError, RuntimeError, EOFError, OSError, ValueError) as exc:
        raise StudioError("cannot resume: unreadable training state", file=path,
                          actual=type(exc).__name__) from exc
    if not isinstance(state, dict) or state.get("format") != STATE_FORMAT:
        raise StudioError("cannot resume: not a training state file", file=path, field="format",
                          expected=STATE_FORMAT)
    return state


def _evaluate(model: nn.Module, ds: QualityDataset, cfg: TrainConfig, info: DistInfo,
              per_rank_batch: int, precision: str = "fp32") -> float:
    """Mean per-image validation loss over ``ds`` (sharded over ranks, summed)."""
    if len(ds) == 0:
        return float("nan")
    model.eval()
    total, count = 0.0, 0
    idx = list(range(info.rank, len(ds), info.world_size))
    with torch.no_grad():
        for i in range(0, len(idx), per_rank_batch):
            items = [ds[j] for j in idx[i:i + per_rank_batch]]
            x, lab, msk = (torch.stack(t).to(info.device) for t in zip(*items))
            with autocast(precision, info.device):
                q = model(x).float()
            for b in range(q.shape[0]):
                total += float(weighted_mse(q[b:b + 1], lab[b:b + 1], msk[b:b + 1], cfg.fg_share,
                                             cfg.peak_weight))
                count += 1
    total, count = _all_reduce_sum([total, float(count)], info)
    model.train()
    return total / max(count, 1.0)


def _batches(ds: QualityDataset, order: np.ndarray, per_rank_batch: int, info: DistInfo,
             start: int) -> Iterator[tuple[Tensor, Tensor, Tensor]]:
    """This rank's batches of one epoch (a global permutation cut into global batches)."""
    global_batch = per_rank_batch * info.world_size
    n_steps = len(order) // global_batch
    for step in range(start, n_steps):
        chunk = order[step * global_batch:(step + 1) * global_batch]
        mine = chunk[info.rank::info.world_size]
        items = [ds[int(j)] for j in mine]
        yield tuple(torch.stack(t).to(info.device) for t in zip(*items))  # type: ignore[misc]


def train_on_samples(train_samples: Sequence[Sample], val_samples: Sequence[Sample],
                     cfg: TrainConfig, info: DistInfo | None = None,
                     log: Callable[[str], None] | None = None) -> dict[str, Any]:
    """Train on labelled samples; write checkpoints to ``cfg.out_dir``; return a summary dict."""
    cfg.validate()
    info = info or init_distributed()
    log = log or (lambda s: print(s, file=sys.stderr, flush=True))
    say = log if info.is_main else (lambda s: None)
    if cfg.num_threads:
        torch.set_num_threads(int(cfg.num_threads))
    if cfg.batch_size % info.world_size:
        raise StudioError("the global batch must split evenly over the processes",
                          field="batch_size", expected=f"a multiple of {info.world_size}",
                          actual=cfg.batch_size)
    per_rank = cfg.batch_size // info.world_size
    crop = cfg.crop_hw or _default_crop(list(train_samples) + list(val_samples))
    train_ds = QualityDataset(train_samples, crop, True, cfg.gray_dropout, cfg.seed,
                              cfg.scale_jitter, cfg.gray_jitter, cfg.depth_ramp,
                              cfg.height_scale, cfg.gray_field, cfg.instance_balance)
    val_ds = QualityDataset(val_samples, crop, False)
    steps_per_epoch = len(train_ds) // cfg.batch_size
    if steps_per_epoch < 1:
        raise StudioError("fewer training scenes than one batch", field="batch_size",
                          expected=f"<= {len(train_ds)}", actual=cfg.batch_size)
    schedule_steps = steps_per_epoch * cfg.epochs
    total_steps = schedule_steps
    if cfg.max_steps is not None:  # stops early; the schedule stays that of all epochs
        total_steps = min(total_steps, int(cfg.max_steps))

    torch.manual_seed(cfg.seed)
    if cfg.init:
        from .network import model_from_checkpoint

        model, _ = model_from_checkpoint(cfg.init)
        model = model.float().to(info.device)
        say(f"starting from the weights of {cfg.init}")
    else:
        model = QualityUNet(cfg.model).to(info.device)
    if cfg.norm == "image":
        adapt_batch_norms(model, prior=0.0)
        say("batch norms: each sample's own statistics (--norm image)")
    layout = torch.channels_last if cfg.channels_last else torch.contiguous_format
    model = model.to(memory_format=layout)
    opt = _make_optimizer(model, cfg)
    sched = torch.optim.lr_scheduler.CosineAnnealingLR(opt, T_max=max(schedule_steps, 1),
                                                       eta_min=cfg.lr_min)
    out = Path(cfg.out_dir)
    state_path = out / "train_state.pt"
    step, epoch0, step_in_epoch, history, best = 0, 0, 0, [], float("inf")
    best_real = -1.0
    elapsed_before = 0.0
    if cfg.resume and state_path.is_file():
        st = _load_state(state_path)
        model.load_state_dict(st["model"])
        opt.load_state_dict(st["optimizer"])
        sched.load_state_dict(st["scheduler"])
        step, epoch0, step_in_epoch = int(st["step"]), int(st["epoch"]), int(st["step_in_epoch"])
        history, best = list(st["history"]), float(st["best_val"])
        best_real = float(st.get("best_real", -1.0))
        elapsed_before = float(st.get("elapsed_s", 0.0))
        say(f"resuming from {state_path}: epoch {epoch0 + 1}, step {step}")
    ddp: nn.Module = model
    if info.world_size > 1:
        ddp = nn.parallel.DistributedDataParallel(
            model, device_ids=[info.device.index] if info.device.type == "cuda" else None)
    precision = resolve_precision(cfg.precision, info.device)
    say(f"precision: {precision}")
    train_px_per_mm = (float(cfg.px_per_mm) if cfg.px_per_mm else
                       float(statistics.median(s.px_per_mm for s in train_samples)))
    meta_base = {
        "train_px_per_mm": train_px_per_mm,
        "input_version": INPUT_VERSION,
        "norm": cfg.norm,
        "training": {
            "config": {k: v for k, v in cfg.to_dict().items() if k != "scenes"},
            "scene_sources": list(cfg.scenes),
            "n_train": len(train_samples), "n_val": len(val_samples),
            "val_scenes": [s.name for s in val_samples][:200],
            "resolution_wh": [int(train_samples[0].label.shape[1]), int(train_samples[0].label.shape[0])],
            "crop_hw": list(crop), "world_size": info.world_size,
            "device": str(info.device), "torch": torch.__version__, "host": platform.node(),
            "precision": precision, "notes": cfg.notes,
        },
    }

    def save(epoch_done: int, step_in: int) -> None:
        """Write the resumable state (rank 0)."""
        if not info.is_main:
            return
        out.mkdir(parents=True, exist_ok=True)
        tmp = state_path.with_name(state_path.name + ".tmp")
        torch.save({"format": STATE_FORMAT, "model": model.state_dict(),
                    "optimizer": opt.state_dict(), "scheduler": sched.state_dict(),
                    "step": step, "epoch": epoch_done, "step_in_epoch": step_in,
                    "history": history, "best_val": best, "best_real": best_real,
                    "elapsed_s": elapsed_before + time.perf_counter() - t_start,
                    "config": json.dumps(cfg.to_dict())}, tmp)
        tmp.replace(state_path)

    real_baseline: dict[str, dict[str, Any]] = {}
    if cfg.real_scenes and info.is_main:
        from .analytic import AnalyticQuality

        real_baseline = real_scene_report(AnalyticQuality(), cfg.real_scenes)
        say("real scenes, analytic Q: " + ", ".join(f"{k} {r['grasps']}"
                                                     for k, r in real_baseline.items()))
    t_start = time.perf_counter()
    model.train()
    bar = None
    if cfg.progress and info.is_main:
        from tqdm import tqdm

        bar = tqdm(total=total_steps, initial=step, desc="training", unit="step", dynamic_ncols=True)
    epoch = epoch0
    while step < total_steps and epoch < cfg.epochs:
        train_ds.set_epoch(epoch)
        order = np.random.default_rng((cfg.seed, epoch)).permutation(len(train_ds))
        t_epoch = time.perf_counter()
        losses = []
        for x, lab, msk in _batches(train_ds, order, per_rank, info, step_in_epoch):
            with autocast(precision, info.device):
                q = ddp(x.contiguous(memory_format=layout))
            loss = weighted_mse(q.float(), lab, msk, cfg.fg_share, cfg.peak_weight)
            opt.zero_grad(set_to_none=True)
            loss.backward()
            opt.step()
            sched.step()
            step += 1
            step_in_epoch += 1
            losses.append(loss.item())
            if bar is not None:
                bar.update(1)
                bar.set_postfix(epoch=epoch + 1, loss=f"{losses[-1]:.4f}", lr=f"{sched.get_last_lr()[0]:.2e}")
            if step >= total_steps:
                break
        epoch_complete = step_in_epoch >= steps_per_epoch
        train_loss = _all_reduce_sum([sum(losses), float(len(losses))], info)
        train_loss_mean = train_loss[0] / max(train_loss[1], 1.0)
        val_loss = _evaluate(model, val_ds, cfg, info, per_rank, precision)
        rec = {"epoch": epoch + 1, "step": step, "train_loss": train_loss_mean, "val_loss": val_loss,
               "lr": sched.get_last_lr()[0], "epoch_s": time.perf_counter() - t_epoch,
               "elapsed_s": elapsed_before + time.perf_counter() - t_start}
        if cfg.real_scenes and info.is_main:
            rec["real"] = real_scene_report(
                NetworkQuality(model, dict(meta_base), device=info.device), cfg.real_scenes)
            rec["real_score"] = real_score(rec["real"], real_baseline)
            model.train()
        history.append(rec)
        improved = not math.isnan(val_loss) and val_loss < best
        if improved:
            best = val_loss
        if info.is_main:
            out.mkdir(parents=True, exist_ok=True)
            with open(out / "log.jsonl", "a") as fh:
                fh.write(json.dumps(rec) + "\n")
            msg = (f"epoch {epoch + 1}/{cfg.epochs}: train loss {train_loss_mean:.4f}, "
                   f"val loss {val_loss:.4f}, {rec['epoch_s']:.0f} s")
            if "real" in rec:
                msg += "; real: " + ", ".join(
                    f"{k} {r['grasps']}" + (f" ({r['on_objects']} on obj.)"
                                            if r["on_objects"] is not None else "")
                    + (f" [{r['objects_reached']}/{r['objects']} objects, workspace keeps "
                       f"{100 * r['kept_objects']:.0f} % of object / {100 * r['kept_other']:.0f}"
                       " % of other pixels]" if r.get("objects") else "")
                    for k, r in rec["real"].items()) + f"; score {rec['real_score']:.3f}"
            if bar is not None:
                bar.write(msg)
            else:
                say(msg)
            meta = dict(meta_base, epoch=epoch + 1, step=step, val_loss=val_loss,
                        train_loss=train_loss_mean, elapsed_s=rec["elapsed_s"],
                        history=[{k: r[k] for k in ("epoch", "train_loss", "val_loss")} for r in history])
            if improved or not (out / "model_best.pt").exists():
                save_checkpoint(out / "model_best.pt", model, meta)
            if "real_score" in rec and math.isfinite(rec["real_score"]) and (
                    rec["real_score"] > best_real or not (out / "model_real_best.pt").exists()):
                best_real = rec["real_score"]
                save_checkpoint(out / "model_real_best.pt", model,
                                dict(meta, real=rec["real"], real_score=rec["real_score"]))
            if cfg.keep_epochs and epoch_complete:
                save_checkpoint(out / f"epoch{epoch + 1:02d}.pt", model, meta)
        if epoch_complete:
            epoch += 1
            step_in_epoch = 0
        save(epoch, step_in_epoch)
    if bar is not None:
        bar.close()
    if info.is_main and history:
        save_checkpoint(out / "model_last.pt", model, dict(meta_base, epoch=history[-1]["epoch"],
                        step=step, val_loss=history[-1]["val_loss"],
                        train_loss=history[-1]["train_loss"], elapsed_s=history[-1]["elapsed_s"],
                        history=[{k: r[k] for k in ("epoch", "train_loss", "val_loss")}
                                 for r in history]))
    if info.world_size > 1:
        dist.barrier()
    return {"out_dir": str(out), "steps": step, "history": history, "best_val": best,
            "elapsed_s": elapsed_before + time.perf_counter() - t_start,
            "best": str(out / "model_best.pt"), "model": model}


def train(cfg: TrainConfig, log: Callable[[str], None] | None = None) -> dict[str, Any]:
    """Label the scenes of ``cfg.scenes``, split them, and train (see :func:`train_on_samples`)."""
    cfg.validate()
    info = init_distributed()
    log = log or (lambda s: print(s, file=sys.stderr, flush=True))
    if not cfg.scenes:
        raise StudioError("no training scenes given", field="scenes")
    paths = find_scenes(list(cfg.scenes))
    if not paths:
        raise StudioError("no scene folders found", field="scenes", actual=list(cfg.scenes))
    train_paths, val_paths = split_scenes(paths, cfg.val_fraction, cfg.seed)
    if info.is_main:
        log(f"{len(train_paths)} training and {len(val_paths)} validation scenes; "
            f"{info.world_size} process(es) on {info.device}")
    t0 = time.perf_counter()
    min_hw = cfg.crop_hw or (0, 0)
    train_samples = load_samples(train_paths, cfg.size, cfg.labels, cfg.label_workers,
                                 progress=cfg.progress and info.is_main, px_per_mm=cfg.px_per_mm,
                                 min_hw=(int(min_hw[0]), int(min_hw[1])), skip_bad=True,
                                 loss_region=cfg.loss_region, cache_dir=cfg.label_cache)
    val_samples = load_samples(val_paths, cfg.size, cfg.labels, cfg.label_workers,
                               progress=cfg.progress and info.is_main, px_per_mm=cfg.px_per_mm,
                               min_hw=(int(min_hw[0]), int(min_hw[1])), skip_bad=True,
                               loss_region=cfg.loss_region, cache_dir=cfg.label_cache)
    if info.is_main:
        skipped = len(train_paths) + len(val_paths) - len(train_samples) - len(val_samples)
        log(f"labelled {len(train_samples) + len(val_samples)} scenes in "
            f"{time.perf_counter() - t0:.0f} s" + (f" ({skipped} unusable scenes skipped)"
                                                   if skipped else ""))
    return train_on_samples(train_samples, val_samples, cfg, info, log)
