"""``studio train``: train the grasp quality network on scene folders (one process or torchrun)."""

from __future__ import annotations

import argparse
import dataclasses
from pathlib import Path
import sys


def register(sub: argparse._SubParsersAction) -> None:
    """Add the ``train`` subcommand."""
    p = sub.add_parser(
        "train",
        help="train the grasp quality network (U-Net / ResNet-34) on labelled scenes",
        description="Label the scenes automatically (paper Eq. 1; see `studio label`), split them "
        "into training and validation, and train with the paper's weighted foreground/background "
        "MSE. Defaults are the paper's (SGD, lr 1e-4, cosine annealing, batch 16, 30 epochs); "
        "--preset cpu is sized to finish in about an hour on two CPU cores. Checkpoints go to "
        "--out (train_state.pt resumes automatically; model_best.pt is the inference "
        "checkpoint). Several processes: torchrun --nproc_per_node N -m studio train ... "
        "(DistributedDataParallel; gloo on CPU, NCCL on GPUs).",
    )
    p.add_argument("scenes", nargs="+", help="scene folders or folders of scene folders")
    p.add_argument("--preset", choices=["paper", "cpu", "cameras"], default="paper",
                   help="named settings that the options below override (default: paper)")
    p.add_argument("--out", default=None, help="run folder (default runs/quality-<preset>)")
    p.add_argument("--epochs", type=int, default=None, help="passes over the training split")
    p.add_argument("--batch-size", type=int, default=None,
                   help="global batch size, split over the processes")
    p.add_argument("--lr", type=float, default=None, help="initial learning rate")
    p.add_argument("--lr-min", type=float, default=None, help="final learning rate (cosine)")
    p.add_argument("--optimizer", choices=["sgd", "adamw"], default=None)
    p.add_argument("--momentum", type=float, default=None, help="SGD momentum")
    p.add_argument("--weight-decay", type=float, default=None)
    p.add_argument("--size", metavar="WxH", default=None,
                   help="resample scenes to this size before labelling")
    p.add_argument("--crop", metavar="WxH", default=None,
                   help="training crop, multiples of 32 (default: largest that fits)")
    p.add_argument("--val-fraction", type=float, default=None,
                   help="fraction of scenes held out for validation (default 0.1)")
    p.add_argument("--seed", type=int, default=None, help="seed of split, weights, augmentation")
    p.add_argument("--threads", type=int, default=None, help="torch CPU threads per process")
    p.add_argument("--label-workers", type=int, default=None,
                   help="processes that label scenes before training")
    p.add_argument("--label-cache", metavar="DIR", default=None,
                   help="keep the labelled scenes in DIR and reuse them in later runs with the "
                        "same scenes and settings (a changed scene, setting or labelling code is "
                        "labelled again); about 1.7 MB per 640x480 scene")
    p.add_argument("--max-steps", type=int, default=None,
                   help="stop after this many optimiser steps (smoke runs)")
    p.add_argument("--no-resume", action="store_true",
                   help="start afresh even if the run folder holds a training state")
    p.add_argument("--keep-epochs", action="store_true",
                   help="also write OUT/epochNN.pt after every finished epoch, to evaluate the "
                        "run epoch by epoch (about 49 MB each for the shipped architecture)")
    p.add_argument("--notes", default=None, help="free text stored in the checkpoint metadata")
    p.add_argument("--export", metavar="PT", default=None,
                   help="copy the best checkpoint here at the end (e.g. studio/data/quality_unet.pt)")
    p.add_argument("--px-per-mm", type=float, default=None,
                   help="resample every sample to this scale after labelling (the cameras preset: "
                        "0.5)")
    p.add_argument("--precision", choices=["auto", "fp32", "bf16"], default=None,
                   help="auto = bf16 autocast + channels-last where the CPU has AMX or "
                        "AVX512-BF16 (or on CUDA), fp32 elsewhere (default auto)")
    p.add_argument("--real", metavar="DIR", action="append", default=None,
                   help="real camera scenes checked after every epoch (grasps, share on objects; "
                        "never trained on); repeatable. Default: ../shared/real_scenes if present "
                        "with --preset cameras")
    p.add_argument("--no-real", action="store_true", help="no real-scene check, whatever the preset")
    p.add_argument("--init", metavar="PT", default=None,
                   help="start from the weights of this checkpoint (its architecture is used; "
                        "fine-tuning) instead of random weights")
    p.add_argument("--export-by", choices=["val", "real"], default="val",
                   help="--export the best epoch by validation loss (val) or by the real-scene "
                        "figure (real, model_real_best.pt)")
    p.add_argument("--norm", choices=["batch", "image"], default=None,
                   help="batch: the paper's batch norms (default); image: every batch norm "
                        "normalises each sample by its own statistics, in training and at "
                        "inference (recorded in the checkpoint)")
    p.add_argument("--height-scale", type=float, default=None, metavar="H",
                   help="augmentation: heights above the support scaled by a random factor in "
                        "[H, H^-0.25] (default 0.3): H = 0.1 also shows objects 1-2 cm tall, "
                        "as flat items lying in a real tote are")
    p.add_argument("--instance-balance", type=float, default=None, metavar="A",
                   help="weight object pixels by (object area / mean area) ** -A in the loss: "
                        "0 = every pixel alike (the paper's, default), 1 = every object alike; "
                        "small and thin objects are otherwise under-fitted")
    p.add_argument("--gray-dropout", type=float, default=None, metavar="P",
                   help="augmentation: probability that a training sample's gray channel is "
                        "blanked (default 0.25), so Q also stands on the geometry alone")
    p.add_argument("--peak-weight", type=float, default=None, metavar="P",
                   help="weight object pixels by 1 + P * label in the loss (default 0, the "
                        "paper's): the centres of graspable areas count more than their flanks, "
                        "so the narrow peaks of thin objects are not flattened")
    p.add_argument("--loss-region", choices=["all", "workspace"], default=None,
                   help="pixels that count in the loss: all (the paper's, default) or workspace: "
                        "only those the automatic workspace estimate keeps, the pixels where "
                        "inference uses Q")
    p.add_argument("--truth-weight", type=float, default=None, metavar="W",
                   help="weight W of the synthetic ground truth (quality_gt.png, exact geometry) "
                        "in the labels: L = max(L_Eq1, W * GT) on the objects (default 0, the "
                        "paper's automatic labels): surfaces that the sensor's noise hides from "
                        "S_Std are still labelled graspable; synthetic scenes only")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=run)


def build_config(args: argparse.Namespace):
    """The :class:`TrainConfig` of a preset with the command-line overrides applied."""
    from ..params.labels import LabelParams
    from ..quality.training import PRESETS, TrainConfig
    from .label import parse_size

    kw = dict(PRESETS[args.preset])
    overrides = {
        "epochs": args.epochs, "batch_size": args.batch_size, "lr": args.lr, "lr_min": args.lr_min,
        "optimizer": args.optimizer, "momentum": args.momentum, "weight_decay": args.weight_decay,
        "val_fraction": args.val_fraction, "seed": args.seed, "num_threads": args.threads,
        "label_workers": args.label_workers, "max_steps": args.max_steps, "notes": args.notes,
        "px_per_mm": args.px_per_mm, "precision": args.precision, "norm": args.norm,
        "instance_balance": args.instance_balance, "height_scale": args.height_scale,
        "loss_region": args.loss_region, "peak_weight": args.peak_weight,
        "gray_dropout": args.gray_dropout,
        "label_cache": args.label_cache,
    }
    kw.update({k: v for k, v in overrides.items() if v is not None})
    if args.truth_weight is not None:
        kw["labels"] = dataclasses.replace(kw.get("labels", LabelParams()),
                                           truth_weight=args.truth_weight)
    if args.size is not None:
        kw["size"] = parse_size(args.size)
    if args.crop is not None:
        w, h = parse_size(args.crop)
        kw["crop_hw"] = (h, w)
    if kw.get("lr_min", 0.0) > kw.get("lr", 1e-4):
        kw["lr_min"] = 0.0
    kw["scenes"] = tuple(args.scenes)
    real = args.real
    if real is None and args.preset == "cameras" and Path("../shared/real_scenes").is_dir():
        real = ["../shared/real_scenes"]
    kw["real_scenes"] = () if args.no_real else tuple(real or ())
    if args.init is not None:
        kw["init"] = args.init
    kw["out_dir"] = args.out or f"runs/quality-{args.preset}"
    kw["resume"] = not args.no_resume
    kw["keep_epochs"] = bool(args.keep_epochs)
    kw["progress"] = not args.quiet
    cfg = TrainConfig(**kw)
    cfg.validate()
    return cfg


def run(args: argparse.Namespace) -> int:
    """Execute ``studio train``."""
    import shutil

    import torch.distributed as dist

    from ..quality.network import load_checkpoint
    from ..quality.training import train

    cfg = build_config(args)
    try:
        res = train(cfg)
        main = not dist.is_initialized() or dist.get_rank() == 0
        if main:
            h = res["history"]
            if h:
                print(f"trained {res['steps']} steps in {res['elapsed_s'] / 60:.1f} min; "
                      f"val loss {h[0]['val_loss']:.4f} -> {h[-1]['val_loss']:.4f} "
                      f"(best {res['best_val']:.4f}); best checkpoint {res['best']}", file=sys.stderr)
            if args.export:
                src = res["best"]
                if args.export_by == "real":
                    src = str(Path(res["out_dir"]) / "model_real_best.pt")
                load_checkpoint(src)  # validate before shipping
                shutil.copyfile(src, args.export)
                print(f"exported {src} -> {args.export}", file=sys.stderr)
    finally:
        if dist.is_initialized():
            dist.destroy_process_group()
    return 0
